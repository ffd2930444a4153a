import numpy as np
import pytest

from rig2wave.errors import InputError
from rig2wave.io.video import VideoWriter, write_video


def _frames(n=5, h=21, w=33, alpha=False):
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        f = np.zeros((h, w, 4 if alpha else 3), np.uint8)
        f[..., 0] = i * 40
        f[2:10, 3 + i: 12 + i, :3] = rng.integers(0, 255, 3)
        if alpha:
            f[..., 3] = 0
            f[2:10, 3 + i: 12 + i, 3] = 255
        out.append(f)
    return out


def test_mp4_odd_size_is_valid_h264(tmp_path):
    import imageio_ffmpeg

    p = write_video(_frames(), tmp_path / "v.mp4", fps=10)
    reader = imageio_ffmpeg.read_frames(str(p))
    meta = reader.__next__()
    frames = list(reader)
    assert len(frames) == 5
    assert meta["codec"].startswith("h264") and meta["size"] == (34, 22)  # padded to even
    assert meta["fps"] == pytest.approx(10)


def test_gif_frames_and_transparency(tmp_path):
    from PIL import Image

    p = write_video(_frames(alpha=True), tmp_path / "v.gif", fps=10)
    with Image.open(p) as im:
        assert im.n_frames == 5 and im.info["duration"] == 100
        idx = np.asarray(im)
        assert im.info["transparency"] == idx[0, 0] and idx[5, 8] != idx[0, 0]
    p2 = write_video(_frames(), tmp_path / "o.gif", fps=12.5)
    with Image.open(p2) as im:
        assert im.n_frames == 5 and "transparency" not in im.info


def test_png_folder(tmp_path):
    from PIL import Image

    fr = _frames(3, alpha=True)
    p = write_video(fr, tmp_path / "frames", fps=10)
    files = sorted(p.iterdir())
    assert [f.name for f in files] == ["0000.png", "0001.png", "0002.png"]
    np.testing.assert_array_equal(np.asarray(Image.open(files[2])), fr[2])


def test_failure_leaves_no_partial_video_and_keeps_old_file(tmp_path):
    target = tmp_path / "v.mp4"
    target.write_bytes(b"old")

    def broken():
        yield from _frames(2)
        raise RuntimeError("render failed")

    with pytest.raises(RuntimeError):
        write_video(broken(), target, fps=10)
    assert target.read_bytes() == b"old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["v.mp4"]
    with pytest.raises(InputError, match="no frames"):
        write_video([], tmp_path / "e.gif", fps=10)
    with pytest.raises(InputError, match="unknown format"):
        VideoWriter(tmp_path / "x.avi", 10)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["v.mp4"]


def test_mp4_is_bt709_limited_range_and_tagged(tmp_path):
    """The stream says tv range and BT.709 matrix/primaries/transfer, and a saturated colour decodes back
    (BT.601 coefficients on encode would shift it by ~10 levels under a BT.709 tag)."""
    import subprocess

    import imageio_ffmpeg

    colour = np.array([200, 30, 60], np.uint8)
    p = write_video([np.tile(colour, (32, 32, 1))] * 3, tmp_path / "c.mp4", fps=10)
    info = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(p)], capture_output=True,
                          text=True).stderr
    assert "yuv420p(tv, bt709, progressive)" in info
    reader = imageio_ffmpeg.read_frames(str(p))
    next(reader)
    got = np.frombuffer(next(reader), np.uint8).reshape(32, 32, 3)[16, 16].astype(int)
    assert np.abs(got - colour).max() <= 4
