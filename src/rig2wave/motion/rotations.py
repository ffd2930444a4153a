"""Rotation helpers, pure numpy and vectorised over leading axes.

Conventions: rotation matrices act on column vectors (``v_parent = R @ v_child``);
quaternions are ``(..., 4)`` in (w, x, y, z) order, unit length; angles are radians unless a
name says ``_deg``. Euler ``order`` strings such as ``"ZXY"`` follow the BVH channel order:
``R = R_Z(a0) @ R_X(a1) @ R_Y(a2)`` (intrinsic rotations, applied in the listed order).
"""

from __future__ import annotations

import numpy as np

AXES = {"X": 0, "Y": 1, "Z": 2}
#: The six Tait-Bryan orders (three distinct axes), the ones BVH files use.
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Elementary rotation about world axis ``"X"|"Y"|"Z"`` by ``angle`` (...,) -> (..., 3, 3)."""
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    i = AXES[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    R[..., i, i] = 1.0
    R[..., j, j] = c
    R[..., k, k] = c
    R[..., j, k] = -s
    R[..., k, j] = s
    return R


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """(..., n) angles for the n <= 3 axes of ``order`` (e.g. "ZXY", or "Z") -> (..., 3, 3).

    R = R_order[0](angles[..., 0]) @ R_order[1](angles[..., 1]) @ ...
    """
    angles = np.asarray(angles, dtype=np.float64)
    R = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for n, axis in enumerate(order):
        R = R @ axis_rotation(axis, angles[..., n])
    return R


def matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """(..., 3, 3) rotation -> (..., 3) angles with ``euler_to_matrix(angles, order) == R``.

    ``order`` must be a Tait-Bryan order (three distinct axes). The middle angle lies in
    [-pi/2, pi/2]; at gimbal lock (|middle| = pi/2) the last angle is set to 0.
    """
    if order not in EULER_ORDERS:
        raise ValueError(f"Euler order {order!r} is not one of {EULER_ORDERS}")
    R = np.asarray(R, dtype=np.float64)
    i, j, k = (AXES[a] for a in order)
    # parity: +1 for cyclic orders (XYZ, YZX, ZXY), -1 otherwise
    sgn = 1.0 if (j - i) % 3 == 1 else -1.0
    # For R = Ri(a) Rj(b) Rk(c): R[i, k] = sgn * sin(b)
    sb = np.clip(sgn * R[..., i, k], -1.0, 1.0)
    b = np.arcsin(sb)
    cb = np.sqrt(np.maximum(1.0 - sb * sb, 0.0))
    locked = cb < 1e-9
    # Non-degenerate: R[j, k] = -sgn * sin(a) cos(b), R[k, k] = cos(a) cos(b)
    #                 R[i, j] = -sgn * cos(b) sin(c), R[i, i] = cos(b) cos(c)
    a = np.arctan2(-sgn * R[..., j, k], R[..., k, k])
    c = np.arctan2(-sgn * R[..., i, j], R[..., i, i])
    # Gimbal lock: c = 0 and a from the remaining 2x2 block: R[k, j] = sgn*sin(a)*.. -> use R[j,j], R[k,j]
    a_locked = np.arctan2(sgn * R[..., k, j], R[..., j, j])
    a = np.where(locked, a_locked, a)
    c = np.where(locked, 0.0, c)
    return np.stack([a, b, c], axis=-1)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) unit quaternions (w, x, y, z) with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # Four candidate forms; pick the numerically largest denominator per element.
    t = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = np.argmax(t, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    s = np.sqrt(np.maximum(np.take_along_axis(t, best[..., None], -1)[..., 0], 1e-300)) * 2.0
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    a21, a02, a10 = R[..., 2, 1] + R[..., 1, 2], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 0] + R[..., 0, 1]
    cand = np.stack([
        np.stack([s / 4, d21 / s, d02 / s, d10 / s], -1),
        np.stack([d21 / s, s / 4, a10 / s, a02 / s], -1),
        np.stack([d02 / s, a10 / s, s / 4, a21 / s], -1),
        np.stack([d10 / s, a02 / s, a21 / s, s / 4], -1),
    ], -2)
    q = np.take_along_axis(cand, best[..., None, None], -2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z), normalised here -> (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def quat_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` so consecutive quaternions have a non-negative dot product."""
    q = np.moveaxis(np.asarray(q, dtype=np.float64), axis, 0).copy()
    if len(q) > 1:
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        q[1:] *= flips[..., None]
    return np.moveaxis(q, 0, axis)


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation of (..., 4) quaternions along the shorter arc; t (...,) in [0, 1]."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    near = sin_t < 1e-8
    safe = np.where(near, 1.0, sin_t)
    w0 = np.where(near, 1 - t, np.sin((1 - t) * theta) / safe)
    w1 = np.where(near, t, np.sin(t * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def axis_angle_to_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: (..., 3) axis (normalised here), (...,) angle -> (..., 3, 3)."""
    axis = np.asarray(axis, dtype=np.float64)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    k = axis / np.where(n < 1e-300, 1.0, n)
    angle = np.asarray(angle, dtype=np.float64)[..., None, None]
    K = np.zeros(k.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -k[..., 2], k[..., 1]
    K[..., 1, 0], K[..., 1, 2] = k[..., 2], -k[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -k[..., 1], k[..., 0]
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle in radians of rotation matrices (..., 3, 3) -> (...,)."""
    tr = np.trace(np.asarray(R, dtype=np.float64), axis1=-2, axis2=-1)
    return np.arccos(np.clip((tr - 1) / 2, -1.0, 1.0))


def swing(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotation taking direction u onto direction v: (..., 3), (..., 3) -> (..., 3, 3).

    Zero-length inputs give the identity; opposite directions turn by pi about an axis
    perpendicular to u.
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, v = np.broadcast_arrays(u, v)
    nu = np.linalg.norm(u, axis=-1, keepdims=True)
    nv = np.linalg.norm(v, axis=-1, keepdims=True)
    zero = (nu[..., 0] < 1e-12) | (nv[..., 0] < 1e-12)
    u = u / np.where(nu < 1e-12, 1.0, nu)
    v = v / np.where(nv < 1e-12, 1.0, nv)
    c = np.sum(u * v, axis=-1)
    axis = np.cross(u, v)
    s = np.linalg.norm(axis, axis=-1)
    # opposite: any axis perpendicular to u
    opposite = (s < 1e-9) & (c < 0)
    if np.any(opposite):
        e = np.where(np.abs(u[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        perp = np.cross(u, e)
        axis = np.where(opposite[..., None], perp, axis)
    angle = np.where(opposite, np.pi, np.arctan2(s, c))
    R = axis_angle_to_matrix(axis, angle)
    return np.where(zero[..., None, None], np.eye(3), R)


def frame_from_axes(up: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    """Orthonormal frame (..., 3, 3) with columns (x, y, z): y = up, x = lateral made orthogonal
    to y, z = x cross y. Used for multi-child joints (hips, chest) where twist must be defined."""
    y = np.asarray(up, dtype=np.float64)
    y = y / np.maximum(np.linalg.norm(y, axis=-1, keepdims=True), 1e-300)
    x = np.asarray(lateral, dtype=np.float64)
    x = x - np.sum(x * y, axis=-1, keepdims=True) * y
    x = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)

