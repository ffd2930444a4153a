"""rig2wave.io.gif: one palette per clip, frame differencing, frame-exact decoding (Pillow and Chromium)."""

import base64
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rig2wave.io import gif
from rig2wave.io.video import write_video


def _clip(n=6, h=40, w=56, alpha=False):
    """A textured sprite (at most ~200 colours) moving over a still, two-colour background."""
    rng = np.random.default_rng(3)
    sprite = rng.integers(0, 6, (12, 14, 3)).astype(np.uint8) * 40 + 20
    out = []
    for i in range(n):
        f = np.full((h, w, 4 if alpha else 3), 255, np.uint8)
        f[h // 2:, :, :3] = (30, 90, 200)
        if alpha:
            f[..., 3] = 0
            f[h // 2:, :, 3] = 255
        f[4 + i: 16 + i, 3 + 5 * i: 17 + 5 * i, :3] = sprite
        if alpha:
            f[4 + i: 16 + i, 3 + 5 * i: 17 + 5 * i, 3] = 255
        out.append(f)
    return out


def _decoded(path, mode="RGB"):
    with Image.open(path) as im:
        frames, tiles, durations = [], [], []
        for k in range(im.n_frames):
            im.seek(k)
            tiles.append(im.tile[0].extents if im.tile else None)
            durations.append(im.info["duration"])
            frames.append(np.asarray(im.convert(mode)))
    return frames, tiles, durations


def test_frames_decode_exactly_and_only_the_changed_rectangle_is_stored(tmp_path):
    fr = _clip()
    p = write_video(fr, tmp_path / "v.gif", fps=10)
    got, tiles, durations = _decoded(p)
    assert len(got) == 6 and durations == [100] * 6
    for g, f in zip(got, fr):  # <= 255 colours: the clip's palette holds them all, exactly
        np.testing.assert_array_equal(g, f)
    assert tiles[0] == (0, 0, 56, 40)
    changed = np.any(fr[2] != fr[1], axis=2)
    rows, cols = np.flatnonzero(changed.any(1)), np.flatnonzero(changed.any(0))
    assert tiles[2] == (cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)  # the bounding box of the change
    with Image.open(p) as im:  # one global palette, no local tables
        assert im.palette is not None and b"\x2c" in p.read_bytes()


def test_identical_frames_are_stored_once_with_their_delays_added(tmp_path):
    fr = _clip(3)
    p = write_video([fr[0], fr[1], fr[1], fr[1], fr[2]], tmp_path / "v.gif", fps=10)
    got, _, durations = _decoded(p)
    assert len(got) == 3 and durations == [100, 300, 100]
    np.testing.assert_array_equal(got[1], fr[1])


def test_transparent_clip_keeps_alpha_with_restore_to_background(tmp_path):
    fr = _clip(alpha=True)
    p = write_video(fr, tmp_path / "v.gif", fps=10)
    got, tiles, _ = _decoded(p, "RGBA")
    for g, f in zip(got, fr):
        np.testing.assert_array_equal(g[..., 3] > 0, f[..., 3] >= 128)
        np.testing.assert_array_equal(g[f[..., 3] >= 128][:, :3], f[f[..., 3] >= 128][:, :3])
    with Image.open(p) as im:
        im.seek(1)
        assert im.disposal_method == 2 and tiles[1][1] == 4 + 1  # the rectangle of the opaque pixels


def test_deterministic_no_spool_left_and_smaller_than_a_palette_per_frame(tmp_path):
    """Same frames -> same bytes; the spool file is gone; the clip is smaller than Pillow's GIF of the same
    frames each quantised on its own (the writer before issue 14), with about the same colour error."""
    rng = np.random.default_rng(0)
    paper = rng.normal(0, 6, (96, 128, 3))
    fr = []
    for i in range(12):  # a noisy, many-coloured drawing: an arm swinging over a still body and paper
        f = np.clip(np.full((96, 128, 3), 235.0) + paper, 0, 255)
        f[30:80, 40:70] = np.clip(np.array([150.0, 60, 70]) + paper[30:80, 40:70], 0, 255)
        f[35 + i:45 + i, 70:110] = (60, 40, 160)
        fr.append(f.astype(np.uint8))
    a = write_video(fr, tmp_path / "a.gif", fps=12)
    b = write_video(fr, tmp_path / "b.gif", fps=12)
    assert a.read_bytes() == b.read_bytes()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.gif", "b.gif"]
    per_frame = [Image.fromarray(f).quantize(256, method=Image.Quantize.FASTOCTREE) for f in fr]
    per_frame[0].save(tmp_path / "old.gif", save_all=True, append_images=per_frame[1:], loop=0, duration=83)
    assert a.stat().st_size < 0.92 * (tmp_path / "old.gif").stat().st_size
    new, old = (np.abs(np.stack(_decoded(q)[0]).astype(int) - np.stack(fr)) for q in (a, tmp_path / "old.gif"))
    assert new.mean() <= old.mean() + 0.2 and new.max() <= old.max() + 2


def test_frame_rect_candidates_display_the_same():
    rng = np.random.default_rng(1)
    prev = rng.integers(0, 4, (20, 30)).astype(np.uint8)
    cur = prev.copy()
    cur[5:9, 10:20] = rng.integers(0, 4, (4, 10))
    x0, y0, cands, disposal = gif.frame_rect(prev, cur, transparent_clip=False)
    assert disposal == 1 and gif.frame_rect(cur, cur, False) is None
    for c in cands:
        canvas = prev.copy()
        win = canvas[y0:y0 + c.shape[0], x0:x0 + c.shape[1]]
        win[c != gif.TRANSPARENT] = c[c != gif.TRANSPARENT]
        np.testing.assert_array_equal(canvas, cur)


CHROMIUM = next((p for p in (os.environ.get("RIG2WAVE_CHROMIUM"), shutil.which("chromium"), "/usr/bin/chromium")
                 if p and Path(p).is_file()), None)

#: Decodes every frame with Chromium's own GIF decoder (WebCodecs ImageDecoder: frames composited as
#: played) and returns them as base64 RGBA.
_DECODE_JS = """async () => {
  const bytes = new Uint8Array(await (await fetch("/clip.gif")).arrayBuffer());
  const dec = new ImageDecoder({data: bytes, type: "image/gif"});
  await dec.tracks.ready;
  const out = [];
  for (let k = 0; k < dec.tracks.selectedTrack.frameCount; k++) {
    const {image} = await dec.decode({frameIndex: k});
    const c = new OffscreenCanvas(image.displayWidth, image.displayHeight), ctx = c.getContext("2d");
    ctx.drawImage(image, 0, 0); image.close();
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    let s = ""; for (let i = 0; i < d.length; i += 8192) s += String.fromCharCode.apply(null, d.subarray(i, i + 8192));
    out.push(btoa(s));
  }
  return out;
}"""


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary (Debian: apt-get install chromium)")
def test_chromium_plays_the_gif_frame_exact(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    fr = _clip()
    data = write_video(fr, tmp_path / "v.gif", fps=10).read_bytes()

    def serve(route):  # a secure origin (ImageDecoder needs one) served from memory: no network
        gif_file = route.request.url.endswith(".gif")
        route.fulfill(body=data if gif_file else "<html></html>", content_type="image/gif" if gif_file else "text/html")

    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"])
        try:
            page = browser.new_page()
            page.route("https://clip.test/**", serve)
            page.goto("https://clip.test/")
            got = page.evaluate(_DECODE_JS)
        finally:
            browser.close()
    assert len(got) == len(fr)
    for g, f in zip(got, fr):
        np.testing.assert_array_equal(np.frombuffer(base64.b64decode(g), np.uint8).reshape(40, 56, 4)[..., :3], f)
