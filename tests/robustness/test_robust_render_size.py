"""Large --size stays bounded (issue 9, "unbounded work" 10: `animate --size 4096x4096 --end 3` took 109 s
and 2.5 GB): the render read-back works in place, the preview keeps shrunk rows only, the PNG queue is
bounded in bytes, and sizes beyond the OpenGL driver's limits are refused before any work."""

import sys
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from rig2wave.errors import ConfigError

sys.path.insert(0, str(Path(__file__).parents[1] / "render"))


def test_render_read_back_allocates_little_beyond_its_outputs():
    from synthetic import boxes_character

    from rig2wave.render.camera import Camera
    from rig2wave.render.raster import Rasterizer

    c = boxes_character()
    W = H = 384
    cam = Camera.fit(W, H, c.mesh.vertices * 0.2)  # framed on a fifth of the body: it fills the frame
    S = np.tile(np.eye(4, dtype=np.float32), (c.skeleton.num_joints, 1, 1))
    buffers = ("color", "alpha", "depth", "attr", "normal", "part", "line")
    with Rasterizer(W, H) as r:
        r.set_character(c)
        r.render_skinned(S, cam, 0, "lbs", buffers)  # warm-up (programs, first read)
        tracemalloc.start()
        try:
            out = r.render_skinned(S, cam, 0, "lbs", buffers)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
    kept = sum(a.nbytes for a in out.values())  # 3 + 1 + 4 + 4 + 12 + 2 + 4 = 30 bytes a pixel
    assert out["alpha"].mean() > 0.4 and kept == 30 * W * H
    # the raw GL read-backs (4 + 16 bytes a pixel on the character) and masks: 15 bytes a pixel here;
    # before, 31 (a copy of the read-back and float temporaries from np.where / astype of every buffer)
    assert peak - kept < 20 * W * H, (peak - kept) / (W * H)


def test_preview_rows_are_shrunk_and_unchanged_at_small_sizes():
    from rig2wave.render.guidance import PREVIEW_CELL_SIDE, PREVIEW_COLUMNS, contact_sheet, sheet_row

    rng = np.random.default_rng(0)

    def guidance(h, w):
        g = {k: rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for k in ("coarse", "coarse_masked", "pose")}
        g["mask"] = rng.integers(0, 256, (h, w), dtype=np.uint8)
        g["depth"] = rng.integers(0, 65536, (h, w), dtype=np.uint16)
        return g

    small = guidance(40, 64)
    final = rng.integers(0, 256, (40, 64, 4), dtype=np.uint8)
    old = np.concatenate([small[k] if small[k].ndim == 3 else np.repeat(
        (small[k] >> 8 if k == "depth" else small[k]).astype(np.uint8)[..., None], 3, 2) for k in PREVIEW_COLUMNS]
        + [(final[..., :3] * final[..., 3:].astype(np.uint16) + 255 * (255 - final[..., 3:].astype(np.uint16)))
           // 255], axis=1)
    np.testing.assert_array_equal(sheet_row(small, final), old)  # at most PREVIEW_CELL_SIDE: exact, as before
    np.testing.assert_array_equal(contact_sheet([small, small], [final, final]), np.concatenate([old, old]))
    big = guidance(1024, 2048)
    row = sheet_row(big, np.zeros((1024, 2048, 3), np.uint8))
    assert row.shape == (PREVIEW_CELL_SIDE // 2, 6 * PREVIEW_CELL_SIDE, 3) and row.dtype == np.uint8
    assert contact_sheet([row, row]).shape == (PREVIEW_CELL_SIDE, 6 * PREVIEW_CELL_SIDE, 3)


def test_png_pool_holds_a_bounded_number_of_bytes(tmp_path, monkeypatch):
    import rig2wave.io.png as png

    seen, lock = [], threading.Lock()

    def slow_write(path, img):  # a slow disk: without the byte bound all 40 images would queue
        time.sleep(0.002)
        with lock:
            seen.append(path.name)

    monkeypatch.setattr(png, "write_png", slow_write)
    pool = png.PngPool(workers=2, max_bytes=4 << 20)
    high = 0
    for i in range(40):
        pool.submit(tmp_path / f"{i:04d}.png", np.zeros((1024, 1024), np.uint8))  # 1 MiB each
        high = max(high, pool.pending_bytes)
    pool.close()
    assert len(seen) == 40 and high <= 4 << 20 and pool.pending_bytes == 0


def test_sizes_beyond_the_gl_limits_are_refused_in_one_line():
    from rig2wave.render.raster import check_render_size

    info = {"GL_MAX_TEXTURE_SIZE": 8192, "GL_MAX_RENDERBUFFER_SIZE": 16384, "GL_MAX_VIEWPORT_DIMS": (16384, 4096)}
    check_render_size(info, 8192, 4096)
    with pytest.raises(ConfigError) as e:
        check_render_size(info, 4000, 4097)
    msg = str(e.value)
    assert "'4000x4097'" in msg and "8192x4096 at most" in msg and "--size, e.g. 4000x4096" in msg
    assert "\n" not in msg


def test_animate_refuses_a_size_beyond_the_gl_limit_before_writing(tmp_path, monkeypatch):
    from synthetic import boxes_character

    import rig2wave.render.raster as raster
    from rig2wave.animate import AnimateConfig, animate
    from rig2wave.domain import rest_motion

    real = raster.check_render_size
    monkeypatch.setattr(raster, "check_render_size", lambda info, w, h: real({"GL_MAX_TEXTURE_SIZE": 48}, w, h))
    c = boxes_character()
    with pytest.raises(ConfigError, match=r"^animate.size = '64x64' is larger than this OpenGL driver renders "
                                          r"\(48x48 at most\); choose a smaller --size, e.g. 48x48$"):
        animate(c, rest_motion(c.skeleton, 2, fps=8.0), AnimateConfig(size="64x64", glb=False), tmp_path / "anim")
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written, no temp folder left
