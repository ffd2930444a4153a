"""The bundled example (long hair, skirt, SDI masks) under the shared BVH motions: no dynamic hair
vertex inside the body colliders, nothing moves outside the regions."""

import numpy as np
import pytest

from rig2wave.domain import forward_kinematics, skinning_transforms
from rig2wave.dynamics import DynamicsConfig, simulate_detailed
from rig2wave.dynamics.chains import point_segment_distance
from rig2wave.dynamics.simulate import build_rig
from rig2wave.render.skinning import lbs

BVH = ["cmu1/jumping_jacks.bvh", "fair1/dab.bvh", "fair1/jumping.bvh"]


@pytest.fixture(scope="module")
def example():
    from rig2wave.assets import example_paths
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig

    p = example_paths()
    return build_character(BuildConfig(drawing=DrawingConfig(
        image=str(p["drawing"]), hair_front=str(p["hair_front"]), sdi_front=str(p["sdi_front"]),
        sdi_back=str(p["sdi_back"]), joints=str(p["joints"]) if "joints" in p else None)))


def penetration(rig, region, joint_pos, verts, sel):
    """(n,) deepest penetration (m) of the vertices ``sel`` into the region's capsules over all frames."""
    A, B = rig.capsules.endpoints(joint_pos)
    rad = rig.vertex_radius[region]
    depth = np.full(len(sel), -np.inf)
    for f in range(len(verts)):
        d, _ = point_segment_distance(verts[f, sel, None, :].astype(np.float64), A[f][None], B[f][None])
        depth = np.maximum(depth, (rad[None] - d).max(1))
    return depth


@pytest.mark.parametrize("bvh", BVH)
def test_hair_stays_outside_the_body(shared_data, example, bvh):
    from rig2wave.motion import MotionConfig, load_source, retarget

    ch = example
    m = retarget(load_source(str(shared_data / "bvh" / bvh)), ch.skeleton, MotionConfig(end=90))
    world = forward_kinematics(ch.skeleton, m)
    skinned = lbs(ch.mesh.vertices, ch.skin_joints, ch.skin_weights, skinning_transforms(ch.skeleton, world))
    cfg = DynamicsConfig()
    res = simulate_detailed(ch, world, skinned, m.fps, cfg)
    assert np.isfinite(res.vertices).all()
    rigid = res.weight == 0
    assert np.array_equal(res.vertices[:, rigid], skinned[:, rigid])
    rig = build_rig(ch, cfg)
    jp = world[..., :3, 3]
    for i, reg in enumerate(rig.regions):
        if reg.kind != "hair":
            continue
        sel = np.nonzero((ch.mesh.part == 1) & (reg.weight > 0))[0]
        dyn = penetration(rig, i, jp, res.vertices, sel)
        kin = penetration(rig, i, jp, skinned, sel)
        # a dynamic hair vertex is never inside the body by more than 2 mm, unless plain skinning
        # already puts it there (and then never deeper than skinning does)
        assert np.all(dyn <= np.maximum(kin, 0.0) + 2e-3), float((dyn - np.maximum(kin, 0)).max())


def test_example_30_and_60_fps_agree(example):
    """The built-in dance resampled to 30 and 60 fps: the dynamic displacement agrees at common
    times (measured 2.4 % relative RMS)."""
    from rig2wave.motion import MotionConfig, load_source, retarget

    ch = example
    out = {}
    for fps in (30.0, 60.0):
        m = retarget(load_source("dance"), ch.skeleton, MotionConfig(fps=fps, end=int(2 * fps)))
        world = forward_kinematics(ch.skeleton, m)
        skinned = lbs(ch.mesh.vertices, ch.skin_joints, ch.skin_weights, skinning_transforms(ch.skeleton, world))
        res = simulate_detailed(ch, world, skinned, fps, DynamicsConfig())
        out[fps] = (res.vertices - skinned)[:, res.weight > 0]
    a, b = out[30.0], out[60.0][::2]
    n = min(len(a), len(b))
    rel = np.sqrt(np.mean((a[:n] - b[:n]) ** 2)) / np.sqrt(np.mean(a[:n] ** 2))
    assert rel < 0.05, rel
