"""Quality figures of a built and animated character (issue 11), pure numpy/scipy functions.

Used by ``benchmarks/bench_quality.py`` and the tests that hold floors on them. Every function
takes plain arrays (renders, masks, vertices) so the dynamics and reconstruction work can reuse
them on their own clips:

* :func:`colour_coverage` -- fraction of a region whose colour is nearer a target colour than any
  other reference colour (e.g. hair-coloured pixels of the head seen from behind);
* :func:`section_extent` / :func:`depth_width` -- the width and depth (as seen at 90 degrees) of a
  cross-section of a mesh around a bone;
* :func:`edge_stretch` -- the largest edge length / rest length over a clip (cloth tearing);
* :func:`penetration` -- how far the limbs (capsules) poke through the cloth over a clip;
* :func:`line_fragments` -- connected pieces of line-coloured pixels (sawtooth / shredded lines);
* :func:`near_white_fraction` -- untextured (white) pixels inside the character;
* :func:`amplitude_lag` -- secondary-motion amplitude (px) and lag (s) of a region against its
  plain-skinned motion;
* :func:`strand_lag` -- per strand, the sub-frame delay of its simulated tip behind its rigid tip;
* :func:`strand_fold` -- how far a chain folds (zigzags) over a clip.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def ellipse_mask(shape: tuple[int, int], centre, axes) -> np.ndarray:
    """(H, W) bool filled axis-aligned ellipse; centre (x, y) px, axes (a, b) semi-axes in px."""
    H, W = shape
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    a, b = max(float(axes[0]), 1e-6), max(float(axes[1]), 1e-6)
    return ((xx - centre[0]) / a) ** 2 + ((yy - centre[1]) / b) ** 2 <= 1.0


def colour_coverage(image: np.ndarray, region: np.ndarray, target_rgb, other_rgbs=(), max_dist: float = 60.0) -> float:
    """Fraction of ``region`` pixels whose colour is within ``max_dist`` (RGB Euclidean, 0..255) of
    ``target_rgb`` and nearer to it than to every colour of ``other_rgbs``.

    image: (H, W, 3) uint8; region: (H, W) bool. Returns 0.0 for an empty region.
    """
    r = np.asarray(region, bool)
    if not r.any():
        return 0.0
    px = np.asarray(image, np.float64)[..., :3][r]  # (n, 3)
    d_t = np.linalg.norm(px - np.asarray(target_rgb, np.float64), axis=1)
    ok = d_t <= max_dist
    for c in other_rgbs:
        ok &= d_t < np.linalg.norm(px - np.asarray(c, np.float64), axis=1)
    return float(ok.mean())


def median_colour(image: np.ndarray, region: np.ndarray, erode_px: int = 0) -> np.ndarray:
    """(3,) float median colour of ``region`` (eroded by ``erode_px`` to skip outlines, unless that
    empties it)."""
    r = np.asarray(region, bool)
    if erode_px > 0:
        e = ndimage.binary_erosion(r, iterations=erode_px)
        r = e if e.sum() >= 16 else r
    if not r.any():
        return np.full(3, np.nan)
    return np.median(np.asarray(image, np.float64)[..., :3][r], axis=0)


def section_extent(vertices: np.ndarray, a, b, frac: float = 0.5, half_len: float = 0.03,
                   radius: float = 0.15) -> tuple[float, float]:
    """Width and depth (metres) of a mesh cross-section around the bone a -> b.

    vertices: (V, 3) metres (+Y up, +Z to the camera); a, b: (3,) bone ends. The section takes the
    vertices within ``half_len`` of the plane through a + frac (b - a) normal to the bone's image-plane
    direction, and within ``radius`` of the bone's axis in the image plane. Width is their extent
    across the bone in the image plane (what the front view shows), depth their extent along z (what
    the side view at 90 degrees shows). Returns (0, 0) when no vertex is selected.
    """
    v = np.asarray(vertices, np.float64)
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = (b - a)[:2]
    n = float(np.linalg.norm(d))
    d = d / n if n > 1e-9 else np.array([0.0, 1.0])
    u = np.array([-d[1], d[0]])
    m = (a + frac * (b - a))[:2]
    rel = v[:, :2] - m
    along, across = rel @ d, rel @ u
    sel = (np.abs(along) <= half_len) & (np.abs(across) <= radius)
    if not sel.any():
        return 0.0, 0.0
    return float(np.ptp(across[sel])), float(np.ptp(v[sel, 2]))


def depth_width(vertices: np.ndarray, a, b, **kw) -> float:
    """depth / width of :func:`section_extent` (0 when empty)."""
    w, dz = section_extent(vertices, a, b, **kw)
    return dz / w if w > 0 else 0.0


def edges_of(faces: np.ndarray) -> np.ndarray:
    """(E, 2) int64 unique undirected edges of (T, 3) triangles."""
    f = np.asarray(faces, np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def edge_stretch(rest: np.ndarray, frames: np.ndarray, faces: np.ndarray, weight: np.ndarray | None = None,
                 threshold: float = 0.5, chunk: int = 32, min_rest: float = 0.25) -> float:
    """Largest |e_t| / max(|e_rest|, min_rest * median rest length) over the frames and over the
    edges whose two vertices have ``weight >= threshold`` (all edges when weight is None).

    rest: (V, 3); frames: (F, V, 3) metres; faces: (T, 3). 1.0 for a rigid motion; a cloth that
    tears shows values far above 1. Marching-cubes meshes have slivers (edges of ~0 length), so
    rest lengths are floored at ``min_rest`` x the median edge. Returns 1.0 when no edge is selected.
    """
    e = edges_of(faces)
    if weight is not None:
        w = np.asarray(weight) >= threshold
        e = e[w[e[:, 0]] & w[e[:, 1]]]
    if len(e) == 0:
        return 1.0
    r = np.asarray(rest, np.float64)
    L0 = np.linalg.norm(r[e[:, 0]] - r[e[:, 1]], axis=1)
    L0 = np.maximum(L0, max(min_rest * float(np.median(L0)), 1e-9))
    worst = 0.0
    X = np.asarray(frames)
    for i in range(0, len(X), chunk):
        x = X[i:i + chunk].astype(np.float64)
        L = np.linalg.norm(x[:, e[:, 0]] - x[:, e[:, 1]], axis=-1)
        worst = max(worst, float((L / L0).max()))
    return worst


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) area-weighted unit vertex normals of (V, 3) vertices (outward for CCW faces)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)


def segment_distance(points: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """(n, K) distances from (n, 3) points to (K, 2, 3) segments (start, end)."""
    p = np.asarray(points, np.float64)[:, None, :]
    a, b = np.asarray(seg, np.float64)[None, :, 0], np.asarray(seg, np.float64)[None, :, 1]
    ab = b - a
    t = np.clip(np.einsum("nkc,nkc->nk", p - a, ab) / np.maximum(np.einsum("nkc,nkc->nk", ab, ab), 1e-12), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def penetration(cloth_rest: np.ndarray, cloth_frames: np.ndarray, limb_rest: np.ndarray, limb_frames: np.ndarray,
                radius: np.ndarray) -> float:
    """Deepest penetration (metres) of the limbs through the cloth over a clip.

    The body is modelled by capsules: limb_rest (K, 2, 3) and limb_frames (F, K, 2, 3) segment ends
    (e.g. hip -> knee -> ankle), radius (K,) metres. A cloth vertex at distance d from capsule k is
    r_k - d inside it; cloth_rest (n, 3) and cloth_frames (F, n, 3) are the cloth vertices. The
    penetration of a vertex is its depth in a frame minus its depth at rest (both clipped at 0), so
    cloth that already wraps the leg at rest counts only what the motion adds: how far a leg
    pokes through the sheet. 0 without cloth or limbs.
    """
    r = np.asarray(radius, np.float64)[None, :]
    if len(cloth_rest) == 0 or r.size == 0:
        return 0.0
    depth0 = np.maximum(r - segment_distance(cloth_rest, limb_rest), 0.0)
    worst = 0.0
    for x, seg in zip(np.asarray(cloth_frames), np.asarray(limb_frames)):
        depth = np.maximum(r - segment_distance(x, seg), 0.0)
        worst = max(worst, float((depth - depth0).max()))
    return max(worst, 0.0)


def line_fragments(image: np.ndarray, line_rgb, region: np.ndarray | None = None, max_dist: float = 70.0,
                   min_px: int = 4) -> int:
    """Number of 8-connected pieces (of at least ``min_px`` pixels) of pixels within ``max_dist``
    (RGB) of ``line_rgb``, inside ``region`` (grown by 3 px) when given. image: (H, W, 3) uint8."""
    d = np.linalg.norm(np.asarray(image, np.float64)[..., :3] - np.asarray(line_rgb, np.float64), axis=-1)
    m = d <= max_dist
    if region is not None:
        m &= ndimage.binary_dilation(np.asarray(region, bool), iterations=3)
    lab, n = ndimage.label(m, structure=np.ones((3, 3), bool))
    if n == 0:
        return 0
    sizes = np.bincount(lab.ravel(), minlength=n + 1)[1:]
    return int((sizes >= min_px).sum())


def near_white_fraction(image: np.ndarray, region: np.ndarray, level: int = 245) -> float:
    """Fraction of ``region`` pixels with every channel >= ``level`` (untextured white)."""
    r = np.asarray(region, bool)
    if not r.any():
        return 0.0
    return float((np.asarray(image)[..., :3][r] >= level).all(axis=1).mean())


def amplitude_lag(dynamic: np.ndarray, kinematic: np.ndarray, weight: np.ndarray, fps: float, px_per_m: float,
                  threshold: float = 0.5, max_lag_s: float = 0.5) -> dict[str, float]:
    """Secondary motion of the vertices with ``weight >= threshold`` against plain skinning.

    dynamic, kinematic: (F, V, 3) metres; the front view is orthographic with ``px_per_m``.
    amplitude_px: 95th percentile over frames x vertices of the projected |x_dyn - x_kin|;
    lag_s: the delay k / fps (0 <= k <= max_lag_s * fps) maximising the correlation of the region's
    mean image-plane velocity under dynamics at t + k with the skinned one at t (0 when rigid or
    still); corr: that correlation. Returns zeros when no vertex is selected.
    """
    w = np.asarray(weight) >= threshold
    out = {"amplitude_px": 0.0, "lag_s": 0.0, "corr": 0.0, "vertices": int(w.sum())}
    if not w.any() or len(dynamic) < 3:
        return out
    dyn = np.asarray(dynamic)[:, w, :2].astype(np.float64)
    kin = np.asarray(kinematic)[:, w, :2].astype(np.float64)
    out["amplitude_px"] = float(np.percentile(np.linalg.norm(dyn - kin, axis=-1), 95) * px_per_m)
    vd = np.diff(dyn.mean(axis=1), axis=0)  # (F-1, 2)
    vk = np.diff(kin.mean(axis=1), axis=0)
    K = int(min(max_lag_s * fps, len(vd) - 2))
    best, best_k = -np.inf, 0
    for k in range(max(K, 0) + 1):
        a, b = vd[k:], vk[:len(vk) - k]
        den = float(np.linalg.norm(a) * np.linalg.norm(b))
        c = float((a * b).sum()) / den if den > 1e-12 else 0.0
        if c > best + 1e-9:
            best, best_k = c, k
    out["lag_s"] = best_k / float(fps)
    out["corr"] = float(best)
    return out


def _peak_delay(a: np.ndarray, b: np.ndarray, K: int) -> tuple[float, float]:
    """The delay k (frames, -K <= k <= K, refined to a sub-frame value by a parabola through the normalised
    cross-correlation at k - 1, k, k + 1) maximising the correlation of a(t + k) with b(t); a, b: (T, n).
    Returns (delay, correlation at the integer peak); (0, 0) when either is still."""
    T = len(a)
    c = np.zeros(2 * K + 1)
    for i, k in enumerate(range(-K, K + 1)):
        x, y = (a[k:], b[:T - k]) if k >= 0 else (a[:T + k], b[-k:])
        den = float(np.linalg.norm(x) * np.linalg.norm(y))
        c[i] = float((x * y).sum()) / den if den > 1e-12 else 0.0
    if not c.any():
        return 0.0, 0.0
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < 2 * K:
        curv = c[i - 1] - 2.0 * c[i] + c[i + 1]
        frac = 0.5 * (c[i - 1] - c[i + 1]) / curv if curv < -1e-12 else 0.0
    return i - K + frac, float(c[i])


def strand_lag(dynamic_tips: np.ndarray, kinematic_tips: np.ndarray, fps: float, max_lag_s: float = 0.5,
               axes: tuple[int, ...] = (0, 1)) -> dict:
    """How far each strand's tip trails the motion it would have if rigid (follow-through).

    dynamic_tips, kinematic_tips: (F, C, 3) metres, the simulated and the rigid (root frame carried
    rigidly, i.e. plain skinning) tip of every strand; the front view's image plane is x, y; ``axes``: the
    velocity components compared ((0,): the sideways swing alone, which a taut hanging strand cannot pass
    on at once; (1,): the bounce, which it does).
    Per strand: the delay maximising the normalised cross-correlation of the simulated tip's image-plane
    velocity at t + k with the rigid tip's at t, |k| <= max_lag_s, to a sub-frame value (parabolic peak).
    lag_s: the median over strands, each weighted by its rigid tip's motion (sum of squared velocities),
    so strands that barely move do not count; per_strand_s: (C,) list; corr: the weighted mean peak
    correlation. A rigid strand has lag 0 exactly. Zeros when no strand moves."""
    dyn = np.asarray(dynamic_tips, np.float64)[..., list(axes)]
    kin = np.asarray(kinematic_tips, np.float64)[..., list(axes)]
    out = {"lag_s": 0.0, "corr": 0.0, "per_strand_s": []}
    if dyn.ndim != 3 or dyn.shape[1] == 0 or len(dyn) < 4:
        return out
    vd, vk = np.diff(dyn, axis=0), np.diff(kin, axis=0)
    K = int(max(min(max_lag_s * fps, len(vd) - 3), 1))
    lags, corr = np.zeros(dyn.shape[1]), np.zeros(dyn.shape[1])
    for c in range(dyn.shape[1]):
        lags[c], corr[c] = _peak_delay(vd[:, c], vk[:, c], K)
    w = (vk ** 2).sum(axis=(0, 2))
    if w.sum() <= 1e-18:
        return out
    order = np.argsort(lags, kind="stable")
    cw = np.cumsum(w[order])
    med = float(lags[order][int(np.searchsorted(cw, 0.5 * cw[-1]))])
    out.update(lag_s=med / float(fps), corr=float((w * corr).sum() / w.sum()),
               per_strand_s=[float(v) / float(fps) for v in lags])
    return out


def strand_fold(joints: np.ndarray, rest_joints: np.ndarray) -> float:
    """The least ratio, over frames, chains and joints k, of the distance between joints k-1 and k+1 to its value
    in ``rest_joints``: joints, rest_joints (F, C, P, 3) (or (C, P, 3) for the rest) metres. 1: no joint is
    ever bent more than drawn; a chain folding into a zigzag takes it towards 0. 1.0 without any such joint."""
    J = np.asarray(joints, np.float64)
    K = np.broadcast_to(np.asarray(rest_joints, np.float64), J.shape)
    if J.shape[-2] < 3 or J.size == 0:
        return 1.0
    d = np.linalg.norm(J[..., 2:, :] - J[..., :-2, :], axis=-1)
    d0 = np.linalg.norm(K[..., 2:, :] - K[..., :-2, :], axis=-1)
    ok = d0 > 1e-9
    return float(np.min(d[ok] / d0[ok])) if ok.any() else 1.0
