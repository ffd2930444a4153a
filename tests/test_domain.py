import numpy as np

from rig2wave.domain import (CANONICAL_JOINTS, Framing, Mesh, Motion, Skeleton, canonical_parents,
                             canonical_skeleton_names, forward_kinematics, rest_motion, skinning_transforms)


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)


def chain():
    return Skeleton(["a", "b", "c"], [-1, 0, 1], [[0, 0, 0], [1, 0, 0], [2, 0, 0]])


def test_fk_rest_is_identity_skinning():
    sk = chain()
    G = forward_kinematics(sk, rest_motion(sk, 2))
    np.testing.assert_allclose(G[:, :, :3, 3], np.broadcast_to(sk.rest_positions, (2, 3, 3)))
    S = skinning_transforms(sk, G)
    np.testing.assert_allclose(S, np.broadcast_to(np.eye(4), S.shape), atol=1e-7)


def test_fk_rotation_exact():
    sk = chain()
    m = rest_motion(sk, 1)
    m.rotations[0, 1] = _rot_z(np.pi / 2)  # bend at b by 90 degrees
    G = forward_kinematics(sk, m)
    np.testing.assert_allclose(G[0, 2, :3, 3], [1, 1, 0], atol=1e-6)
    S = skinning_transforms(sk, G)
    # a point at rest (2, 0, 0) bound to b moves to (1, 1, 0)
    p = S[0, 1] @ np.array([2, 0, 0, 1.0])
    np.testing.assert_allclose(p[:3], [1, 1, 0], atol=1e-6)


def test_canonical_parents_topological():
    names = canonical_skeleton_names()
    par = canonical_parents(names)
    assert len(names) == len(CANONICAL_JOINTS)
    assert all(p < i for i, p in enumerate(par))


def test_framing_round_trip():
    fr = Framing((100, 80), (40.0, 95.0), 0.02)
    px = np.array([[10.0, 20.0], [40.0, 95.0]])
    w = fr.to_world(px)
    np.testing.assert_allclose(w[1], [0, 0])
    np.testing.assert_allclose(fr.to_pixels(w), px, atol=1e-4)


def test_mesh_normals_single_triangle():
    m = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    np.testing.assert_allclose(m.face_normals(), [[0, 0, 1]])
    np.testing.assert_allclose(m.vertex_normals(), np.tile([0, 0, 1], (3, 1)))
