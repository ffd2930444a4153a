"""Automatic 2D joints from the silhouette of a roughly frontal A/T-pose drawing (the 16 AD joints, then
:func:`rig2wave.drawing.ad_canonical.ad_to_canonical`)."""

from __future__ import annotations

import cv2
import numpy as np

from rig2wave.drawing.ad_canonical import AD_JOINTS, ad_to_canonical
from rig2wave.errors import InputError

#: Working height (px) of the silhouette for the skeleton graph.
AUTO_HEIGHT_PX = 256
#: The root sits this fraction of the character height above the top of the gap between the legs.
CROTCH_RAISE = 0.05
#: The shoulder is where the hand-to-body path's radius first exceeds this multiple of the arm's.
SHOULDER_WIDENING = 1.5


def auto_joints(mask: np.ndarray, image: np.ndarray | None = None,
                hair: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Canonical joints detected from a roughly frontal A/T-pose silhouette.

    mask: (H, W) bool; image: (H, W, 3) uint8 drawing, used to find drawn eyes (optional); hair: (H, W)
    bool front hair mask, removed from the silhouette so hair is not taken for limbs. Returns canonical joint
    name -> (2,) float32 pixel (x, y). Raises InputError when the silhouette has no humanoid layout.
    """
    body = mask
    if hair is not None:
        from rig2wave.drawing.foreground import largest_component

        b = largest_component(mask & ~hair)
        if b.sum() > 0.5 * mask.sum():
            body = b
    ad = auto_ad_joints(body)
    return ad_to_canonical(ad, mask, hair, image)


def _skeleton_graph(small: np.ndarray):
    """Pixel graph of the skeleton of ``small`` (h, w) bool: (ys, xs, csr adjacency, degree)."""
    from scipy.sparse import coo_matrix
    from skimage.morphology import skeletonize

    sk = skeletonize(small)
    n, lab = cv2.connectedComponents(sk.astype(np.uint8), connectivity=8)
    if n > 2:
        sizes = np.bincount(lab.ravel())[1:]
        sk = lab == 1 + int(np.argmax(sizes))
    ys, xs = np.nonzero(sk)
    h, w = sk.shape
    index = -np.ones((h + 2, w + 2), np.int64)
    index[ys + 1, xs + 1] = np.arange(len(ys))
    rows, cols, wts = [], [], []
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
        nb = index[ys + 1 + dy, xs + 1 + dx]
        ok = nb >= 0
        rows.append(np.arange(len(ys))[ok])
        cols.append(nb[ok])
        wts.append(np.full(ok.sum(), np.hypot(dy, dx)))
    r, c, wt = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
    A = coo_matrix((np.concatenate([wt, wt]), (np.concatenate([r, c]), np.concatenate([c, r]))),
                   shape=(len(ys), len(ys))).tocsr()
    degree = np.diff(A.indptr)
    return ys.astype(np.float64), xs.astype(np.float64), A, degree


def _path(pred: np.ndarray, src: int, dst: int) -> np.ndarray:
    """Node indices from src to dst along a dijkstra predecessor row."""
    out = [dst]
    while out[-1] != src:
        p = pred[out[-1]]
        if p < 0:
            return np.array([dst])
        out.append(int(p))
    return np.array(out[::-1])


def _arclen(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])


def auto_ad_joints(mask: np.ndarray) -> dict[str, np.ndarray]:
    """The 16 AD joints of a frontal A/T-pose silhouette (H, W) bool, as pixel (x, y) float64.

    On the skeleton graph of the silhouette (scaled to AUTO_HEIGHT_PX): feet are the lowest skeleton
    ends left and right of the centroid, hands the most lateral ends above the lower quarter, the
    head the top end nearest the centre line. The root sits CROTCH_RAISE * height above the top of the
    gap between the legs (or at the top of the foot-to-foot path when the legs touch), midway between
    the hips, which lie on the legs' centre lines; shoulders are where the hand-to-centre path widens
    beyond SHOULDER_WIDENING x the arm's radius; elbows halve the arm paths, knees sit halfway down from
    hip to foot; hands and feet are the widest points of their last 15%; the chest (AD torso) is on the
    spine path at the shoulders' height and the AD neck halfway from it to the head end.
    """
    from scipy.sparse.csgraph import dijkstra

    ys0, xs0 = np.nonzero(mask)
    if len(ys0) < 64:
        raise InputError("the silhouette is empty; automatic joints need a character mask")
    y0, y1, x0, x1 = ys0.min(), ys0.max() + 1, xs0.min(), xs0.max() + 1
    f = AUTO_HEIGHT_PX / float(y1 - y0)
    pad = 4
    crop = np.pad(mask[y0:y1, x0:x1], pad).astype(np.float32)
    size = (max(8, int(round(crop.shape[1] * f))), max(8, int(round(crop.shape[0] * f))))
    small = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), 1.5) > 0.5
    fx, fy = size[0] / crop.shape[1], size[1] / crop.shape[0]

    def to_image(p):  # small (x, y) -> image (x, y)
        return np.array([p[0] / fx - pad + x0, p[1] / fy - pad + y0], np.float64)

    dt = cv2.distanceTransform(np.pad(small, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
    ys, xs, A, degree = _skeleton_graph(small)
    if len(ys) < 10:
        raise InputError("the silhouette is too small or too thin for automatic joints; give --joints")
    XY = np.stack([xs, ys], axis=1)
    r = dt[ys.astype(int), xs.astype(int)]
    sy, sx = np.nonzero(small)
    cx, cy = sx.mean(), sy.mean()
    c = int(np.argmin((xs - cx) ** 2 + (ys - cy) ** 2))
    ends = np.nonzero(degree == 1)[0]
    h = float(sy.max() - sy.min())
    fail = ("automatic joints found no {} in the silhouette (they need a roughly frontal A/T pose with "
            "arms and legs apart); give the joints with --joints char_cfg.yaml")
    lhs, rhs = ends[xs[ends] < cx], ends[xs[ends] >= cx]
    if not len(lhs) or not len(rhs):
        raise InputError(fail.format("two separate legs"))
    RF, LF = int(lhs[np.argmax(ys[lhs])]), int(rhs[np.argmax(ys[rhs])])
    arm_zone = max(ys[RF], ys[LF]) - 0.25 * h
    cand_r = [e for e in lhs if e != RF and ys[e] < arm_zone]
    cand_l = [e for e in rhs if e != LF and ys[e] < arm_zone]
    if not cand_r or not cand_l:
        raise InputError(fail.format("two arms"))
    RH = int(cand_r[np.argmin(xs[cand_r])])
    LH = int(cand_l[np.argmax(xs[cand_l])])
    rest = [e for e in ends if e not in (RF, LF, RH, LH) and ys[e] < cy]
    if not rest:
        raise InputError(fail.format("head"))
    HT = int(rest[np.argmin(ys[rest] + 0.5 * np.abs(xs[rest] - cx))])

    _, pred = dijkstra(A, directed=False, indices=[c, RF], return_predecessors=True)
    legs = _path(pred[1], RF, LF)
    crotch = int(legs[np.argmin(ys[legs])])
    root = XY[crotch].copy()
    # the top of the gap between the legs (scanning up from between the legs, halfway down from the
    # skeleton junction to the feet) is a better crotch than the junction, which sits high in a wide body
    gy = int(round(0.5 * (root[1] + min(ys[RF], ys[LF]))))
    k_crotch = int(np.nonzero(legs == crotch)[0][0])
    xr = xs[legs[: k_crotch + 1]][np.argmin(np.abs(ys[legs[: k_crotch + 1]] - gy))]
    xl = xs[legs[k_crotch:]][np.argmin(np.abs(ys[legs[k_crotch:]] - gy))]
    gx = int(round(0.5 * (xr + xl)))
    col = small[: gy + 1, gx]
    if not col[gy]:
        fg_rows = np.nonzero(col)[0]
        if len(fg_rows):
            root[1] = max(root[1], fg_rows[-1] - CROTCH_RAISE * h)
    ad: dict[str, np.ndarray] = {}
    hip_x = []
    for side, path in (("right", legs[: k_crotch + 1][::-1]), ("left", legs[k_crotch:])):
        pts = XY[path]  # crotch -> foot
        yf = pts[-1, 1]
        span = max(yf - root[1], 1.0)
        upper = (pts[:, 1] >= root[1] + 0.15 * span) & (pts[:, 1] <= root[1] + 0.35 * span)
        hip = np.array([pts[upper, 0].mean() if upper.any() else pts[len(pts) // 4, 0], root[1]])
        s = _arclen(pts)
        tail = s >= 0.85 * s[-1]
        foot = pts[np.nonzero(tail)[0][np.argmax(r[path][tail])]]
        below = pts[:, 1] > hip[1]
        y_knee = 0.5 * (hip[1] + foot[1])
        cand = np.nonzero(below)[0] if below.any() else np.arange(len(pts))
        knee = pts[cand[np.argmin(np.abs(pts[cand, 1] - y_knee))]]
        ad[f"{side}_hip"], ad[f"{side}_knee"], ad[f"{side}_foot"] = to_image(hip), to_image(knee), to_image(foot)
        hip_x.append(hip[0])
    ad["root"] = ad["hip"] = to_image(np.array([np.mean(hip_x), root[1]]))
    shoulder_y = []
    for side, end in (("right", RH), ("left", LH)):
        path = _path(pred[0], c, end)[::-1]  # hand -> centre
        pts, rad = XY[path], r[path]
        s = _arclen(pts)
        if s[-1] <= 0:
            raise InputError(fail.format(f"{side} arm"))
        hand_zone = s <= 0.15 * s[-1]
        hand = pts[np.nonzero(hand_zone)[0][np.argmax(rad[hand_zone])]]
        arm_zone_k = (s > 0.15 * s[-1]) & (s <= 0.5 * s[-1])
        r_arm = float(np.median(rad[arm_zone_k])) if arm_zone_k.any() else float(np.median(rad))
        wide = np.nonzero((s > 0.15 * s[-1]) & (rad > SHOULDER_WIDENING * r_arm + 1.0))[0]
        k = int(wide[0]) if len(wide) else int(np.searchsorted(s, 0.6 * s[-1]))
        shoulder = pts[min(k, len(pts) - 1)]
        k_el = int(np.argmin(np.abs(s - 0.5 * (s[0] + s[min(k, len(s) - 1)]))))
        ad[f"{side}_shoulder"], ad[f"{side}_elbow"], ad[f"{side}_hand"] = (
            to_image(shoulder), to_image(pts[k_el]), to_image(hand))
        shoulder_y.append(shoulder[1])
    # spine: root -> centre -> head end; chest at the shoulders' mean height, neck hint halfway to the head end
    spine = np.concatenate([_path(pred[0], c, crotch)[::-1], _path(pred[0], c, HT)[1:]])
    pts = XY[spine]
    s = _arclen(pts)
    above = pts[:, 1] <= root[1]
    cand = np.nonzero(above)[0] if above.any() else np.arange(len(pts))
    k_chest = int(cand[np.argmin(np.abs(pts[cand, 1] - np.mean(shoulder_y)))])
    k_hint = int(np.argmin(np.abs(s - 0.5 * (s[k_chest] + s[-1]))))
    ad["torso"], ad["neck"] = to_image(pts[k_chest]), to_image(pts[k_hint])
    return {n: ad[n] for n in AD_JOINTS}

