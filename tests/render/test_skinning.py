import numpy as np
from scipy.spatial.transform import Rotation

from rig2wave.render.skinning import dqs, lbs, quat_from_matrix, vertex_normals


def _transforms(rng, F, J, rotate=True):
    S = np.tile(np.eye(4, dtype=np.float32), (F, J, 1, 1))
    if rotate:
        S[..., :3, :3] = Rotation.random(F * J, random_state=1).as_matrix().reshape(F, J, 3, 3)
    S[..., :3, 3] = rng.normal(size=(F, J, 3))
    return S


def _mesh(rng, V=50, J=5):
    v = rng.normal(size=(V, 3)).astype(np.float32)
    j = rng.integers(0, J, (V, 4)).astype(np.int32)
    w = rng.random((V, 4)).astype(np.float32)
    w /= w.sum(1, keepdims=True)
    return v, j, w


def _slow_lbs(v, j, w, S):
    out = np.zeros((S.shape[0], len(v), 3))
    for f in range(S.shape[0]):
        for i in range(len(v)):
            for k in range(j.shape[1]):
                out[f, i] += w[i, k] * (S[f, j[i, k]] @ np.append(v[i], 1.0))[:3]
    return out


def test_lbs_matches_slow_reference(rng):
    v, j, w = _mesh(rng, 20)
    S = _transforms(rng, 3, 5)
    np.testing.assert_allclose(lbs(v, j, w, S), _slow_lbs(v, j, w, S), atol=1e-5)


def test_lbs_and_dqs_agree_for_pure_translations(rng):
    v, j, w = _mesh(rng)
    S = _transforms(rng, 4, 5, rotate=False)
    np.testing.assert_allclose(dqs(v, j, w, S), lbs(v, j, w, S), atol=1e-5)


def test_dqs_single_influence_is_rigid(rng):
    v, j, w = _mesh(rng)
    w[:] = 0
    w[:, 0] = 1
    S = _transforms(rng, 3, 5)
    expect = np.einsum("fvab,vb->fva", S[:, j[:, 0], :3, :3], v) + S[:, j[:, 0]][..., :3, 3]
    np.testing.assert_allclose(dqs(v, j, w, S), expect, atol=1e-5)


def test_dqs_preserves_length_where_lbs_collapses():
    # a point at distance 1 from the axis, blended 50/50 between identity and a 180-degree twist
    v = np.array([[0.0, 1.0, 0.0]], np.float32)
    j = np.array([[0, 1, 0, 0]], np.int32)
    w = np.array([[0.5, 0.5, 0, 0]], np.float32)
    S = np.tile(np.eye(4, dtype=np.float32), (1, 2, 1, 1))
    S[0, 1, :3, :3] = Rotation.from_euler("x", 179.0, degrees=True).as_matrix()
    assert np.linalg.norm(lbs(v, j, w, S)[0, 0]) < 0.05
    np.testing.assert_allclose(np.linalg.norm(dqs(v, j, w, S)[0, 0]), 1.0, atol=1e-5)


def test_quaternion_round_trip_all_branches():
    R = Rotation.random(200, random_state=3).as_matrix()
    R = np.concatenate([R, np.diag([1, -1, -1])[None], np.diag([-1, 1, -1])[None], np.diag([-1, -1, 1])[None]])
    q = quat_from_matrix(R)  # (w, x, y, z)
    back = Rotation.from_quat(np.concatenate([q[:, 1:], q[:, :1]], 1)).as_matrix()
    np.testing.assert_allclose(back, R, atol=1e-9)


def test_vertex_normals_batch_matches_mesh():
    from rig2wave.domain import Mesh

    rng = np.random.default_rng(0)
    m = Mesh(rng.normal(size=(10, 3)), rng.integers(0, 10, (12, 3)))
    vv = np.stack([m.vertices, m.vertices * 2])
    got = vertex_normals(vv, m.faces)
    np.testing.assert_allclose(got[0], m.vertex_normals(), atol=1e-6)
    np.testing.assert_allclose(got[1], m.vertex_normals(), atol=1e-6)
