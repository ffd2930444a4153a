"""Floors on cloth of generated drawings (issue 11), with dynamics on: in a turn, in the built-in jump (deep
knee bends) and in the built-in run (fast strides) the dress stays one sheet (edge stretch measured 1.50 / 1.50 /
1.63 x its rest length, held at 1.6 / 1.8 / 1.8) and the legs do not poke through it (measured 0.1 / 0.2 / 0.8 mm
against each leg bone's own collider radius, held at 5 mm; before the cloth lattice the jump's thighs came 48 mm
through the front, before the lattice's extra rounds and rest sides the run 2.01 x / 8.8 mm), nor through a
flared skirt in the run (bob_skirt_raised: 1.52 x / 2.4 mm, held at 1.7 x / 5 mm; was 1.67 x / 36.2 mm: the
thigh came through between lattice nodes that had no rest side of it). Plain skinning (dynamics off) keeps the
dress too in the turn and the jump, thanks to the build's cloth weights (bone heat alone tore it 25x between the
legs); in the run plain skinning stretches it 2.5 x, which the dynamics undo."""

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


def _build(name, tmp_path_factory):
    spec = next(s for s in SPECS if s.name == name)
    files = write_character(spec, tmp_path_factory.mktemp(name), 0)
    dc = DrawingConfig(image=str(files["drawing"]), mask=str(files["mask"]), joints=str(files["joints"]),
                       **{k: str(files[k]) for k in ("hair_front", "sdi_front", "sdi_back")})
    return build_character(BuildConfig(drawing=dc))


@pytest.fixture(scope="module")
def drawings(tmp_path_factory):
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = _build(name, tmp_path_factory)
        return cache[name]
    return get


def leg_capsules(ch, world):
    """The four leg bones, rest (4, 2, 3) and per frame (F, 4, 2, 3), each with its own collider radius."""
    caps = bone_capsules(ch)
    P = ch.skeleton.rest_positions.astype(np.float64)
    return P[caps.joints], world[:, :, :3, 3][:, caps.joints], caps.radius


@pytest.mark.parametrize("name, motion, stretch, pen_m", [("long_dress", "spin", 1.6, 0.005),
                                                      ("long_dress", "jump", 1.8, 0.005),
                                                      ("long_dress", "run", 1.8, 0.005),
                                                      ("bob_skirt_raised", "run", 1.7, 0.005)])
def test_dress_stays_one_sheet_and_clears_the_legs(drawings, name, motion, stretch, pen_m):
    ch = drawings(name)
    m = load_motion(motion, ch, AnimateConfig(motion=MotionConfig(end=36, fps=30.0)))
    world = forward_kinematics(ch.skeleton, m)
    rest = ch.mesh.vertices
    kin = SKINNING["lbs"](rest, ch.skin_joints, ch.skin_weights, skinning_transforms(ch.skeleton, world))
    res = simulate_detailed(ch, world, kin, m.fps, DynamicsConfig())
    cloth = np.where(ch.mesh.part == 0, res.weight, 0.0)
    assert (cloth >= 0.5).sum() > 500  # the dress is simulated
    assert np.abs(res.vertices - kin)[:, cloth >= 0.5].max() > 0.005  # and moves
    if motion != "run":
        assert Q.edge_stretch(rest, kin, ch.mesh.faces, cloth) <= 2.0  # plain skinning: no tear between the legs
    assert Q.edge_stretch(rest, res.vertices, ch.mesh.faces, cloth) <= stretch  # measured 1.50 / 1.50 / 1.63 / 1.52
    c = cloth >= 0.5
    assert Q.penetration(rest[c], res.vertices[:, c], *leg_capsules(ch, world)) <= pen_m  # 0.1 / 0.2 / 0.8 / 2.4 mm
