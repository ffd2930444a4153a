"""Floors on cloth of a generated drawing (issue 11), with dynamics on: in a turn the dress stays one sheet
(edge stretch <= 2x its rest length) and the legs do not poke through it (<= 5 mm); in the built-in jump
(deep knee bends) the sheet holds (measured 1.97x) but the thighs still come through the front (measured
48 mm: not held here). Plain skinning (dynamics off) keeps the sheet too, thanks to the build's cloth weights
(bone heat alone tore it 25x between the legs)."""

from __future__ import annotations

import numpy as np
import pytest

from rig2wave.animate import AnimateConfig, load_motion
from rig2wave.assets.testset import SPECS, write_character
from rig2wave.build import BuildConfig, build_character
from rig2wave.domain import forward_kinematics, skinning_transforms
from rig2wave.drawing import DrawingConfig
from rig2wave.dynamics import DynamicsConfig, simulate_detailed
from rig2wave.evaluation import quality as Q
from rig2wave.motion.config import MotionConfig
from rig2wave.render.skinning import SKINNING


@pytest.fixture(scope="module")
def dress(tmp_path_factory):
    spec = next(s for s in SPECS if s.name == "long_dress")
    files = write_character(spec, tmp_path_factory.mktemp("dress"), 0)
    dc = DrawingConfig(image=str(files["drawing"]), mask=str(files["mask"]), joints=str(files["joints"]),
                       **{k: str(files[k]) for k in ("hair_front", "sdi_front", "sdi_back")})
    return build_character(BuildConfig(drawing=dc))


def leg_capsules(ch, world):
    """The four leg bones, rest (4, 2, 3) and per frame (F, 4, 2, 3), radius half the shin's width."""
    names = ch.skeleton.names
    bones = [(f"{s}_{a}", f"{s}_{b}") for s in ("right", "left") for a, b in (("up_leg", "leg"), ("leg", "foot"))]
    idx = np.array([[names.index(a), names.index(b)] for a, b in bones])
    P = ch.skeleton.rest_positions.astype(np.float64)
    v = ch.mesh.vertices[ch.mesh.part == 0]
    r = [0.5 * Q.section_extent(v, P[names.index(f"{s}_leg")], P[names.index(f"{s}_foot")], 0.5, 0.015, 0.08)[0]
         for s in ("right", "right", "left", "left")]
    return P[idx], world[:, :, :3, 3][:, idx], np.array(r)


@pytest.mark.parametrize("motion, stretch, pen_m", [("spin", 2.0, 0.005), ("jump", 2.2, None)])
def test_dress_stays_one_sheet_and_clears_the_legs(dress, motion, stretch, pen_m):
    ch = dress
    m = load_motion(motion, ch, AnimateConfig(motion=MotionConfig(end=36, fps=30.0)))
    world = forward_kinematics(ch.skeleton, m)
    rest = ch.mesh.vertices
    kin = SKINNING["lbs"](rest, ch.skin_joints, ch.skin_weights, skinning_transforms(ch.skeleton, world))
    res = simulate_detailed(ch, world, kin, m.fps, DynamicsConfig())
    cloth = np.where(ch.mesh.part == 0, res.weight, 0.0)
    assert (cloth >= 0.5).sum() > 500  # the dress is simulated
    assert np.abs(res.vertices - kin)[:, cloth >= 0.5].max() > 0.005  # and moves
    assert Q.edge_stretch(rest, kin, ch.mesh.faces, cloth) <= 2.0  # plain skinning: no tear between the legs
    assert Q.edge_stretch(rest, res.vertices, ch.mesh.faces, cloth) <= stretch  # measured 1.40 / 1.97
    if pen_m is not None:
        c = cloth >= 0.5
        assert Q.penetration(rest[c], res.vertices[:, c], *leg_capsules(ch, world)) <= pen_m  # measured 0.0
