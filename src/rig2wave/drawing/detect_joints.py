"""Automatic 2D joints from the silhouette of a roughly frontal A/T-pose drawing (the 16 AD joints, then
:func:`rig2wave.drawing.ad_canonical.ad_to_canonical`)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rig2wave.drawing.ad_canonical import AD_JOINTS, ad_to_canonical
from rig2wave.errors import InputError
from rig2wave.runtime import info

#: Working height (px) of the silhouette for the skeleton graph.
AUTO_HEIGHT_PX = 256
#: The root sits this fraction of the character height above the top of the gap between the legs.
CROTCH_RAISE = 0.05
#: The shoulder is where the hand-to-body path's radius first exceeds this multiple of the arm's.
SHOULDER_WIDENING = 1.5
#: An arm is thin: its radius (median over 15-50 % of the hand-to-centre path) is at most this
#: fraction of the silhouette's largest inscribed radius (measured: drawn arms 0.24-0.29; cloak
#: corners, skirt hems and arms merged with the torso 0.5-0.8).
ARM_MAX_RADIUS = 0.4
#: A skeleton end in the lower quarter of the silhouette is a hand only when its path leaves the trunk
#: (spine and legs) at least this fraction of the height above the crotch (long arms hang low; shoes, hems
#: and skirt corners branch off the legs).
LOW_HAND_BRANCH = 0.1
#: With no skeleton end above the centre near the centre line, an end thinner than this fraction of the
#: widest node whose inscribed disc lies above the centroid is a raised hand, not the head: the head (a stick
#: figure's head merged with the raised arm beside it loses its own end) is that widest node when it lies on the
#: centre line with the silhouette's top within 1.5 x its radius above it (the top of the figure, not a chest).
HEAD_END_THIN = 0.25
#: Fallback arm hanging at the side (fractions of the shoulder-to-root drop): shoulder below the
#: neck, elbow and hand below the shoulder; the shoulder inset from the torso's edge (fraction of
#: its half-width), elbow and hand a little outward.
HANG_SHOULDER, HANG_ELBOW, HANG_HAND = 0.15, 0.5, 0.95
HANG_INSET, HANG_OUT_ELBOW, HANG_OUT_HAND = 0.85, 0.1, 0.2
#: A skeleton end branching off the head path above the neck within this multiple of the head's radius
#: from its centre is a fork of the head's skeleton, not a hand.
HEAD_FORK_REACH = 2.0
#: The root lies at most this fraction of the neck-to-feet drop below the neck (hips are about half-way;
#: binding only where a long dress or cloak hides the crotch).
ROOT_MAX_DROP = 0.62
#: Arms drawn over the body (crossed over the chest): a pixel is skin when its colour lies within this
#: RGB distance (0..255) of the face's median colour; the skin pieces between the shoulders' row and the
#: root, closed over outlines by SKIN_CLOSE_PX (working pixels), that reach both sides of the spine by at
#: least CROSS_REACH of the torso's half-width are a pair of crossed forearms.
SKIN_TOL = 40.0
SKIN_CLOSE_PX = 2
CROSS_REACH = 0.5
#: Crossed forearms: each hand lies on the far side of the spine, this fraction of the way from the
#: spine to the other arm's elbow (a hand rests on the opposite forearm, short of the opposite elbow).
CROSS_HAND = 0.5
#: With crossed forearms the shoulders come from the fallback (on the shoulder line, not at the arm's
#: widening): the chest (AD torso) lies this fraction of the shoulder-to-root drop below them. (Not used for
#: hidden arms: under long hair the fallback shoulders can sit too low already.)
CHEST_DROP = 0.28

#: Hair found by its colour (no hair mask given, :func:`hair_by_colour`): the hair colour is the dominant colour of the
#: head's cap (the silhouette's top HAIR_CAP_DEPTH x the head end's radius r, within HAIR_CAP_HALF r of the
#: head end's column); it must differ from the face's colour (within HAIR_FACE r of the point HAIR_FACE_DROP r
#: below the head end) by HAIR_MIN_CONTRAST (RGB distance 0..441). Hair is what lies within HAIR_TOL of that colour (at most half the contrast), opened by
#: HAIR_OPEN_PX working px (outlines of the hair's colour go), in pieces of at least (HAIR_MIN_PIECE r)^2 px touching
#: the cap or the head (within HAIR_HEAD_REACH r of the head end) or within HAIR_LINK r of such a piece (across an
#: outline, HAIR_LINK_STEPS times), grown by HAIR_OPEN_PX;
#: it is kept when it covers at most HAIR_MAX_SHARE of the silhouette.
HAIR_CAP_DEPTH, HAIR_CAP_HALF = 0.3, 0.3
HAIR_FACE, HAIR_FACE_DROP = 0.35, 0.15
HAIR_MIN_CONTRAST = 30.0
HAIR_LINK, HAIR_LINK_STEPS = 0.6, 4
HAIR_MIN_PIECE = 0.3
HAIR_HEAD_REACH = 1.3
HAIR_TOL = 40.0
HAIR_OPEN_PX = 2
HAIR_MAX_SHARE = 0.4


def auto_joints(mask: np.ndarray, image: np.ndarray | None = None,
                hair: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Canonical joints detected from a roughly frontal A/T-pose silhouette.

    mask: (H, W) bool; image: (H, W, 3) uint8 drawing, used to find drawn eyes (optional); hair: (H, W)
    bool front hair mask, removed from the silhouette so hair is not taken for limbs; without one, the hair
    the drawing shows by its colour (:func:`hair_by_colour`) is removed instead. Returns canonical joint
    name -> (2,) float32 pixel (x, y). Raises InputError when the silhouette has no humanoid layout.
    """
    return auto_joints_and_hair(mask, image, hair)[0]


def auto_joints_and_hair(mask: np.ndarray, image: np.ndarray | None = None,
                         hair: np.ndarray | None = None) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """:func:`auto_joints`, and the (H, W) bool front hair the joints were found without: the given ``hair``,
    else the hair found by its colour (None when there is none, or when removing it lost the head end)."""
    body, head, w = mask, None, None
    if hair is None and image is not None:
        hair, head, w = _hair_by_colour(mask, image)
    if hair is not None:
        from rig2wave.drawing.foreground import largest_component

        b = largest_component(mask & ~hair)
        if b.sum() > 0.5 * mask.sum():
            body = b
    try:
        ad = _auto_ad_joints(body, image, head, w if hair is None else None)
    except InputError:
        if head is None:
            raise
        # the hair found by its colour took the top of the head with it: no hair then
        body, hair = mask, None
        ad = auto_ad_joints(body, image)
    return ad_to_canonical(ad, mask, hair, image), hair


def hair_by_colour(mask: np.ndarray, image: np.ndarray) -> np.ndarray | None:
    """(H, W) bool front hair of a drawing found by its colour, or None when the head shows none.

    mask: (H, W) bool silhouette; image: (H, W, 3) uint8 drawing. On the working silhouette (:func:`_working`):
    the hair colour is the dominant colour of the head's cap (HAIR_CAP_*), the face's that of its centre
    (:func:`_dominant`); with less
    than HAIR_MIN_CONTRAST between them (a bald or uncoloured head, a stick figure, a face under the hair) there
    is no hair. Hair: the silhouette's pixels within min(HAIR_TOL, contrast / 2) of the hair colour, opened by
    HAIR_OPEN_PX (the outlines go when the hair is as dark as the lines), the pieces that touch the cap, grown by
    HAIR_OPEN_PX over the hair's own outline; None when that is more than HAIR_MAX_SHARE of the silhouette.
    """
    return _hair_by_colour(mask, image)[0]


def _hair_by_colour(mask: np.ndarray, image: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None,
                                                                  _Working | None]:
    """:func:`hair_by_colour`, and the head end it was found from with its inscribed radius ((3,): image x, y,
    r px; None without hair): the silhouette without its hair must keep a head end there (a head whose top
    hair is removed can lose its own skeleton end); and the silhouette's :class:`_Working` (None when it has
    none), which auto_joints reuses when no hair is found."""
    try:
        w = _working(mask, image)
    except InputError:
        return None, None, None
    if w.rgb is None:
        return None, None, w
    hh, ww = w.small.shape
    yy, xx = np.mgrid[0:hh, 0:ww]
    P, r_h = w.XY[w.HT], float(w.r[w.HT])  # the head end sits near the centre of the top of the head
    cols = w.small & (np.abs(xx - P[0]) <= HAIR_CAP_HALF * r_h) & (yy < P[1])
    top = np.where(cols.any(axis=0), np.argmax(cols, axis=0), hh)  # the silhouette's top in each column
    cap = cols & (yy >= top[None]) & (yy <= top[None] + HAIR_CAP_DEPTH * r_h)
    face = w.small & ((xx - P[0]) ** 2 + (yy - P[1] - HAIR_FACE_DROP * r_h) ** 2 <= (HAIR_FACE * r_h) ** 2)
    if cap.sum() < 8 or face.sum() < 8:
        return None, None, w
    hair_rgb, face_rgb = _dominant(w.rgb[cap]), _dominant(w.rgb[face])
    contrast = float(np.linalg.norm(hair_rgb - face_rgb))
    if contrast < HAIR_MIN_CONTRAST:
        return None, None, w
    near = w.small & (np.linalg.norm(w.rgb - hair_rgb, axis=-1) <= min(HAIR_TOL, 0.5 * contrast))
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * HAIR_OPEN_PX + 1, 2 * HAIR_OPEN_PX + 1))
    near = cv2.morphologyEx(near.astype(np.uint8), cv2.MORPH_OPEN, disk)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(near, connectivity=8)
    lab[np.isin(lab, np.nonzero(stats[:, cv2.CC_STAT_AREA] < (HAIR_MIN_PIECE * r_h) ** 2)[0])] = 0  # eyes, dots
    head = (xx - P[0]) ** 2 + (yy - P[1]) ** 2 <= (HAIR_HEAD_REACH * r_h) ** 2  # pigtails start beside it
    hair = np.isin(lab, np.unique(lab[(cap | head) & (near > 0)])) & (lab > 0)
    k_link = max(1, int(round(HAIR_LINK * r_h)))
    link = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k_link + 1, 2 * k_link + 1))
    for _ in range(HAIR_LINK_STEPS):  # pieces across an outline (hair behind the shoulders, pigtails)
        reach = (cv2.dilate(hair.astype(np.uint8), link) > 0) & (lab > 0)
        grown = np.isin(lab, np.unique(lab[reach])) & (lab > 0)
        if grown.sum() == hair.sum():
            break
        hair = grown
    hair = (cv2.dilate(hair.astype(np.uint8), disk) > 0) & w.small
    if not hair.any() or hair.sum() > HAIR_MAX_SHARE * w.small.sum():
        return None, None, w
    y0, y1, x0, x1, pad = w.crop
    full = cv2.resize(hair.astype(np.uint8), (x1 - x0 + 2 * pad, y1 - y0 + 2 * pad), interpolation=cv2.INTER_NEAREST)
    out = np.zeros(mask.shape, bool)
    out[y0:y1, x0:x1] = full[pad:-pad, pad:-pad] > 0
    return out & mask, np.append(w.to_image(P), r_h / (w.small.shape[1] / (x1 - x0 + 2 * pad))), w


def _dominant(rgb: np.ndarray, step: float = 24.0) -> np.ndarray:
    """The dominant colour of (n, 3) float colours: the median of those in the most common cube of ``step``
    (a per-channel median of a cap half hair, half outline or skin mixes the channels)."""
    q = np.floor(rgb / step).astype(np.int64)
    code = (q[:, 0] * 64 + q[:, 1]) * 64 + q[:, 2]
    vals, counts = np.unique(code, return_counts=True)
    return np.median(rgb[code == vals[np.argmax(counts)]], axis=0)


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


def auto_ad_joints(mask: np.ndarray, image: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The 16 AD joints of a frontal A/T-pose silhouette (H, W) bool, as pixel (x, y) float64.

    On the skeleton graph of the silhouette (scaled to AUTO_HEIGHT_PX): feet are the lowest skeleton
    ends left and right of the centroid, hands the most lateral ends above the lower quarter, the
    head the top end nearest the centre line. The root sits CROTCH_RAISE * height above the top of the
    gap between the legs (or at the top of the foot-to-foot path when the legs touch), midway between
    the hips, which lie on the legs' centre lines; shoulders are where the hand-to-centre path widens
    beyond SHOULDER_WIDENING x the arm's radius; elbows halve the arm paths, knees sit halfway down from
    hip to foot; hands and feet are the widest points of their last 15%; the chest (AD torso) is on the
    spine path at the shoulders' height and the AD neck halfway from it to the head end.

    Arms the silhouette does not show hang at the sides (:func:`_hanging_arms`), unless ``image``
    ((H, W, 3) uint8, the drawing) shows them crossed over the chest (:func:`_crossed_forearms`: a piece of
    the face's skin colour reaching across the spine), which places the elbows and hands on it.
    """
    return _auto_ad_joints(mask, image)


def _auto_ad_joints(mask: np.ndarray, image: np.ndarray | None = None, head: np.ndarray | None = None,
                    w: "_Working | None" = None) -> dict[str, np.ndarray]:
    """:func:`auto_ad_joints`, its head end near ``head`` (see :func:`_working`), on ``w`` when already built."""
    w = w or _working(mask, image, head)
    small, rgb, to_image, dt, r, XY, xs, ys = w.small, w.rgb, w.to_image, w.dt, w.r, w.XY, w.xs, w.ys
    cx, cy, c, ends, h, lhs, rhs, RF, LF, pred = w.cx, w.cy, w.c, w.ends, w.h, w.lhs, w.rhs, w.RF, w.LF, w.pred
    HT, head_path, k_head, k_neck = w.HT, w.head_path, w.k_head, w.k_neck
    fail = _FAIL
    arm_zone = max(ys[RF], ys[LF]) - 0.25 * h
    r_max = float(dt.max())
    on_head = np.full(len(ys), -1.0)
    on_head[head_path] = _arclen(XY[head_path])
    neck, s_neck = XY[k_neck], float(on_head[k_neck])

    # paths that keep off the head: an arm raised beside the head can touch its outline (a grown mask closes
    # the gap), and its shortest path from the centre then runs through the head and reads as a fork of it
    from scipy.sparse import diags
    from scipy.sparse.csgraph import dijkstra

    off = np.ones(len(ys))
    off[head_path[on_head[head_path] > s_neck]] = 0.0
    D = diags(off)
    dist_off, pred_off = dijkstra(D @ w.A @ D, directed=False, indices=c, return_predecessors=True)

    def limb_path(e: int) -> np.ndarray:
        """Nodes from the centre to end ``e``: off the head above the neck where the skeleton allows."""
        return _path(pred_off, c, e) if np.isfinite(dist_off[e]) else _path(pred[0], c, e)

    def is_arm(e: int) -> bool:
        """A hand end: lateral beyond the torso's half-width at the centre, on a thin limb, not a fork of
        the head's skeleton (branching off above the neck and ending within the head)."""
        if e == HT or abs(xs[e] - cx) <= r[c]:
            return False
        path = limb_path(e)
        if float(on_head[path].max()) > s_neck and \
                np.linalg.norm(XY[e] - XY[k_head]) <= HEAD_FORK_REACH * r[k_head]:
            return False
        path = path[::-1]
        s = _arclen(XY[path])
        zone = (s > 0.15 * s[-1]) & (s <= 0.5 * s[-1])
        return bool(zone.any()) and float(np.median(r[path][zone])) <= ARM_MAX_RADIUS * r_max

    legs = _path(pred[1], RF, LF)
    crotch = int(legs[np.argmin(ys[legs])])
    trunk = np.zeros(len(ys), bool)  # the skeleton's spine and legs: head end -> centre -> crotch, foot to foot
    trunk[np.concatenate([head_path, _path(pred[0], c, crotch), legs])] = True

    def low_hand(e: int) -> bool:
        """An end in the lower quarter is a hand (long arms, a chibi's short body) when its path leaves the
        trunk LOW_HAND_BRANCH x height or more above the crotch (a shoulder), not at the legs or a hem."""
        path = _path(pred[0], c, e)
        j = path[np.nonzero(trunk[path])[0][-1]]
        return bool(ys[j] <= ys[crotch] - LOW_HAND_BRANCH * h)

    cand_r = [e for e in lhs if e != RF and (ys[e] < arm_zone or low_hand(e)) and is_arm(e)]
    cand_l = [e for e in rhs if e != LF and (ys[e] < arm_zone or low_hand(e)) and is_arm(e)]
    RH = int(cand_r[np.argmin(xs[cand_r])]) if cand_r else -1
    LH = int(cand_l[np.argmax(xs[cand_l])]) if cand_l else -1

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
    # a long dress or cloak hides the crotch: its gap begins at the hem; the root stays within
    # ROOT_MAX_DROP of the neck-to-feet drop below the neck
    y_feet = max(ys[RF], ys[LF])
    root[1] = min(root[1], neck[1] + ROOT_MAX_DROP * max(y_feet - neck[1], 1.0))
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
        if end < 0:
            continue
        path = limb_path(end)[::-1]  # hand -> centre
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
    missing = [side for side, end in (("right", RH), ("left", LH)) if end < 0]
    chest_y = None
    if missing:
        hung = _hanging_arms(small, XY[head_path], neck, root, missing)
        crossed = None
        if rgb is not None and len(missing) == 2:
            crossed = _crossed_forearms(small, rgb, XY[k_head], float(r[k_head]), XY[head_path], hung, root)
        for side, (shoulder, elbow, hand) in hung.items():
            if crossed is not None:
                elbow, hand = crossed[side]
            ad[f"{side}_shoulder"], ad[f"{side}_elbow"], ad[f"{side}_hand"] = (
                to_image(shoulder), to_image(elbow), to_image(hand))
            shoulder_y.append(shoulder[1])
        if crossed is not None:  # both shoulders on the shoulder line: the chest lies below it
            y_s = float(np.mean(shoulder_y))
            chest_y = y_s + CHEST_DROP * max(float(root[1]) - y_s, 1.0)
        if crossed is not None:
            info("automatic joints: both arms are crossed over the chest (found by the skin colour); their "
                 "elbows and hands are placed there. Give --joints char_cfg.yaml to place the arms yourself")
        else:
            info(f"warning: automatic joints found no {' and no '.join(missing)} arm (hidden under hair or "
                 "clothes, or crossed over the body); placed hanging at the side. Give --joints char_cfg.yaml "
                 "to place the arms yourself")
    # spine: root -> centre -> head end; chest at the shoulders' mean height, neck hint halfway to the head end
    spine = np.concatenate([_path(pred[0], c, crotch)[::-1], _path(pred[0], c, HT)[1:]])
    pts = XY[spine]
    s = _arclen(pts)
    above = pts[:, 1] <= root[1]
    cand = np.nonzero(above)[0] if above.any() else np.arange(len(pts))
    k_chest = int(cand[np.argmin(np.abs(pts[cand, 1] - (np.mean(shoulder_y) if chest_y is None else chest_y)))])
    k_hint = int(np.argmin(np.abs(s - 0.5 * (s[k_chest] + s[-1]))))
    ad["torso"], ad["neck"] = to_image(pts[k_chest]), to_image(pts[k_hint])
    return {n: ad[n] for n in AD_JOINTS}



_FAIL = ("automatic joints found no {} in the silhouette (they need a roughly frontal A/T pose with "
         "arms and legs apart); give the joints with --joints char_cfg.yaml")


class _HeadLost(InputError):
    """The silhouette without the hair found by its colour has no head end where the head was."""


@dataclass
class _Working:
    """The silhouette at the working scale and its skeleton graph, with the feet and the head found.

    small: (h, w) bool silhouette scaled to AUTO_HEIGHT_PX high (padded); rgb: (h, w, 3) float32 drawing at that
    scale or None; to_image: working (x, y) -> image (x, y) px; dt: (h, w) float32 inscribed radius (working px);
    ys, xs, A, degree: :func:`_skeleton_graph`; XY: (n, 2) skeleton nodes (x, y), r: (n,) their radius; (cx, cy):
    the silhouette's centroid, c the node nearest it; ends: the degree-1 nodes, lhs / rhs those left / right of
    cx; h: silhouette height (working px); RF, LF: the feet (lowest ends left and right); pred: dijkstra
    predecessors from c (row 0) and RF (row 1); HT: the head end; head_path: nodes from c to HT; k_head, k_neck:
    :func:`_neck`."""

    small: np.ndarray
    rgb: np.ndarray | None
    to_image: object
    dt: np.ndarray
    ys: np.ndarray
    xs: np.ndarray
    A: object
    XY: np.ndarray
    r: np.ndarray
    cx: float
    cy: float
    c: int
    ends: np.ndarray
    h: float
    lhs: np.ndarray
    rhs: np.ndarray
    RF: int
    LF: int
    pred: np.ndarray
    HT: int
    head_path: np.ndarray
    k_head: int
    k_neck: int
    crop: tuple[int, int, int, int, int]  # y0, y1, x0, x1, pad of the silhouette's box in the image


def _working(mask: np.ndarray, image: np.ndarray | None, head: np.ndarray | None = None) -> _Working:
    """:class:`_Working` of a (H, W) bool silhouette and its (H, W, 3) uint8 drawing (optional); the head end
    is the skeleton end above the centroid nearest ``head`` ((3,): image (x, y) px and a reach, px) when given
    (:class:`_HeadLost` when none lies within the reach), else the top end nearest the centre line. Raises
    InputError when it has no two legs or no head."""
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
    rgb = None
    if image is not None and np.shape(image)[:2] == mask.shape:
        rgb = cv2.resize(np.pad(np.asarray(image)[y0:y1, x0:x1, :3], ((pad, pad), (pad, pad), (0, 0)), mode="edge"),
                         size, interpolation=cv2.INTER_AREA).astype(np.float32)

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
    fail = _FAIL
    lhs, rhs = ends[xs[ends] < cx], ends[xs[ends] >= cx]
    if not len(lhs) or not len(rhs):
        raise InputError(fail.format("two separate legs"))
    RF, LF = int(lhs[np.argmax(ys[lhs])]), int(rhs[np.argmax(ys[rhs])])
    _, pred = dijkstra(A, directed=False, indices=[c, RF], return_predecessors=True)

    above = [e for e in ends if e not in (RF, LF) and ys[e] < cy]
    if not above:
        raise InputError(fail.format("head"))
    central = [e for e in above if abs(xs[e] - cx) <= r[c]]  # the head end is not lateral
    if head is not None:
        hx, hy = (head[0] - x0 + pad) * fx, (head[1] - y0 + pad) * fy
        HT = int(min(above, key=lambda e: (xs[e] - hx) ** 2 + (ys[e] - hy) ** 2))
        if np.hypot(xs[HT] - hx, ys[HT] - hy) > head[2] * fx:
            raise _HeadLost
    else:
        HT = int(min(central or above, key=lambda e: ys[e] + 0.5 * abs(xs[e] - cx)))
        up = np.nonzero(ys < cy - r)[0]  # nodes whose inscribed disc lies above the centroid
        k_wide = int(up[np.argmax(r[up])]) if len(up) else HT
        top = int(np.argmax(small[:, int(xs[k_wide])]))  # the silhouette's top above it
        if not central and r[HT] < HEAD_END_THIN * r[k_wide] and abs(xs[k_wide] - cx) <= r[k_wide] and \
                ys[k_wide] - top <= 1.5 * r[k_wide]:
            HT = k_wide  # a head merged with a raised arm has no end of its own: its widest node
    head_path = _path(pred[0], c, HT)  # centre -> head end
    k_head, k_neck = _neck(XY, r, head_path[::-1])
    return _Working(small, rgb, to_image, dt, ys, xs, A, XY, r, float(cx), float(cy), c, ends, h, lhs, rhs, RF, LF,
                    pred, HT, head_path, k_head, k_neck, (int(y0), int(y1), int(x0), int(x1), pad))



def _neck(XY: np.ndarray, r: np.ndarray, head_path: np.ndarray) -> tuple[int, int]:
    """(head, neck) skeleton nodes on the skeleton path from the head end to the centre (head_path: node
    indices): the head's widest node (radius r; the widest of the path's first 60 %) and the narrowest
    node between it and 85 % of the way to the centre."""
    s = _arclen(XY[head_path])
    rad = r[head_path]
    first = np.nonzero(s <= 0.6 * s[-1])[0]
    k_head = int(first[np.argmax(rad[first])]) if len(first) else 0
    mid = np.nonzero((np.arange(len(s)) > k_head) & (s <= 0.85 * s[-1]))[0]
    k_neck = int(mid[np.argmin(rad[mid])]) if len(mid) else len(head_path) // 2
    return int(head_path[k_head]), int(head_path[k_neck])


def _hanging_arms(small: np.ndarray, spine: np.ndarray, neck: np.ndarray, root: np.ndarray,
                  sides: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """A plausible pose for arms the silhouette does not show: (shoulder, elbow, hand) (x, y) per side,
    in the working image ``small``, hanging along the sides of the torso.

    spine: (n, 2) skeleton points from the centre to the head end; neck: :func:`_neck`. The shoulders lie
    HANG_SHOULDER of the neck-to-root drop below the neck, HANG_INSET of the torso's half-width (the
    silhouette's run around the spine at that row) out from the spine; elbow and hand HANG_ELBOW /
    HANG_HAND of the shoulder-to-root drop below, moved out by HANG_OUT_* of the half-width."""
    pts = spine
    drop = max(float(root[1] - neck[1]), 1.0)
    y_s = neck[1] + HANG_SHOULDER * drop
    row = int(np.clip(round(y_s), 0, small.shape[0] - 1))
    x_spine = float(pts[np.argmin(np.abs(pts[:, 1] - y_s)), 0])
    xs = np.nonzero(small[row])[0]
    runs = np.split(xs, np.nonzero(np.diff(xs) > 1)[0] + 1) if len(xs) else []
    run = next((u for u in runs if u[0] <= x_spine <= u[-1]), None)
    out = {}
    drop_s = max(float(root[1] - y_s), 1.0)
    for side in sides:
        sgn = -1.0 if side == "right" else 1.0  # the character's right is the image's left
        edge = (run[0] if sgn < 0 else run[-1]) if run is not None else x_spine + sgn * 0.1 * drop
        half = max(abs(float(edge) - x_spine), 1.0)
        shoulder = np.array([x_spine + sgn * HANG_INSET * half, y_s])
        elbow = np.array([shoulder[0] + sgn * HANG_OUT_ELBOW * half, y_s + HANG_ELBOW * drop_s])
        hand = np.array([shoulder[0] + sgn * HANG_OUT_HAND * half, y_s + HANG_HAND * drop_s])
        out[side] = (shoulder, elbow, hand)
    return out


def _crossed_forearms(small: np.ndarray, rgb: np.ndarray, head: np.ndarray, r_head: float, spine: np.ndarray,
                      hung: dict, root: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
    """(elbow, hand) (x, y) per side for forearms crossed over the chest, or None when the drawing shows none.

    small: (h, w) bool working silhouette; rgb: (h, w, 3) float32 drawing at the same scale; head: the head's
    widest skeleton point and r_head its inscribed radius (the face: the median colour of the silhouette's
    pixels within 0.6 r_head); spine: (n, 2) skeleton points from the centre to the head end; hung:
    :func:`_hanging_arms` of both sides (their shoulders give the row the arms start at). Skin is within SKIN_TOL
    of the face colour; the largest skin piece between the shoulders' row and the root (closed by SKIN_CLOSE_PX)
    must reach CROSS_REACH of the torso's half-width (the shoulders' distance from the spine) beyond the spine on
    both sides, and cover at most half of that zone (a skin-coloured torso is no pair of arms); the face must lie
    above the shoulders. Each elbow is the piece's lateral end on its own side, moved in by the piece's half-thickness
    there; each hand lies on the far side of the spine, CROSS_HAND of the way to the other elbow, on the piece's
    middle row of that column."""
    h, w = small.shape
    yy, xx = np.mgrid[0:h, 0:w]
    face = small & ((xx - head[0]) ** 2 + (yy - head[1]) ** 2 <= (0.6 * r_head) ** 2)
    y_top = max(float(s[0][1]) for s in hung.values())
    if face.sum() < 8 or head[1] + 0.5 * r_head > y_top:  # no face above the shoulders
        return None
    ref = np.median(rgb[face], axis=0)
    x_spine = float(spine[np.argmin(np.abs(spine[:, 1] - y_top)), 0])
    half = 0.5 * abs(float(hung["left"][0][0]) - float(hung["right"][0][0]))
    zone = small & (yy >= y_top) & (yy <= float(root[1]))
    skin = zone & (np.linalg.norm(rgb - ref, axis=-1) <= SKIN_TOL)
    k = 2 * SKIN_CLOSE_PX + 1
    skin = (cv2.morphologyEx(skin.astype(np.uint8), cv2.MORPH_CLOSE,
                             cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))) > 0) & zone
    n, lab, stats, _ = cv2.connectedComponentsWithStats(skin.astype(np.uint8), connectivity=8)
    if n < 2:
        return None
    piece = lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    ys, xs = np.nonzero(piece)
    if len(ys) > 0.5 * zone.sum():  # a skin-coloured torso, not arms over it
        return None
    if xs.min() > x_spine - CROSS_REACH * half or xs.max() < x_spine + CROSS_REACH * half:
        return None
    dt = cv2.distanceTransform(np.pad(piece, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
    r_band = max(float(np.median(dt[dt > 0])) * 2.0, 1.0)  # median of the distances ~ half the half-thickness
    elbow = {}
    for side, sgn in (("right", -1.0), ("left", 1.0)):  # the character's right is the image's left
        x_end = float(xs.min() if sgn < 0 else xs.max())
        near = np.abs(xs - (x_end - sgn * r_band)) <= 1.0
        elbow[side] = np.array([x_end - sgn * r_band, float(ys[near].mean()) if near.any() else float(ys.mean())])
    out = {}
    for side, other in (("right", "left"), ("left", "right")):
        x_hand = x_spine + CROSS_HAND * (elbow[other][0] - x_spine)
        col = np.abs(xs - x_hand) <= 1.0
        y_hand = float(ys[col].mean()) if col.any() else float(ys.mean())
        out[side] = (elbow[side], np.array([x_hand, y_hand]))
    return out
