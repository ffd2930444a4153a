"""Floors on cloth of a generated drawing (issue 11), with dynamics on: in a turn and in the built-in jump (deep
knee bends) the dress stays one sheet (edge stretch measured 1.50 / 1.65 x its rest length, held at 1.6 / 1.8)
and the legs do not poke through it (measured 0.1 / 1.7 mm against each leg bone's own collider radius, held at
5 mm; before the cloth lattice the jump's thighs came 48 mm through the front). Plain skinning (dynamics off)
keeps the sheet too, thanks to the build's cloth weights (bone heat alone tore it 25x between the legs)."""

from __future__ import annotations

import numpy as np
import pytest

from rig2wave.animate import AnimateConfig, load_motion
from rig2wave.assets.testset import SPECS, write_character
from rig2wave.build import BuildConfig, build_character
from rig2wave.domain import forward_kinematics, skinning_transforms
from rig2wave.drawing import DrawingConfig
from rig2wave.dynamics import DynamicsConfig, simulate_detailed
from rig2wave.dynamics.colliders import bone_capsules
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
    """The four leg bones, rest (4, 2, 3) and per frame (F, 4, 2, 3), each with its own collider radius."""
    caps = bone_capsules(ch)
    P = ch.skeleton.rest_positions.astype(np.float64)
    return P[caps.joints], world[:, :, :3, 3][:, caps.joints], caps.radius


@pytest.mark.parametrize("motion, stretch, pen_m", [("spin", 1.6, 0.005), ("jump", 1.8, 0.005)])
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
    assert Q.edge_stretch(rest, res.vertices, ch.mesh.faces, cloth) <= stretch  # measured 1.50 / 1.65
    c = cloth >= 0.5
    assert Q.penetration(rest[c], res.vertices[:, c], *leg_capsules(ch, world)) <= pen_m  # measured 0.1 / 1.7 mm
