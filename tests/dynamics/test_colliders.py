"""Capsule push-out: the prefiltered push_out_frames equals testing every (point, capsule) pair."""

import numpy as np
import pytest

from rig2wave.dynamics.chains import point_segment_distance
from rig2wave.dynamics.colliders import CapsuleFrames, push_out_frames


def every_pair(p, A, B, radius, rounds=4):
    """Reference: each round tests every pair of the points still moving (all points in round 0)."""
    out = p.copy()
    F, N, K = p.shape[0], p.shape[1], A.shape[1]
    moving = np.ones((F, N), bool)
    for _ in range(rounds):
        d, q = point_segment_distance(out[:, :, None, :], A[:, None], B[:, None])  # (F, N, K)
        hit = (radius[None] - d > 0) & moving[..., None]
        if not hit.any():
            break
        f, i, k = np.nonzero(hit)
        pen = radius[i, k] - d[f, i, k]
        np.add.at(out, (f, i), pen[:, None] * (out[f, i] - q[f, i, k]) / np.maximum(d[f, i, k], 1e-12)[:, None])
        moving = np.zeros((F, N), bool)
        moving[f, i] = True
    return out


def scene(seed, offset=0.0, F=5, N=400, K=10):
    rng = np.random.default_rng(seed)
    A = rng.uniform(-0.5, 0.5, (F, K, 3)) + offset
    B = A + rng.normal(0.0, 0.2, (F, K, 3))
    B[:, 0] = A[:, 0]  # a degenerate capsule: a ball
    p = rng.uniform(-0.7, 0.7, (F, N, 3)) + offset
    radius = rng.uniform(0.07, 0.33, (N, K))
    radius[:, 1] = 0.0  # a disabled capsule
    radius[::7, 2] = 0.0
    return p, A, B, radius


@pytest.mark.parametrize("seed,offset", [(0, 0.0), (1, 0.0), (2, 1000.0)])
def test_push_out_frames_equals_every_pair(seed, offset):
    p, A, B, radius = scene(seed, offset)
    ref = every_pair(p, A, B, radius)
    assert (np.abs(ref - p).max(-1) > 0).mean() > 0.2  # many points really are pushed
    np.testing.assert_array_equal(push_out_frames(p, A, B, radius), ref)


def test_prefilter_bound_holds():
    p, A, B, _ = scene(3, offset=250.0)
    d2, tol = CapsuleFrames(A, B).distance2(p)
    d, _ = point_segment_distance(p[:, :, None, :], A[:, None], B[:, None])
    assert np.all(np.abs(d2 - d ** 2) <= tol[..., None])


def test_push_out_frames_empty():
    p, A, B, radius = scene(4, N=3)
    assert push_out_frames(p[:, :0], A, B, radius[:0]).shape == (5, 0, 3)
    np.testing.assert_array_equal(push_out_frames(p, A[:, :0], B[:, :0], radius[:, :0]), p)


def test_bone_capsules_are_the_body_capsules_of_the_legs_with_their_own_radii():
    from rig2wave.dynamics.colliders import LEG_BONES, body_capsules, bone_capsules
    from synth import character

    ch = character()
    caps, legs = body_capsules(ch), bone_capsules(ch)
    names = ch.skeleton.names
    got = [(names[a], names[b]) for a, b in legs.joints]
    assert got == [bone for bone in LEG_BONES if bone in got] and len(got) >= 2
    for (a, b), r in zip(legs.joints.tolist(), legs.radius):
        k = caps.joints.tolist().index([a, b])
        assert r == caps.radius[k]  # each bone its own radius, not the shin's


def test_a_point_past_the_axis_goes_back_to_its_own_side():
    from rig2wave.dynamics.colliders import rest_sides

    A, B = np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])  # a bone along y, radius 0.1
    rest = np.array([[0.0, 0.5, 0.05], [0.0, 0.5, 0.5]])  # in front of it at rest; one far away
    side = rest_sides(rest, A, B, np.array([0.2]))
    np.testing.assert_array_equal(side[:, 0], [[0, 0, 1], [0, 0, 0]])  # the far one has no side
    p = np.array([[[0.0, 0.5, -0.02], [0.0, 0.5, -0.02]]])  # both now 2 cm behind the axis
    rot = np.eye(3)[None, None]
    got = push_out_frames(p, A[None], B[None], np.full((2, 1), 0.1), side=side, rot=rot)
    np.testing.assert_allclose(got[0, 0], [0.0, 0.5, 0.1], atol=1e-12)  # its own side: front
    np.testing.assert_allclose(got[0, 1], [0.0, 0.5, -0.1], atol=1e-12)  # no side: nearest way out
    turned = np.array([[[[-1.0, 0, 0], [0, 1, 0], [0, 0, -1]]]])  # the bone turned 180 degrees about y
    got = push_out_frames(p, A[None], B[None], np.full((2, 1), 0.1), side=side, rot=turned)
    np.testing.assert_allclose(got[0, 0], [0.0, 0.5, -0.1], atol=1e-12)  # its side turned with the bone


def test_reach_tapers_the_push_of_deep_points():
    A, B = np.array([[[0.0, 0.0, 0.0]]]), np.array([[[0.0, 1.0, 0.0]]])
    z = np.array([0.09, 0.08, 0.06, 0.04])  # 1, 2, 4, 6 cm deep in a 10 cm capsule
    p = np.stack([np.zeros(4), np.full(4, 0.5), z], 1)[None]
    got = push_out_frames(p, A, B, np.full((4, 1), 0.1), rounds=1, reach=0.02)
    np.testing.assert_allclose(got[0, :, 2], [0.1, 0.1, 0.06, 0.04], atol=1e-12)  # 4 cm: 2*2 - 4 = 0
    mid = push_out_frames(p[:, 2:3] + [0, 0, 0.01], A, B, np.full((1, 1), 0.1), rounds=1, reach=0.02)  # 3 cm: 1 cm
    np.testing.assert_allclose(mid[0, 0, 2], 0.08, atol=1e-12)
    inf = push_out_frames(p, A, B, np.full((4, 1), 0.1), reach=np.full(4, np.inf))
    np.testing.assert_allclose(inf[0, :, 2], 0.1, atol=1e-12)


def test_an_arm_with_its_own_mesh_part_is_sized_from_it():
    from rig2wave.dynamics.colliders import body_capsules
    from synth import character

    ch = character()
    names = ch.skeleton.names
    sw = ch.skin_weights
    dom = ch.skin_joints[np.arange(len(sw)), np.argmax(sw, axis=1)]
    ia, ib = names.index("right_arm"), names.index("right_forearm")
    P = ch.skeleton.rest_positions.astype(np.float64)
    arm = (ch.mesh.part == 0) & (dom == ia)
    assert arm.sum() >= 4
    d, _ = point_segment_distance(ch.mesh.vertices[arm].astype(np.float64), P[ia], P[ib])
    k = body_capsules(ch).joints.tolist().index([ia, ib])
    ch.mesh.part[arm] = 2  # the right arm drawn over the body: its own part (domain.LIMB_PARTS)
    caps = body_capsules(ch)
    assert caps.joints.tolist()[k] == [ia, ib]
    assert caps.radius[k] == float(np.percentile(d, 30.0))  # from the arm's own vertices
