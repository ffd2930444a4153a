"""Per-frame skinning, vectorised over frames and vertices.

Both functions take the skinning transforms ``S (F, J, 4, 4)`` of
:func:`rig2wave.domain.skinning_transforms` (``S_j = G_j @ inv(G_j_rest)``) and the rest mesh.

* :func:`lbs`: linear blend skinning, ``v' = sum_k w_k S_{j_k} v``.
* :func:`dqs`: dual-quaternion skinning (Kavan et al. 2007): the rigid transforms are turned
  into unit dual quaternions, blended with the weights after aligning every influence to the
  hemisphere of the vertex's strongest one, normalised and applied (no candy-wrapper collapse).
"""

from __future__ import annotations

import numpy as np

#: Frames processed per chunk (bounds the (V, chunk*12) temporaries to tens of MB).
FRAME_CHUNK = 32


def _check(rest_vertices, skin_joints, skin_weights, S):
    v = np.asarray(rest_vertices, np.float32)
    j = np.asarray(skin_joints, np.int64)
    w = np.asarray(skin_weights, np.float32)
    S = np.asarray(S, np.float32)
    if v.ndim != 2 or v.shape[1] != 3 or j.shape != w.shape or j.shape[0] != v.shape[0]:
        raise ValueError(f"skinning: vertices {v.shape}, joints {j.shape}, weights {w.shape}")
    if S.ndim != 4 or S.shape[2:] != (4, 4):
        raise ValueError(f"skinning: transforms must be (F, J, 4, 4), got {S.shape}")
    if j.size and (j.min() < 0 or j.max() >= S.shape[1]):
        raise ValueError(f"skinning: joint index outside [0, {S.shape[1]})")
    return v, j, w, S


def weight_matrix(skin_joints: np.ndarray, skin_weights: np.ndarray, num_joints: int) -> np.ndarray:
    """Dense (V, J) float32 weight matrix from the (V, K) influence lists."""
    V, K = skin_joints.shape
    W = np.zeros((V, num_joints), np.float32)
    np.add.at(W, (np.repeat(np.arange(V), K), skin_joints.reshape(-1)), skin_weights.reshape(-1))
    return W


def lbs(rest_vertices: np.ndarray, skin_joints: np.ndarray, skin_weights: np.ndarray,
        S: np.ndarray) -> np.ndarray:
    """Linear blend skinning. rest (V, 3) metres, joints/weights (V, K), S (F, J, 4, 4)
    -> (F, V, 3) float32 metres."""
    v, j, w, S = _check(rest_vertices, skin_joints, skin_weights, S)
    F, J = S.shape[:2]
    V = v.shape[0]
    W_T = np.ascontiguousarray(weight_matrix(j, w, J).T)  # (J, V)
    x, y, z = (np.ascontiguousarray(v[:, k]) for k in range(3))
    out = np.empty((F, V, 3), np.float32)
    for f0 in range(0, F, FRAME_CHUNK):
        f1 = min(F, f0 + FRAME_CHUNK)
        n = f1 - f0
        # Blended 3x4 matrices per frame and vertex, vertex-last for contiguous arithmetic:
        # (n*12, J) @ (J, V) -> (n, 3, 4, V); then v' = A[:, :, 0] x + A[:, :, 1] y + A[:, :, 2] z + A[:, :, 3].
        A = (np.ascontiguousarray(S[f0:f1, :, :3, :].transpose(0, 2, 3, 1)).reshape(n * 12, J) @ W_T)
        A = A.reshape(n, 3, 4, V)
        out[f0:f1] = (A[:, :, 0] * x + A[:, :, 1] * y + A[:, :, 2] * z + A[:, :, 3]).transpose(0, 2, 1)
    return out


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), Shepperd's method
    (numerically stable for every rotation angle)."""
    R = np.asarray(R, np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # Four candidate formulas; pick the one with the largest pivot per element.
    cand = np.stack([
        np.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1),
        np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], -1),
        np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1]], -1),
        np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22], -1),
    ], -2)  # (..., 4 candidates, 4)
    pivot = np.stack([1 + tr, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = np.argmax(pivot, axis=-1)
    q = np.take_along_axis(cand, k[..., None, None], axis=-2)[..., 0, :]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], -1)


def dual_quaternions(S: np.ndarray) -> np.ndarray:
    """(..., 4, 4) rigid transforms -> (..., 8) unit dual quaternions [q_real | q_dual],
    q_dual = 0.5 * (0, t) * q_real."""
    q = quat_from_matrix(S[..., :3, :3])
    t = np.concatenate([np.zeros(S.shape[:-2] + (1,)), np.asarray(S[..., :3, 3], np.float64)], -1)
    return np.concatenate([q, 0.5 * _qmul(t, q)], -1)


def dqs(rest_vertices: np.ndarray, skin_joints: np.ndarray, skin_weights: np.ndarray,
        S: np.ndarray) -> np.ndarray:
    """Dual-quaternion skinning. Same shapes as :func:`lbs`; -> (F, V, 3) float32 metres.
    ``S`` must be rigid (rotation + translation), which skinning_transforms of a Motion is."""
    v, j, w, S = _check(rest_vertices, skin_joints, skin_weights, S)
    F = S.shape[0]
    V = v.shape[0]
    DQ = dual_quaternions(S)  # (F, J, 8) float64
    lead = j[np.arange(V), np.argmax(w, axis=1)]  # strongest influence per vertex: hemisphere reference
    out = np.empty((F, V, 3), np.float32)
    chunk = max(1, FRAME_CHUNK // 4)
    w64 = w.astype(np.float64)
    for f0 in range(0, F, chunk):
        f1 = min(F, f0 + chunk)
        DQc = DQ[f0:f1]
        ref = DQc[:, lead, :4]  # (n, V, 4)
        b = np.zeros((f1 - f0, V, 8))
        for k in range(j.shape[1]):  # one influence at a time: (n, V, 8) temporaries, not (n, V, K, 8)
            D = DQc[:, j[:, k]]
            s = np.where(np.einsum("nvc,nvc->nv", D[..., :4], ref) < 0, -w64[:, k], w64[:, k])
            b += s[..., None] * D
        norm = np.sqrt(np.einsum("nvc,nvc->nv", b[..., :4], b[..., :4]))[..., None]
        qr, qd = b[..., :4] / norm, b[..., 4:] / norm
        # Rotate with qr and translate by t = 2 * qd * conj(qr).
        conj = qr * np.array([1, -1, -1, -1])
        t = 2.0 * _qmul(qd, conj)[..., 1:]
        wq, u = qr[..., :1], qr[..., 1:]
        p = np.broadcast_to(v, u.shape)
        uv = _cross(u, p)
        rotated = p + 2.0 * (wq * uv + _cross(u, uv))
        out[f0:f1] = rotated + t
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3,) (np.cross is slow on many short vectors)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


#: Name -> skinning function (dispatch table for configs).
SKINNING = {"lbs": lbs, "dqs": dqs}


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of deformed meshes: (F, V, 3) or (V, 3) -> same shape.
    One sparse incidence product for all frames."""
    from scipy import sparse

    vtx = np.asarray(vertices, np.float32)
    single = vtx.ndim == 2
    if single:
        vtx = vtx[None]
    Fn, V = vtx.shape[:2]
    faces = np.asarray(faces, np.int64)
    T = faces.shape[0]
    tri = vtx[:, faces]  # (Fn, T, 3, 3)
    n = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])  # (Fn, T, 3)
    A = sparse.csr_matrix((np.ones(3 * T, np.float32), (faces.reshape(-1), np.repeat(np.arange(T), 3))),
                          shape=(V, T))
    out = (A @ n.transpose(1, 0, 2).reshape(T, Fn * 3)).reshape(V, Fn, 3).transpose(1, 0, 2)
    out = out / np.maximum(np.linalg.norm(out, axis=-1, keepdims=True), 1e-12)
    out = out.astype(np.float32)
    return out[0] if single else out
