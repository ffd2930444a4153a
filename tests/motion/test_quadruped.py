"""Quadrupeds animated from human motion: a horizontal spine stays horizontal, the body walks where it faces,
the human legs drive the hind legs and the front legs (a trot by default, same side as AD's four_legs)."""

from __future__ import annotations

import numpy as np
import pytest

from rig2wave.domain import CANONICAL_JOINTS, Skeleton, forward_kinematics
from rig2wave.motion import MotionConfig, load_source, retarget

# a side-view animal facing +X as a drawing lifts it: every joint at z = 0, left/right legs apart in x
_POS = {"hips": (0.0, 0.9), "spine": (0.3, 0.92), "chest": (0.6, 0.95), "neck": (0.72, 1.12),
        "head": (0.8, 1.25), "head_top": (0.86, 1.42), "nose": (0.9, 1.3), "right_eye": (0.84, 1.33),
        "left_eye": (0.87, 1.33), "right_ear": (0.8, 1.36), "left_ear": (0.83, 1.36),
        "right_shoulder": (0.56, 0.94), "right_arm": (0.55, 0.85), "right_forearm": (0.55, 0.45),
        "right_hand": (0.55, 0.05), "left_shoulder": (0.64, 0.94), "left_arm": (0.65, 0.85),
        "left_forearm": (0.65, 0.45), "left_hand": (0.65, 0.05),
        "right_up_leg": (-0.05, 0.85), "right_leg": (-0.05, 0.45), "right_foot": (-0.05, 0.05),
        "left_up_leg": (0.05, 0.85), "left_leg": (0.05, 0.45), "left_foot": (0.05, 0.05)}


def quadruped(facing: float = 1.0) -> Skeleton:
    names = [n for n, _ in CANONICAL_JOINTS]
    parents = np.array([-1 if p is None else names.index(p) for _, p in CANONICAL_JOINTS])
    rest = np.array([(facing * x, y, 0.0) for x, y in (_POS[n] for n in names)], np.float32)
    return Skeleton(names, parents, rest)


def _positions(sk, cfg=None, motion="walk"):
    m = retarget(load_source(motion), sk, cfg)
    return m, forward_kinematics(sk, m)[..., :3, 3].astype(np.float64)


def _tilt_deg(P, sk):
    d = P[:, sk.index("chest")] - P[:, sk.index("hips")]
    return np.degrees(np.arctan2(d[:, 1], np.linalg.norm(d[:, [0, 2]], axis=1)))


@pytest.mark.parametrize("facing", [1.0, -1.0])
def test_quadruped_stays_horizontal_through_a_walk(facing):
    sk = quadruped(facing)
    m, P = _positions(sk)
    assert m.meta["body_plan"] == "quadruped"
    rest_tilt = _tilt_deg(sk.rest_positions[None].astype(np.float64), sk)[0]
    assert np.abs(_tilt_deg(P, sk) - rest_tilt).max() < 0.5  # the spine stays horizontal
    travel = P[-1, sk.index("hips")] - P[0, sk.index("hips")]
    assert facing * travel[0] > 1.0 and abs(travel[2]) < 0.1 * abs(travel[0])  # walks where it faces
    head_over_hips = P[:, sk.index("head"), 1] - P[:, sk.index("hips"), 1]
    assert head_over_hips.min() > 0.2  # the head is not dropped or stood on
    for foot in ("left_foot", "right_foot", "left_hand", "right_hand"):  # four feet reach the ground
        y = P[:, sk.index(foot), 1]
        assert y.min() == pytest.approx(0.05, abs=0.03) and y.max() < 0.4, foot
    # the legs swing: each upper leg turns by more than 15 degrees over the walk
    for a, b in (("right_arm", "right_forearm"), ("left_up_leg", "left_leg")):
        d = P[:, sk.index(b)] - P[:, sk.index(a)]
        ang = np.degrees(np.arctan2(d[:, 0], -d[:, 1]))
        assert np.ptp(ang) > 15.0, a


def test_as_a_biped_it_would_stand_up():
    """The same skeleton declared a biped is stood upright like a human: the test above can fail."""
    sk = quadruped()
    _, P = _positions(sk, MotionConfig(body_plan="biped"))
    assert _tilt_deg(P, sk).mean() > 45.0


@pytest.mark.parametrize("mode, partner", [("diagonal", "left_foot"), ("same_side", "right_foot")])
def test_front_legs_follow_the_source_legs(mode, partner):
    sk = quadruped()
    _, P = _positions(sk, MotionConfig(front_legs=mode))
    hips = P[:, sk.index("hips"), 0]
    front = P[:, sk.index("right_hand"), 0] - P[:, sk.index("chest"), 0]
    hind = P[:, sk.index(partner), 0] - hips
    assert np.corrcoef(front, hind)[0, 1] > 0.8


def test_ad_four_legs_config_drives_front_legs_on_the_same_side(shared_data, tmp_path):
    sk = quadruped()
    cfg = MotionConfig(mapping=str(shared_data / "config/retarget/four_legs.yaml"))
    _, P = _positions(sk, cfg, motion=str(shared_data / "bvh/fair1/dab.bvh"))
    front = P[:, sk.index("right_hand"), 0] - P[:, sk.index("chest"), 0]
    same = P[:, sk.index("right_foot"), 0] - P[:, sk.index("hips"), 0]
    assert np.corrcoef(front, same)[0, 1] > 0.8


def test_built_quadruped_drawing_walks_horizontally(tmp_path):
    """The generated four-legged char_cfg (AD's *_f / *_b naming), built: detected, horizontal, walking."""
    import body_plans as bp
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig

    p = bp.write_character("quadruped", tmp_path / "q")
    ch = build_character(BuildConfig(drawing=DrawingConfig(image=str(p["image"]), mask=str(p["mask"]),
                                                           joints=str(p["joints"]))))
    sk = ch.skeleton
    assert ch.drawing.meta["body_plan"] == "quadruped"
    m, P = _positions(sk)
    assert m.meta["body_plan"] == "quadruped"
    rest_tilt = _tilt_deg(sk.rest_positions[None].astype(np.float64), sk)[0]
    assert np.abs(_tilt_deg(P, sk) - rest_tilt).max() < 0.5
    assert P[-1, 0, 0] - P[0, 0, 0] > 1.0  # it faces image-right and walks that way
