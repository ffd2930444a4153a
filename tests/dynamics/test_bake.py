"""Baked spring bones: exact for LBS without pruning, close with glTF's 4 influences, and the animated GLB
re-rendered by our own rasterizer matches the frames where hair and skirt move most."""

from __future__ import annotations

import numpy as np
import pytest

import synth
from rig2wave.dynamics import DynamicsConfig, simulate_detailed
from rig2wave.dynamics.bake import bake_spring_bones


def _blend(ch):
    """Two-joint skin on the skirt and hair (0.7 own joint + 0.3 its parent), like bone-heat weights."""
    sk = ch.skeleton
    sj, sw = ch.skin_joints.copy(), ch.skin_weights.copy()
    for name in ("hips", "head"):
        v = sj[:, 0] == sk.index(name)
        sj[v, 1] = sk.index("spine") if name == "hips" else sk.index("neck")
        sw[v, 0], sw[v, 1] = 0.7, 0.3
    ch.skin_joints, ch.skin_weights = sj, sw
    return ch


def _skin(sp, rest, frames):
    S = sp.skinning(frames)  # (f, J + B, 4, 4)
    M = np.einsum("vi,fvijk->fvjk", sp.skin_weights.astype(np.float64), S[:, sp.skin_joints])
    return np.einsum("fvij,vj->fvi", M[..., :3, :3], rest) + M[..., :3, 3]


@pytest.fixture(scope="module")
def sim():
    ch = _blend(synth.character())
    m = synth.motion(ch.skeleton, "sway", 1.0, 30)
    world, skinned = synth.pose(ch, m)
    # cloth_smooth_m=0: the cloth's sheet smoothing and strain limit, like the push-out, are not bones
    res = simulate_detailed(ch, world, skinned, 30, DynamicsConfig(collide=False, preset="bouncy", cloth_smooth_m=0.0))
    return ch, world, skinned, res


def test_unpruned_bones_reproduce_the_dynamics_exactly(sim):
    ch, world, skinned, res = sim
    sp = bake_spring_bones(ch, world, res.rig, res.joints, res.kin_joints, influences=4 + 3 * 4 * 2, carriers=4)
    y = _skin(sp, ch.mesh.vertices.astype(np.float64), slice(None))
    moved = np.abs(res.vertices - skinned).max()
    assert moved > 0.02  # the sway swings the hair and skirt by centimetres
    assert np.abs(y - res.vertices).max() < 2e-5  # metres: float32 rounding of the dynamics only


def test_four_influences_stay_close_and_leave_the_body_alone(sim):
    ch, world, skinned, res = sim
    sp = bake_spring_bones(ch, world, res.rig, res.joints, res.kin_joints)
    assert sp.skin_joints.shape == (ch.mesh.num_vertices, 4)
    assert np.allclose(sp.skin_weights.sum(1), 1, atol=1e-6) and (sp.skin_weights >= 0).all()
    J = ch.skeleton.num_joints
    rigid = res.weight == 0
    assert np.array_equal(sp.skin_joints[rigid], ch.skin_joints[rigid])  # unchanged outside the regions
    assert (sp.skin_joints[res.weight > 0.99] >= J).any(axis=1).all()  # the region rides spring bones
    assert len(set(sp.names)) == sp.num_bones and (sp.parent < J + np.arange(sp.num_bones)).all()
    err = np.linalg.norm(_skin(sp, ch.mesh.vertices.astype(np.float64), slice(None)) - res.vertices, axis=-1)
    swing = np.linalg.norm(res.vertices - skinned, axis=-1)
    assert np.percentile(err, 99) < 0.1 * swing.max() and err.max() < 0.5 * swing.max()
    # at rest the spring bones sit on their rest frames: the bind pose is the rest mesh
    rest_world = np.tile(np.eye(4), (1, ch.skeleton.num_joints, 1, 1))
    rest_world[0, :, :3, 3] = ch.skeleton.rest_positions
    chains_rest = res.rig.chains.rest[None]
    still = bake_spring_bones(ch, rest_world, res.rig, chains_rest, chains_rest)
    assert np.allclose(still.skinning(slice(0, 1))[0], np.eye(4), atol=1e-9)


def test_no_region_no_bones():
    ch = synth.character(skirt=False, hair=False)
    m = synth.motion(ch.skeleton, "sway", 0.2, 30)
    world, skinned = synth.pose(ch, m)
    res = simulate_detailed(ch, world, skinned, 30, DynamicsConfig())
    assert res.rig is None or bake_spring_bones(ch, world, res.rig, res.joints, res.kin_joints) is None


@pytest.fixture(scope="module")
def example_animation(tmp_path_factory):
    import rig2wave
    from rig2wave.assets import example_paths

    p = example_paths()
    root = tmp_path_factory.mktemp("bake")
    ch = rig2wave.build(p["drawing"], joints=p["joints"], hair_front=p["hair_front"], sdi_front=p["sdi_front"],
                        sdi_back=p["sdi_back"])
    return rig2wave.animate(ch, "jump", out=root / "jump", size="128x128", motion={"end": 40}, formats=("png",),
                            dynamics={"preset": "bouncy"})


def test_glb_replays_the_frames_where_hair_and_skirt_move_most(example_animation):
    from PIL import Image

    from rig2wave.io.gltf import import_glb
    from rig2wave.render.camera import Camera
    from rig2wave.render.raster import Rasterizer
    from rig2wave.render.skinning import lbs

    anim = example_animation
    ch = anim.character
    g = import_glb(anim.glb)
    J = ch.skeleton.num_joints
    assert len(g.names) > J  # spring bones exported
    c = anim.record["camera"]
    camera = Camera(c["width"], c["height"], np.array(c["center"], np.float32), c["view_height_m"], c["projection"],
                    c["fov_deg"], c["distance_m"], c["near_m"], c["far_m"], c["elevation_deg"],
                    np.array(c["azimuth_deg"], np.float32))
    def pose(f, sel=slice(None)):  # the GLB as a viewer poses it; "plain" = its skeleton only
        S = g.skin_matrices(f).astype(np.float32)[None]
        return (lbs(g.vertices[sel], g.skin_joints[sel], g.skin_weights[sel], S)[0],
                lbs(ch.mesh.vertices[sel], ch.skin_joints[sel], ch.skin_weights[sel], S[:, :J])[0])

    region = np.nonzero((g.skin_joints >= J).any(axis=1))[0]  # the vertices riding spring bones
    swing = np.array([np.linalg.norm(np.subtract(*pose(f, region)), axis=1).max() for f in range(anim.num_frames)])
    hard = np.argsort(-swing)[:4]  # where the hair and skirt move most
    assert swing[hard].min() > 0.03  # metres
    iou, iou_plain = [], []
    with Rasterizer(*anim.size) as r:
        r.set_character(ch)
        for f in hard:
            ref = np.asarray(Image.open(anim.guidance["silhouette"].paths[f])) > 0
            for verts, out in zip(pose(f), (iou, iou_plain)):
                a = r.render(verts, camera, int(f), ("alpha",))["alpha"] > 0
                out.append((a & ref).sum() / (a | ref).sum())
    assert min(iou) >= 0.97, (hard, iou)
    assert np.mean(iou) > np.mean(iou_plain) + 0.01, (iou, iou_plain)  # the spring bones carry that motion
