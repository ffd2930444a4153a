"""Body colliders: capsules along the skeleton's bones, radius from the body mesh's thickness.

Each capsule follows its bone (joint a -> joint b) in every frame.  Its radius is a low
percentile of the distance of the body vertices skinned mainly to joint a from the bone, so
the capsule stays inside the body; per region it is further shrunk so that the region's rest
vertices and chain joints lie outside it (the rest pose is collision-free by construction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig2wave.domain import Character

#: (joint a, joint b) of the capsules, canonical names; missing joints are skipped.
CAPSULE_BONES = (
    ("hips", "spine"), ("spine", "chest"), ("chest", "neck"), ("neck", "head"), ("head", "head_top"),
    ("right_shoulder", "right_arm"), ("left_shoulder", "left_arm"),
    ("right_arm", "right_forearm"), ("right_forearm", "right_hand"),
    ("left_arm", "left_forearm"), ("left_forearm", "left_hand"),
    ("right_up_leg", "right_leg"), ("right_leg", "right_foot"),
    ("left_up_leg", "left_leg"), ("left_leg", "left_foot"),
)


@dataclass
class Capsules:
    """joints: (K, 2) joint indices (a, b); radius: (K,) body radius in metres."""

    joints: np.ndarray
    radius: np.ndarray

    def endpoints(self, joint_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """joint_pos (..., J, 3) -> capsule ends A, B (..., K, 3)."""
        return joint_pos[..., self.joints[:, 0], :], joint_pos[..., self.joints[:, 1], :]


def body_capsules(character: Character, percentile: float = 30.0) -> Capsules:
    from rig2wave.dynamics.chains import point_segment_distance

    sk, mesh = character.skeleton, character.mesh
    names = {n: i for i, n in enumerate(sk.names)}
    sw = character.skin_weights
    dom = character.skin_joints[np.arange(len(sw)), np.argmax(sw, axis=1)]
    body = mesh.part == 0
    joints, radius = [], []
    P = sk.rest_positions.astype(np.float64)
    for a, b in CAPSULE_BONES:
        if a not in names or b not in names:
            continue
        ia, ib = names[a], names[b]
        sel = body & (dom == ia)
        if sel.sum() < 4:
            continue
        d, _ = point_segment_distance(mesh.vertices[sel].astype(np.float64), P[ia], P[ib])
        joints.append((ia, ib))
        radius.append(float(np.percentile(d, percentile)))
    return Capsules(np.array(joints, np.int64).reshape(-1, 2), np.array(radius, np.float64))


def fit_radii(capsules: Capsules, rest_joint_pos: np.ndarray, points: np.ndarray, margin: float) -> np.ndarray:
    """(K,) capsule radii no larger than the body radius and leaving ``points`` (n, 3) at least
    ``margin`` metres outside, in the rest pose (0 disables a capsule)."""
    from rig2wave.dynamics.chains import point_segment_distance

    if len(points) == 0 or len(capsules.radius) == 0:
        return capsules.radius.copy()
    A, B = capsules.endpoints(rest_joint_pos.astype(np.float64))
    d, _ = point_segment_distance(points[:, None, :].astype(np.float64), A[None], B[None])
    return np.clip(np.minimum(capsules.radius, d.min(0) - margin), 0.0, None)


def push_out(p: np.ndarray, A: np.ndarray, B: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Push points p (N, 3) out of capsules A-B (K, 3) of radius (N, K) or (K,); returns (N, 3).

    Only (point, capsule) pairs inside the capsule's bounding sphere are tested exactly; the pushes
    of all penetrated capsules are summed (capsules rarely overlap at a point)."""
    from rig2wave.dynamics.chains import point_segment_distance

    radius = np.broadcast_to(radius, (len(p), len(A)))
    c = 0.5 * (A + B)
    R = 0.5 * np.linalg.norm(B - A, axis=-1)[None] + radius
    d2 = np.sum(p * p, 1)[:, None] + np.sum(c * c, 1)[None] - 2.0 * p @ c.T
    i, k = np.nonzero((d2 < R * R) & (radius > 0))
    if len(i) == 0:
        return p
    d, q = point_segment_distance(p[i], A[k], B[k])
    pen = radius[i, k] - d
    hit = pen > 0
    if not hit.any():
        return p
    i, pen, d, q = i[hit], pen[hit], d[hit], q[hit]
    out = p.copy()
    np.add.at(out, i, pen[:, None] * (p[i] - q) / np.maximum(d, 1e-12)[:, None])
    return out


def push_out_frames(p: np.ndarray, A: np.ndarray, B: np.ndarray, radius: np.ndarray, rounds: int = 4) -> np.ndarray:
    """``push_out`` for every frame at once: points p (F, N, 3), capsules A, B (F, K, 3), radius
    (N, K); repeated ``rounds`` times for the points still pushed (neighbouring capsules)."""
    from rig2wave.dynamics.chains import point_segment_distance

    out = p.copy()
    c = 0.5 * (A + B)  # (F, K, 3)
    R = 0.5 * np.linalg.norm(B - A, axis=-1)[:, None, :] + radius[None]  # (F, N, K)
    d2 = np.sum(out * out, -1)[:, :, None] + np.sum(c * c, -1)[:, None, :] - 2.0 * out @ c.transpose(0, 2, 1)
    f, i, k = np.nonzero(d2 < R * R)
    for _ in range(rounds):
        if len(f) == 0:
            break
        pts = out[f, i]
        d, q = point_segment_distance(pts, A[f, k], B[f, k])
        pen = radius[i, k] - d
        hit = pen > 0
        if not hit.any():
            break
        f, i, k, pen, d, q, pts = f[hit], i[hit], k[hit], pen[hit], d[hit], q[hit], pts[hit]
        np.add.at(out, (f, i), pen[:, None] * (pts - q) / np.maximum(d, 1e-12)[:, None])
        # next round: every capsule near the points that moved
        moved = np.unique(f * out.shape[1] + i)
        fm, im = moved // out.shape[1], moved % out.shape[1]
        near = np.sum((out[fm, im][:, None, :] - c[fm]) ** 2, -1) < R[fm, im] ** 2  # (m, K)
        a, k = np.nonzero(near)
        f, i = fm[a], im[a]
    return out
