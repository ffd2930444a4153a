"""Up axis and units of any exporter: rest bones along X, Y or Z, Y-up and Z-up files, cm and m, T- and A-pose."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bvh_conventions import write_convention
from rig2wave.errors import InputError
from rig2wave.motion import MotionConfig, load_source, retarget
from rig2wave.motion.library import reference_skeleton

CASES = list(itertools.product(("upright", "along_x", "along_z"), ("y", "z"), ("m", "cm"), ("a", "t")))


@pytest.mark.parametrize("rest, up, unit, pose", CASES)
def test_every_convention_reads_back_the_same_motion(tmp_path, rest, up, unit, pose):
    path, orig = write_convention(tmp_path / "m.bvh", rest, up, 100.0 if unit == "cm" else 1.0, pose)
    s = load_source(path, MotionConfig(unit=unit))
    assert s.meta["up_axis"] == up
    _, P = s.fk()
    _, P0 = orig.fk()
    np.testing.assert_allclose(P, P0, atol=2e-4)  # 6 decimals in the file
    # the automatic unit finds metres from the standing hip height either way (rest or frames)
    auto = load_source(path)
    assert auto.meta["metres_per_unit"] * (100.0 if unit == "cm" else 1.0) == pytest.approx(
        0.9 / (orig.rest_positions()[0, 1] - orig.rest_positions()[:, 1].min()), rel=0.03)


@pytest.mark.parametrize("rest, up", [("along_x", "y"), ("along_z", "z"), ("upright", "z")])
def test_retargeted_character_stands_upright(tmp_path, rest, up):
    path, _ = write_convention(tmp_path / "m.bvh", rest, up, 100.0)
    sk = reference_skeleton()
    m = retarget(load_source(path), sk)
    from rig2wave.domain import forward_kinematics

    P = forward_kinematics(sk, m)[..., :3, 3]
    up_vec = P[:, sk.index("head")] - P[:, sk.index("hips")]
    assert (up_vec[:, 1] > 0.8 * np.linalg.norm(up_vec, axis=-1)).all()


def test_rokoko_like_declared_up_is_accepted(tmp_path):
    """Rest bones along +X, the file declares +Y up (jesse_dance.bvh): auto and y both read it."""
    path, _ = write_convention(tmp_path / "m.bvh", "along_x", "y", 100.0)
    for axis in ("auto", "y", "+y"):
        assert load_source(path, MotionConfig(up_axis=axis).validate()).meta["up_axis"] == "y"


def test_wrong_up_axis_names_the_right_one(tmp_path):
    path, _ = write_convention(tmp_path / "m.bvh", "upright", "y")
    with pytest.raises(InputError, match="looks like 'y': pass --up-axis y") as e:
        load_source(path, MotionConfig(up_axis="z"))
    assert str(path) in str(e.value)


def test_unclear_up_axis_lists_the_axes_not_auto(tmp_path):
    """A body lying diagonally in rest and frames: the message offers the axes, never 'use auto'."""
    from bvh_conventions import re_rest
    from rig2wave.motion import rotations as rot
    from rig2wave.motion.bvh import write_bvh
    from rig2wave.motion.library import builtin_source

    s = builtin_source("walk")
    Q = rot.axis_rotation("Z", np.pi / 4) @ rot.axis_rotation("X", np.pi / 5)
    tilted = re_rest(s, "Hips", Q)
    R = tilted.rotations.copy()
    R[:, 0] = Q @ R[:, 0]  # the frames lie the same way
    p = write_bvh(tmp_path / "d.bvh", s.names, s.parents, tilted.offsets, R, s.translations[:, 0], s.fps,
                  end_site=s.end_site)
    for axis in ("auto", "y"):
        with pytest.raises(InputError) as e:
            load_source(p, MotionConfig(up_axis=axis))
        assert "one of y, z, x, -y, -z, -x" in str(e.value) and "(or auto)" not in str(e.value)
