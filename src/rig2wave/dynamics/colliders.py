"""Body colliders: capsules along the skeleton's bones, radius from the body mesh's thickness.

Each capsule follows its bone (joint a -> joint b) in every frame.  Its radius is a low
percentile of the distance of the body vertices skinned mainly to joint a from the bone (of the
body vertices nearest to the bone when hardly any are: a thigh inside a dress skinned to the hips),
so the capsule stays inside the body; per region it is further shrunk so that the region's rest
vertices and chain joints lie outside it (the rest pose is collision-free by construction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig2wave.domain import LIMB_PARTS, Character

#: (joint a, joint b) of the capsules, canonical names; missing joints are skipped.
CAPSULE_BONES = (
    ("hips", "spine"), ("spine", "chest"), ("chest", "neck"), ("neck", "head"), ("head", "head_top"),
    ("right_shoulder", "right_arm"), ("left_shoulder", "left_arm"),
    ("right_arm", "right_forearm"), ("right_forearm", "right_hand"),
    ("left_arm", "left_forearm"), ("left_forearm", "left_hand"),
    ("right_up_leg", "right_leg"), ("right_leg", "right_foot"),
    ("left_up_leg", "left_leg"), ("left_leg", "left_foot"),
)


#: the arm bones (upper arm and forearm of each side): where hands meet a skirt or a cape
ARM_BONES = (("right_arm", "right_forearm"), ("right_forearm", "right_hand"),
             ("left_arm", "left_forearm"), ("left_forearm", "left_hand"))
#: the arm joints (without their side prefix) whose capsules an arm's own mesh part sizes (LIMB_PARTS)
ARM_JOINTS = ("shoulder", "arm", "forearm", "hand")

#: the leg bones (thigh and shin of each side): where cloth meets the body most
LEG_BONES = (("right_up_leg", "right_leg"), ("right_leg", "right_foot"),
             ("left_up_leg", "left_leg"), ("left_leg", "left_foot"))


@dataclass
class Capsules:
    """joints: (K, 2) joint indices (a, b); radius: (K,) body radius in metres."""

    joints: np.ndarray
    radius: np.ndarray

    def endpoints(self, joint_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """joint_pos (..., J, 3) -> capsule ends A, B (..., K, 3)."""
        return joint_pos[..., self.joints[:, 0], :], joint_pos[..., self.joints[:, 1], :]


def body_capsules(character: Character, percentile: float = 30.0) -> Capsules:
    """The capsules of CAPSULE_BONES (module doc). An arm drawn over the body has its own mesh part
    (``domain.LIMB_PARTS``): its bones are sized from that part's vertices, not from the body layer's
    (there, the vertices skinned to the arm are the torso completed behind it, as thick as the torso)."""
    from rig2wave.dynamics.chains import point_segment_distance

    sk, mesh = character.skeleton, character.mesh
    names = {n: i for i, n in enumerate(sk.names)}
    sw = character.skin_weights
    dom = character.skin_joints[np.arange(len(sw)), np.argmax(sw, axis=1)]
    body = mesh.part == 0
    joints, radius = [], []
    P = sk.rest_positions.astype(np.float64)
    bones = [(names[a], names[b]) for a, b in CAPSULE_BONES if a in names and b in names]
    nearest = None
    for ia, ib in bones:
        side, _, base = sk.names[ia].partition("_")
        limb = (mesh.part == LIMB_PARTS[side]) & (dom == ia) if side in LIMB_PARTS and base in ARM_JOINTS else None
        if limb is not None and limb.sum() >= 4:  # an arm with its own surface
            d, _ = point_segment_distance(mesh.vertices[limb].astype(np.float64), P[ia], P[ib])
            joints.append((ia, ib))
            radius.append(float(np.percentile(d, percentile)))
            continue
        sel = body & (dom == ia)
        if sel.sum() < 4:  # covered by cloth skinned to the trunk (a thigh inside a long dress):
            if nearest is None:  # the body vertices nearest to the bone instead
                ends = np.array(bones)
                d_all, _ = point_segment_distance(mesh.vertices[:, None, :].astype(np.float64), P[ends[:, 0]][None],
                                                  P[ends[:, 1]][None])
                nearest = np.argmin(d_all, axis=1)
            sel = body & (nearest == bones.index((ia, ib)))
        if sel.sum() < 4:
            continue
        d, _ = point_segment_distance(mesh.vertices[sel].astype(np.float64), P[ia], P[ib])
        joints.append((ia, ib))
        radius.append(float(np.percentile(d, percentile)))
    return Capsules(np.array(joints, np.int64).reshape(-1, 2), np.array(radius, np.float64))


def bone_capsules(character: Character, bones=LEG_BONES) -> Capsules:
    """The capsules of ``bones`` ((a, b) joint names) among :func:`body_capsules`, each with its own body
    radius (a thigh's, not a shin's); bones without a capsule are left out. What the quality figures measure
    penetration against: the body the cloth collides with."""
    caps = body_capsules(character)
    names = character.skeleton.names
    want = [(names.index(a), names.index(b)) for a, b in bones if a in names and b in names]
    keep = [k for k, (a, b) in enumerate(caps.joints.tolist()) if (a, b) in want]
    return Capsules(caps.joints[keep], caps.radius[keep])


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

    c = 0.5 * (A + B)
    e = B - A
    R = 0.5 * np.sqrt(np.add.reduce(e * e, 1))[None] + radius
    d2 = np.add.reduce(p * p, 1)[:, None] + np.add.reduce(c * c, 1)[None] - 2.0 * p @ c.T
    i, k = np.nonzero((d2 < R * R) & (radius > 0))
    if len(i) == 0:
        return p
    d, q = point_segment_distance(p[i], A[k], B[k])
    pen = (radius[i, k] if radius.ndim == 2 else radius[k]) - d
    hit = pen > 0
    if not hit.any():
        return p
    i, pen, d, q = i[hit], pen[hit], d[hit], q[hit]
    out = p.copy()
    np.add.at(out, i, pen[:, None] * (p[i] - q) / np.maximum(d, 1e-12)[:, None])
    return out


class CapsuleFrames:
    """Capsule axes A-B (F, K, 3) per frame, prepared for a float32 prefilter of exact point tests.

    ``distance2`` gives squared distances from points to the segments, two matmuls instead of
    (F, N, K, 3) arrays: with w = p - a, u the unit axis, t = w.u and s = clip(t, 0, |b - a|),
    |w - s u|^2 = |p|^2 - 2 p.a + |a|^2 - s (2 t - s), in float32 about each frame's first capsule end
    (the error scales with the body's size, not with the distance walked), with an error bound of
    1e-5 x the largest squared coordinate (a few dozen float32 roundings of at most 4x its size)."""

    def __init__(self, A: np.ndarray, B: np.ndarray) -> None:
        self.origin = A[:, :1].copy()  # (F, 1, 3)
        a = (A - self.origin).astype(np.float32)
        ab = (B - self.origin).astype(np.float32) - a
        self.a, self.length = a, np.sqrt(np.sum(ab * ab, -1))  # (F, K, 3), (F, K)
        self.u = ab / np.maximum(self.length, 1e-12)[..., None]
        self.au = np.sum(a * self.u, -1)  # (F, K)
        self.aa = np.sum(a * a, -1)
        self.scale = np.maximum(self.aa, np.sum((ab + a) ** 2, -1)).max(1, initial=0.0).astype(np.float64)  # (F,)

    def distance2(self, p: np.ndarray, frames: slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """p (F, N, 3) points of the ``frames`` -> (F, N, K) float32 squared distances and (F, N) error
        bounds in m^2: each true squared distance lies within its bound of the value."""
        P = (p - self.origin[frames]).astype(np.float32)
        t = np.matmul(P, self.u[frames].transpose(0, 2, 1))  # (F, N, K) w.u
        t -= self.au[frames, None]
        s = np.clip(t, 0.0, self.length[frames, None])
        t *= 2.0
        t -= s
        t *= s  # s (2 t - s)
        pp = np.sum(P * P, -1)
        d2 = np.matmul(P, self.a[frames].transpose(0, 2, 1))
        d2 *= -2.0
        d2 += pp[..., None]
        d2 += self.aa[frames, None]
        d2 -= t
        return d2, 1e-5 * (np.maximum(pp, self.scale[frames, None]) + 1e-6)

    def candidates(self, p: np.ndarray, f: np.ndarray, r2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points p (M, 3) of frames f (M,) (sorted), squared radii r2 (M, K) -> (row, capsule) index pairs,
        row-major, of every pair whose point may lie inside the capsule."""
        rows, caps = [], []
        bounds = np.searchsorted(f, np.arange(len(self.origin) + 1))
        for g in np.nonzero(np.diff(bounds))[0]:
            lo, hi = bounds[g], bounds[g + 1]
            d2, tol = self.distance2(p[None, lo:hi], slice(g, g + 1))
            a, k = np.nonzero(d2[0] < r2[lo:hi] + tol[0, :, None])
            rows.append(a + lo)
            caps.append(k)
        if not rows:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(rows), np.concatenate(caps)


def rest_sides(points: np.ndarray, A: np.ndarray, B: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """(n, K, 3) float32 unit directions from each rest capsule axis A-B (K, 3) to points (n, 3), normal to
    the axis at the closest point: the side of the bone a point belongs on; 0 for a point on the axis or
    farther than reach (K,) metres from it (a point that was never near a bone has no side of it)."""
    from rig2wave.dynamics.chains import point_segment_distance

    d, q = point_segment_distance(points[:, None, :].astype(np.float64), A[None], B[None])
    u = points[:, None, :] - q
    near = (d > 1e-6) & (d < reach[None])
    return np.where(near[..., None], u / np.maximum(d, 1e-12)[..., None], 0.0).astype(np.float32)


def push_out_frames(p: np.ndarray, A: np.ndarray, B: np.ndarray, radius: np.ndarray, rounds: int = 4,
                    side: np.ndarray | None = None, rot: np.ndarray | None = None,
                    reach: "float | np.ndarray | None" = None) -> np.ndarray:
    """``push_out`` for every frame at once: points p (F, N, 3), capsules A, B (F, K, 3), radius
    (N, K); repeated ``rounds`` times for the points still pushed (neighbouring capsules).

    side (N, K, 3) and rot (F, K, 3, 3), when given: each point's rest side of each bone (``rest_sides``) and
    the bones' rotations from rest. A point that has crossed a bone's axis (its offset from the axis points
    away from rot @ side: a leg that swung through the cloth within a frame) is put back on the surface on
    its own side, q + r rot @ side (q the nearest axis point), not pushed out through the wrong one (where a
    dress's front would end up behind the thigh that swung forward through it).

    reach (metres; a number or (N,) per point, inf: no taper), when given: a point is pushed by its depth up to ``reach`` deep, then by less, down to 0 at
    2 x reach in each round (a continuous taper: neighbouring points move alike; the deep ones are left to a
    coarser solve; a later round sees the point shallower).

    Exact (point, capsule) tests only where the float32 prefilter (``CapsuleFrames``, with its error bound)
    says the point may be inside, so the result is the same as testing every pair."""
    from rig2wave.dynamics.chains import point_segment_distance

    out = p.copy()
    F, N = p.shape[:2]
    use = np.nonzero((radius > 0).any(axis=0))[0] if radius.ndim == 2 else np.nonzero(radius > 0)[0]
    if F == 0 or N == 0 or len(use) == 0:
        return out
    if len(use) < A.shape[1]:  # capsules no point collides with are left out
        A, B, radius = A[:, use], B[:, use], radius[..., use]
        side = None if side is None else side[:, use]
        rot = None if rot is None else rot[:, use]
    caps = CapsuleFrames(A, B)
    r2 = np.where(radius > 0, radius ** 2, -np.inf)  # (N, K); a disabled capsule (radius 0) pushes nothing
    d2, tol = caps.distance2(p)
    f, i, k = np.nonzero(d2 < r2 + tol[..., None])
    del d2
    flat = out.reshape(F * N, 3)
    K = A.shape[1]
    A2, B2, rad = A.reshape(F * K, 3), B.reshape(F * K, 3), radius.ravel()
    sides = side is not None and rot is not None
    for n in range(rounds):
        if len(f) == 0:
            break
        idx = f * N + i  # sorted: pairs come row-major
        pts = flat[idx]
        d, q = point_segment_distance(pts, A2[f * K + k], B2[f * K + k])
        r = rad[i * K + k]
        pen = r - d
        hit = pen > 0
        if not hit.any():
            break
        idx, pen, d, q, pts = idx[hit], pen[hit], d[hit], q[hit], pts[hit]
        if reach is not None:  # shallow points only: the push tapers to 0 from reach to 2 reach deep, continuously
            rch = reach if np.ndim(reach) == 0 else reach[i[hit]]
            pen = np.where(pen <= rch, pen, np.maximum(2.0 * rch - pen, 0.0))
        push = pen[:, None] * (pts - q) / np.maximum(d, 1e-12)[:, None]
        if sides:  # a point that crossed the axis goes back to the surface on its own side
            fh, ih, kh = f[hit], i[hit], k[hit]
            u = np.einsum("nab,nb->na", rot[fh, kh], side[ih, kh].astype(np.float64))
            crossed = np.nonzero(np.add.reduce((pts - q) * u, -1) < 0.0)[0]  # (without a side: u = 0, never)
            push[crossed] = q[crossed] + r[hit][crossed, None] * u[crossed] - pts[crossed]
        first = np.concatenate([[True], idx[1:] != idx[:-1]])  # idx is sorted: repeats are runs
        if first.all():
            flat[idx] += push  # one capsule per point: no repeats to sum
        else:
            np.add.at(flat, idx, push)
        if n == rounds - 1:
            break
        # next round: the points that moved, against every capsule they may now be inside
        moved = idx[first]
        fm, im = moved // N, moved % N
        dm, _ = point_segment_distance(flat[moved][:, None], A[fm], B[fm])  # (M, K) exact
        a, k = np.nonzero(dm * dm < r2[im])
        f, i = fm[a], im[a]
    return out
