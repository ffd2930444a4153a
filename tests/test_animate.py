import json
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).parent / "render"))
from synthetic import boxes_character  # noqa: E402

from rig2wave.animate import AnimateConfig, animate  # noqa: E402
from rig2wave.domain import rest_motion  # noqa: E402
from rig2wave.errors import ConfigError, InputError, Rig2WaveError  # noqa: E402
from rig2wave.render.guidance import SEQUENCES  # noqa: E402


def _motion(c, F=6):
    m = rest_motion(c.skeleton, F, fps=12.0)
    m.rotations[:, 0] = Rotation.from_euler("y", np.linspace(0, np.pi, F)[:, None]).as_matrix()
    m.rotations[:, c.skeleton.index("left_forearm")] = Rotation.from_euler(
        "z", np.linspace(0, 1.2, F)[:, None]).as_matrix()
    m.meta["source"] = "test"
    return m


CFG = dict(size="64x48", glb=False)


def test_animation_folder_layout(tmp_path):
    c = boxes_character()
    out = animate(c, _motion(c), AnimateConfig(**CFG), tmp_path / "anim")
    g = out / "guidance"
    for s in SEQUENCES:
        assert sorted(p.name for p in (g / s).iterdir()) == [f"{i:04d}.png" for i in range(6)]
    for r in ("image.png", "image_nc.png", "pose.png", "mask.png"):
        assert (g / "ref" / r).is_file()
    meta = json.loads((g / "meta.json").read_text())
    assert meta["size"] == [64, 48] and meta["num_frames"] == 6 and meta["fps"] == 12.0
    assert meta["pose_channel_order"] == "unianimate"
    assert np.asarray(Image.open(g / "coarse" / "0000.png")).shape == (48, 64, 3)
    assert np.asarray(Image.open(g / "depth" / "0003.png")).dtype == np.uint16
    m = np.asarray(Image.open(g / "mask" / "0005.png"))
    cm = np.asarray(Image.open(g / "coarse_masked" / "0005.png"))
    assert m.max() == 255 and (cm[m == 255] == 0).all()
    assert len(list((out / "frames").iterdir())) == 6
    assert (out / "video.mp4").stat().st_size > 0 and Image.open(out / "video.gif").n_frames == 6
    run = json.loads((out / "run.json").read_text())
    assert run["command"] == "animate" and run["num_frames"] == 6 and run["config"]["size"] == "64x48"
    # the rest frame of the reference equals the rest render in the same framing
    assert np.array_equal(np.asarray(Image.open(g / "ref" / "mask.png")) > 0,
                          np.asarray(Image.open(g / "silhouette" / "0000.png")) > 0)


def test_deterministic_and_dqs(tmp_path):
    c = boxes_character()
    a = animate(c, _motion(c), AnimateConfig(formats=("png",), **CFG), tmp_path / "a")
    b = animate(c, _motion(c), AnimateConfig(formats=("png",), **CFG), tmp_path / "b")
    d = animate(c, _motion(c), AnimateConfig(formats=("png",), skinning="dqs", **CFG), tmp_path / "d")
    for f in ("frames/0004.png", "guidance/pose/0004.png", "guidance/depth/0004.png"):
        assert (a / f).read_bytes() == (b / f).read_bytes()
    # rigid boxes: DQS and LBS agree
    assert np.array_equal(np.asarray(Image.open(a / "frames/0004.png")), np.asarray(Image.open(d / "frames/0004.png")))


def test_transparent_frames(tmp_path):
    c = boxes_character()
    out = animate(c, _motion(c, 2), AnimateConfig(formats=("png", "gif"), transparent=True, **CFG), tmp_path / "t")
    f = np.asarray(Image.open(out / "frames" / "0000.png"))
    assert f.shape == (48, 64, 4) and f[0, 0, 3] == 0 and f[..., 3].max() == 255


def test_bad_motion_is_clear_error_and_writes_nothing(tmp_path):
    c = boxes_character()
    zero = rest_motion(c.skeleton, 0)
    with pytest.raises(InputError, match="no frames"):
        animate(c, zero, AnimateConfig(**CFG), tmp_path / "z")
    nan = _motion(c)
    nan.root_positions[2, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        animate(c, nan, AnimateConfig(**CFG), tmp_path / "n")
    assert list(tmp_path.iterdir()) == []


def test_malformed_bvh_surfaces_motion_error(tmp_path):
    if not hasattr(pytest.importorskip("rig2wave.motion"), "retarget"):
        pytest.skip("rig2wave.motion.retarget not landed yet")
    bvh = tmp_path / "bad.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    c = boxes_character()
    with pytest.raises(Rig2WaveError):
        animate(c, bvh, AnimateConfig(**CFG), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_unwritable_output_and_failure_midway(tmp_path, monkeypatch):
    c = boxes_character()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(InputError, match="not writable|not a directory"):
        animate(c, _motion(c), AnimateConfig(**CFG), blocker / "anim")
    with pytest.raises(InputError, match="not a directory"):
        animate(c, _motion(c), AnimateConfig(**CFG), blocker)
    # a failure during rendering leaves no partial folder or video, and keeps an earlier output
    good = animate(c, _motion(c), AnimateConfig(**CFG), tmp_path / "anim")
    before = (good / "video.mp4").read_bytes()
    import rig2wave.animate as A

    calls = {"n": 0}
    real = A.draw_openpose

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] > 3:
            raise RuntimeError("boom")
        return real(*a, **k)

    monkeypatch.setattr(A, "draw_openpose", flaky)
    with pytest.raises(RuntimeError):
        animate(c, _motion(c), AnimateConfig(**CFG), tmp_path / "anim")
    assert (good / "video.mp4").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anim", "file"]


def test_config_errors():
    with pytest.raises(ConfigError, match="WIDTHxHEIGHT"):
        AnimateConfig(size="big").validate()
    with pytest.raises(ConfigError, match="skinning"):
        AnimateConfig(skinning="cor").validate()
    with pytest.raises(ConfigError, match="formats"):
        AnimateConfig(formats=("avi",)).validate()
