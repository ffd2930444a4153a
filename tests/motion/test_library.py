import numpy as np
import pytest

from rig2wave.cli import main
from rig2wave.errors import InputError
from rig2wave.motion import export_builtin, list_motions, load_source
from rig2wave.motion import rotations as rot
from rig2wave.motion.bvh import parse_bvh

REQUIRED_CLIPS = {"idle", "walk", "run", "wave", "jump", "spin", "dance", "bow"}


def _feet(src):
    return [src.index(src.joint_map["left_foot"]), src.index(src.joint_map["right_foot"])]


def test_list_has_required_clips_and_each_is_sane():
    names = [n for n, _ in list_motions()]
    assert REQUIRED_CLIPS <= set(names)
    for n in names:
        s = load_source(n)
        assert s.fps == 30.0 and 2.0 <= s.duration_s <= 6.0, n
        W, P = s.fk()
        assert np.isfinite(P).all()
        rest = s.rest_positions()
        clearance = P[:, _feet(s), 1] - rest[_feet(s), 1]
        assert clearance.min() > -1e-6, n  # never below the ground
        if n not in ("jump", "run"):  # flight phases
            assert np.abs(clearance.min(axis=1)).max() < 0.06, n  # a foot (nearly) on the ground
        # continuity: no local rotation jump above 30 degrees between frames
        step = rot.rotation_angle(np.swapaxes(s.rotations[:-1], -1, -2) @ s.rotations[1:])
        assert np.degrees(step).max() < 30, n


def test_same_clip_twice_is_identical():
    a, b = load_source("dance"), load_source("dance")
    np.testing.assert_array_equal(a.rotations, b.rotations)
    np.testing.assert_array_equal(a.translations, b.translations)


def test_walk_and_run_move_forward_without_foot_slide():
    for n, speed in (("walk", 1.0), ("run", 2.5)):
        s = load_source(n)
        _, P = s.fk()
        assert (P[-1, 0, 2] - P[0, 0, 2]) / s.duration_s > speed
        feet = _feet(s)
        low = np.argmin(P[:, feet, 1], axis=1)
        f = np.array(feet)[low]
        same = low[1:] == low[:-1]
        slide = np.linalg.norm(P[1:, :, [0, 2]][np.arange(len(f) - 1), f[1:]] -
                               P[:-1, :, [0, 2]][np.arange(len(f) - 1), f[1:]], axis=-1)[same]
        h = P[:, :, 1] - s.rest_positions()[feet[0], 1]
        n = np.arange(len(f) - 1)
        planted = ((h[1:][n, f[1:]] < 1e-3) & (h[:-1][n, f[1:]] < 1e-3))[same]  # planted in both frames
        assert slide[planted].max() < 0.005, n  # planted foot moves < 5 mm per frame


def test_spin_turns_360_and_loops_in_place():
    s = load_source("spin")
    _, P = s.fk()
    lat = P[:, s.index("LeftUpLeg")] - P[:, s.index("RightUpLeg")]
    yaw = np.unwrap(np.arctan2(-lat[:, 2], lat[:, 0]))
    assert np.degrees(yaw[-1] - yaw[0]) == pytest.approx(360, abs=1)
    np.testing.assert_allclose(P[-1, 0], P[0, 0], atol=0.02)


@pytest.mark.parametrize("name", ["idle", "dance"])
def test_loopable_clips_wrap_smoothly(name):
    s = load_source(name)
    gap = rot.rotation_angle(np.swapaxes(s.rotations[-1], -1, -2) @ s.rotations[0])
    inner = rot.rotation_angle(np.swapaxes(s.rotations[:-1], -1, -2) @ s.rotations[1:]).max(axis=0)
    assert np.all(gap <= inner * 1.5 + 1e-6)


def test_jump_leaves_the_ground():
    s = load_source("jump")
    _, P = s.fk()
    clearance = P[:, _feet(s), 1].min(axis=1) - s.rest_positions()[_feet(s)[0], 1]
    assert clearance.max() > 0.15


def test_unknown_name_lists_valid_names():
    with pytest.raises(InputError) as exc:
        load_source("moonwalk")
    assert all(n in str(exc.value) for n in REQUIRED_CLIPS)
    with pytest.raises(InputError, match="does not exist"):
        load_source("missing.bvh")


def test_export_reads_back(tmp_path):
    paths = export_builtin(tmp_path)
    assert {p.stem for p in paths} >= REQUIRED_CLIPS
    s = load_source("wave")
    back = load_source(tmp_path / "wave.bvh")
    np.testing.assert_allclose(back.rotations, s.rotations, atol=1e-6)
    assert parse_bvh(tmp_path / "wave.bvh").num_frames == s.num_frames


def test_motions_command(capsys, tmp_path):
    assert main(["motions"]) == 0
    out = capsys.readouterr().out
    assert "name" in out and "seconds" in out and all(n in out for n in REQUIRED_CLIPS)
    assert " 126 " in out  # walk: 4.2 s at 30 fps
    assert main(["motions", "--export", str(tmp_path)]) == 0
    assert main(["motions", str(tmp_path / "walk.bvh")]) == 0
    assert "left_up_leg" in capsys.readouterr().out
    assert main(["motions", str(tmp_path / "nope.bvh")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_motion_arguments_reach_the_config(shared_data, capsys):
    import argparse

    from rig2wave.commands.motions import add_motion_arguments, motion_overrides

    p = argparse.ArgumentParser()
    add_motion_arguments(p)
    assert motion_overrides(p.parse_args([])) == {}
    o = motion_overrides(p.parse_args(["--up-axis", "y", "--unit", "0.01", "--heading", "source", "--no-foot-cleanup"]))
    assert o == {"up_axis": "y", "unit": 0.01, "heading": "source", "foot_cleanup": False}
    assert motion_overrides(p.parse_args(["--unit", "cm"]))["unit"] == "cm"
    bvh = str(shared_data / "bvh" / "fair1" / "dab.bvh")
    assert main(["motions", bvh, "--unit", "cm"]) == 0
    assert "up axis z, 0.01 m per unit" in capsys.readouterr().out
    assert main(["motions", bvh, "--up-axis", "y"]) == 2  # wrong axis: the rest pose lies down, clear error


def test_motion_stage_imports_without_torch_or_scipy():
    import subprocess
    import sys

    code = ("import sys; from rig2wave.motion import load_source, retarget, reference_skeleton; "
            "retarget(load_source('walk'), reference_skeleton()); "
            "print('torch' in sys.modules, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]  # pure numpy
