"""Joints no motion drives: extra heads move like the head, tails keep their rest pose on the hips, virtual
arms are driven but skin nothing."""

from __future__ import annotations

import numpy as np
import pytest

import body_plans as bp
from rig2wave.motion import load_source, retarget


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig

    out = {}
    for plan in ("tail", "two_heads"):
        p = bp.write_character(plan, tmp_path_factory.mktemp(plan))
        out[plan] = build_character(BuildConfig(drawing=DrawingConfig(image=str(p["image"]), mask=str(p["mask"]),
                                                                      joints=str(p["joints"]))))
    return out


def test_tail_keeps_its_rest_pose_on_the_hips(built):
    sk = built["tail"].skeleton
    m = retarget(load_source("walk"), sk)
    assert sk.names[sk.parents[sk.index("tail1")]] == "hips"
    for n in ("tail1", "tail2", "tail3"):
        assert m.meta["kinds"][n] == "follow"
        np.testing.assert_allclose(m.rotations[:, sk.index(n)], np.broadcast_to(np.eye(3), (m.num_frames, 3, 3)),
                                   atol=1e-6)


def test_extra_head_moves_like_the_head(built):
    sk = built["two_heads"].skeleton
    m = retarget(load_source("dance"), sk)
    assert m.meta["kinds"]["head_2"] == "twin"
    np.testing.assert_allclose(m.rotations[:, sk.index("head_2")], m.rotations[:, sk.index("head")], atol=1e-6)
    assert np.ptp(m.rotations[:, sk.index("head"), 0, 1]) > 0.01  # the head does move in the dance
