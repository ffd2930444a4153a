"""rig2wave scene: an AnimatedDrawings MVC scene config (several characters, a background) as one video."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

import body_plans as bp
from rig2wave.cli import main
from rig2wave.io.files import write_image

RETARGET = """char_starting_location: [{x}, 0.0, {z}]
char_joint_bvh_joints_mapping:
  left_elbow: !!python/tuple [LeftArm, LeftForeArm]
  left_hand: !!python/tuple [LeftForeArm, LeftHand]
  right_elbow: !!python/tuple [RightArm, RightForeArm]
  right_hand: !!python/tuple [RightForeArm, RightHand]
  left_knee: !!python/tuple [LeftUpLeg, LeftLeg]
  left_foot: !!python/tuple [LeftLeg, LeftFoot]
  right_knee: !!python/tuple [RightUpLeg, RightLeg]
  right_foot: !!python/tuple [RightLeg, RightFoot]
  torso: !!python/tuple [Hips, Spine1]
  neck: !!python/tuple [Hips, Head]
"""


def _scene(tmp_path, video="./video.gif", background=True):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "motion"))
    from bvh_conventions import write_convention

    root = tmp_path / "examples"
    (root / "bvh").mkdir(parents=True)
    write_convention(root / "bvh" / "walk.bvh", "upright", "y", 100.0, frames=12)
    (root / "config").mkdir()
    (root / "config" / "walk.yaml").write_text("filepath: examples/bvh/walk.bvh\nstart_frame_idx: 2\n"
                                              "end_frame_idx: 8\nup: +y\nscale: 0.025\n")
    chars = []
    for k, (plan, x, z) in enumerate((("six_arms", -0.4, -1.0), ("quadruped", 0.4, -0.5))):
        bp.write_character(plan, root / "characters" / plan)
        (root / "config" / f"r{k}.yaml").write_text(RETARGET.format(x=x, z=z))
        chars.append(f"  - character_cfg: examples/characters/{plan}/char_cfg.yaml\n"
                     f"    motion_cfg: examples/config/walk.yaml\n    retarget_cfg: examples/config/r{k}.yaml\n")
    bg = ""
    if background:
        write_image(root / "bg.png", np.full((30, 40, 3), (10, 120, 200), np.uint8))
        bg = "  BACKGROUND_IMAGE: examples/bg.png\n"
    cfg = root / "config" / "scene.yaml"
    cfg.write_text("scene:\n  ANIMATED_CHARACTERS:\n" + "".join(chars) +
                   f"view:\n  WINDOW_DIMENSIONS: [96, 64]\n{bg}controller:\n  MODE: video_render\n"
                   f"  OUTPUT_VIDEO_PATH: {video}\n")
    return cfg


def test_scene_renders_every_character_over_the_background(tmp_path):
    cfg = _scene(tmp_path)
    out = tmp_path / "out"
    assert main(["scene", str(cfg), "--out", str(out), "--quiet"]) == 0
    gif = Image.open(out / "video.gif")
    assert gif.size == (96, 64) and gif.n_frames == 6  # the motion config's frames [2, 8)
    frame = np.asarray(gif.convert("RGB"))
    assert np.abs(frame[0, 0].astype(int) - (10, 120, 200)).max() <= 12  # the background shows
    assert (np.abs(frame.astype(int) - (10, 120, 200)).max(axis=-1) > 40).mean() > 0.05  # characters drawn
    for k in (0, 1):
        assert len(list((out / "characters" / str(k) / "frames").glob("*.png"))) == 6
    run = json.loads((out / "run.json").read_text())
    assert run["command"] == "scene" and len(run["characters"]) == 2


def test_scene_errors_name_the_config(tmp_path, capsys):
    cfg = _scene(tmp_path, video="./video.avi", background=False)
    assert main(["scene", str(cfg), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "OUTPUT_VIDEO_PATH './video.avi' must end in .gif or .mp4" in capsys.readouterr().err
    (tmp_path / "examples/characters/quadruped/mask.png").unlink()
    cfg.write_text(cfg.read_text().replace("video.avi", "video.mp4"))
    assert main(["scene", str(cfg), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "has no mask.png beside it" in err and str(cfg) in err
    assert not (tmp_path / "o").exists()
