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
    from tests.dynamics.synth import character

    ch = character()
    caps, legs = body_capsules(ch), bone_capsules(ch)
    names = ch.skeleton.names
    got = [(names[a], names[b]) for a, b in legs.joints]
    assert got == [bone for bone in LEG_BONES if bone in got] and len(got) >= 2
    for (a, b), r in zip(legs.joints.tolist(), legs.radius):
        k = caps.joints.tolist().index([a, b])
        assert r == caps.radius[k]  # each bone its own radius, not the shin's
