"""AnimatedDrawings (AD) joints <-> the canonical joints of :data:`rig2wave.domain.CANONICAL_JOINTS`.

Both joint sources (a ``char_cfg.yaml``, :mod:`rig2wave.drawing.char_cfg`; automatic detection,
:mod:`rig2wave.drawing.detect_joints`) first produce the 16 AD joints, then :func:`ad_to_canonical` maps
them to the canonical set and derives the joints AD lacks:

* hips = AD root/hip, chest = AD torso, spine = midway between them;
* arms: AD shoulder -> ``*_arm`` (the shoulder joint), elbow -> ``*_forearm``, hand -> ``*_hand``;
  legs: AD hip -> ``*_up_leg``, knee -> ``*_leg``, foot -> ``*_foot``;
* head region: AD annotators put "neck" at the centre of the head (all three AD examples do), so it is
  used as the direction of the head from the chest. ``head_top`` is where the ray chest -> AD neck leaves
  the silhouette; the neck is the narrowest cross-section of the body (hair removed) between chest and
  head top: ``head`` at its top (skull base / chin), ``neck`` at its base. Without a clear narrowing
  (a head-less candy-corn body) they are placed at fixed fractions of chest -> AD neck.
* clavicles ``*_shoulder`` 40% of the way from the spine axis to the arm joint;
* face points (OpenPose-18 nose, eyes, ears): on drawn eyes when the drawing shows a pair of dark
  dots on the head (:func:`find_eyes`), else at the head centre, scaled by the head's width.

:func:`canonical_to_ad` maps back (AD neck = head centre), e.g. to compare with AD annotations.
"""

from __future__ import annotations

import re

import cv2
import numpy as np

from rig2wave.domain import CANONICAL_JOINTS

#: AnimatedDrawings joint name -> its parent (the layout of AD's char_cfg.yaml).
AD_JOINTS: dict[str, str | None] = {
    "root": None, "hip": "root", "torso": "hip", "neck": "torso",
    "right_shoulder": "torso", "right_elbow": "right_shoulder", "right_hand": "right_elbow",
    "left_shoulder": "torso", "left_elbow": "left_shoulder", "left_hand": "left_elbow",
    "right_hip": "root", "right_knee": "right_hip", "right_foot": "right_knee",
    "left_hip": "root", "left_knee": "left_hip", "left_foot": "left_knee",
}
#: AD name -> canonical name, for the joints that map one to one.
AD_TO_CANONICAL = {
    "torso": "chest",
    "right_shoulder": "right_arm", "right_elbow": "right_forearm", "right_hand": "right_hand",
    "left_shoulder": "left_arm", "left_elbow": "left_forearm", "left_hand": "left_hand",
    "right_hip": "right_up_leg", "right_knee": "right_leg", "right_foot": "right_foot",
    "left_hip": "left_up_leg", "left_knee": "left_leg", "left_foot": "left_foot",
}
#: AD limb joint -> the next joint of its limb (None at the hand/foot); the joints extra limbs copy.
AD_LIMB_CHILD: dict[str, str | None] = {
    f"{s}_{a}": (f"{s}_{b}" if b else None) for s in ("right", "left")
    for a, b in (("shoulder", "elbow"), ("elbow", "hand"), ("hand", None),
                 ("hip", "knee"), ("knee", "foot"), ("foot", None))}
#: ``<base><k>`` / ``<base>_<k>``: a numbered copy of a joint (``right_shoulder2``, ``right_arm_3``)
AD_COPY = re.compile(r"^(?P<base>[a-z_]+?)_?(?P<k>\d+)$")


def unit(v: np.ndarray, fallback=(0.0, -1.0)) -> np.ndarray:
    """v / |v| ((2,) float64), or ``fallback`` for a (near) zero vector."""
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-6 else np.array(fallback, np.float64)


def _ray_exit(mask: np.ndarray, p: np.ndarray, d: np.ndarray, max_len: float) -> np.ndarray:
    """Last silhouette pixel on the ray p + t d (t >= 0, unit d) before it leaves ``mask`` for good
    (gaps shorter than 3 px are crossed)."""
    H, W = mask.shape
    t = np.arange(0.0, max_len, 0.5)
    q = p[None] + t[:, None] * d[None]
    j = np.round(q[:, 0]).astype(int)
    i = np.round(q[:, 1]).astype(int)
    inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    fg = np.zeros(len(t), bool)
    fg[inside] = mask[i[inside], j[inside]]
    if not fg.any():
        return p.copy()
    # stop at the first background run longer than 3 px (6 samples)
    bg_run = np.convolve(~fg, np.ones(6), mode="full")[: len(t)] >= 6
    stop = np.argmax(bg_run) if bg_run.any() else len(t)
    last = np.nonzero(fg[:stop])[0]
    return q[last[-1]] if len(last) else p.copy()


def _chord_widths(mask: np.ndarray, centres: np.ndarray, v: np.ndarray, reach: float) -> np.ndarray:
    """Width (px) of the silhouette run through each centre (S, 2) along the unit direction v."""
    H, W = mask.shape
    k = np.arange(-reach, reach + 0.5, 1.0)
    q = centres[:, None, :] + k[None, :, None] * v[None, None, :]
    j = np.round(q[..., 0]).astype(int)
    i = np.round(q[..., 1]).astype(int)
    inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    fg = np.zeros(q.shape[:2], bool)
    fg[inside] = mask[i[inside], j[inside]]
    c = len(k) // 2
    idx = np.arange(len(k))[None, :]
    left_bg = np.where(~fg[:, : c + 1], idx[:, : c + 1], -1).max(axis=1)
    right_bg = np.where(~fg[:, c:], idx[:, c:], len(k)).min(axis=1)
    width = (right_bg - left_bg - 1).astype(np.float64)
    width[~fg[:, c]] = 0.0
    return width


def ad_to_canonical(ad: dict[str, np.ndarray], mask: np.ndarray | None = None,
                    hair: np.ndarray | None = None, image: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Canonical joints (CANONICAL_JOINTS, with face points) from the 16 AD joints (see module doc).

    mask / hair: (H, W) bool silhouette and front hair mask; without a mask the head is placed by
    proportions only. image: (H, W, 3) uint8 drawing; when given, drawn eyes (a pair of dark blobs
    level with each other on the head) place the eyes, nose and ears (see :func:`find_eyes`).
    """
    P = {k: np.asarray(v, np.float64) for k, v in ad.items()}
    out: dict[str, np.ndarray] = {"hips": P.get("hip", P["root"])}
    for a, c in AD_TO_CANONICAL.items():
        out[c] = P[a]
    chest, hint = out["chest"], P["neck"]
    out["spine"] = 0.5 * (out["hips"] + chest)
    u = unit(hint - chest)  # up the head axis
    v = np.array([-u[1], u[0]])  # towards image right (the character's left)
    L_hint = max(float(np.linalg.norm(hint - chest)), 1.0)
    if mask is not None:
        body = mask & ~hair if hair is not None else mask
        if body.sum() < 0.5 * mask.sum():
            body = mask
        head_top = _ray_exit(mask, hint, u, 4.0 * L_hint)
        L = float(np.dot(head_top - chest, u))
        s = np.linspace(0.0, 1.0, 65)
        centres = chest[None] + (s * L)[:, None] * u[None]
        width = _chord_widths(body, centres, v, reach=max(mask.shape))
        search = (s >= 0.1) & (s <= 0.8)
        k = int(np.argmin(np.where(search, width, np.inf)))
        w_min, w_above, w_below = width[k], width[k:].max(), width[: k + 1].max()
        if w_min > 0 and w_min < 0.7 * min(w_above, w_below):
            narrow = np.nonzero(width <= 1.25 * w_min)[0]
            runs = np.split(narrow, np.nonzero(np.diff(narrow) > 1)[0] + 1)
            run = next(r for r in runs if k in r)
            s_head, s_neck = s[run[-1]], s[run[0]]
            s_neck = max(s_neck, 0.35 * s_head)
        else:
            s_hint = float(np.dot(hint - chest, u)) / max(L, 1.0)
            s_head, s_neck = 0.5 * s_hint, 0.25 * s_hint
        out["head"] = chest + s_head * L * u
        out["neck"] = chest + s_neck * L * u
        centre = 0.5 * (out["head"] + head_top)
        r = 0.5 * float(_chord_widths(body, centre[None], v, reach=max(mask.shape))[0])
    else:
        head_top = hint + 0.7 * L_hint * u
        out["head"] = chest + 0.5 * L_hint * u
        out["neck"] = chest + 0.25 * L_hint * u
        centre = 0.5 * (out["head"] + head_top)
    L_head = float(np.linalg.norm(head_top - out["head"]))
    if mask is None or not 0.15 * L_head < r:
        r = 0.4 * L_head
    r = min(r, 0.6 * L_head)  # heads are about round; wider chords hold pigtails or hair
    out["head_top"] = head_top
    # kids draw eyes at about the head's centre height, the nose a little below, ears at eye level
    eyes = None
    if image is not None and mask is not None:
        eyes = find_eyes(image, body, centre, u, L_head, r)
    if eyes is not None:
        out["right_eye"], out["left_eye"] = eyes
        mid = 0.5 * (eyes[0] + eyes[1])
        d_eyes = float(np.linalg.norm(eyes[1] - eyes[0]))
        out["nose"] = mid - 0.4 * d_eyes * u
        out["right_ear"] = mid + float(np.dot(centre - 0.9 * r * v - mid, v)) * v
        out["left_ear"] = mid + float(np.dot(centre + 0.9 * r * v - mid, v)) * v
    else:
        out["nose"] = centre - 0.1 * L_head * u
        out["right_eye"] = centre - 0.35 * r * v
        out["left_eye"] = centre + 0.35 * r * v
        out["right_ear"] = centre - 0.9 * r * v
        out["left_ear"] = centre + 0.9 * r * v
    for side in ("right", "left"):
        arm = out[f"{side}_arm"]
        anchor = chest + float(np.dot(arm - chest, u)) * u  # the arm's level on the spine axis
        out[f"{side}_shoulder"] = anchor + 0.4 * (arm - anchor)
    if mask is not None:  # derived joints stay on the character
        derived = [n for n in out if n not in AD_TO_CANONICAL.values() and n != "hips"]
        out.update(nearest_inside(mask, {n: out[n] for n in derived}))
    names = [n for n, _ in CANONICAL_JOINTS]
    return {n: np.asarray(out[n], np.float32) for n in names}


def find_eyes(image: np.ndarray, body: np.ndarray, centre: np.ndarray, u: np.ndarray, L_head: float,
              r: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Drawn eyes on the head: two dark blobs (luminance < 110 and 60 below the head's median) of
    similar size, level with each other along the head axis ``u`` (within 0.15 L_head), 0.25..1.4 r
    apart across it, their midpoint within 0.35 r of the axis, each an isolated dot (its 3-px ring at
    most 20% dark) and compact (bounding-box aspect <= 3, fill >= 40%), in the head box (centre +- r across, +- 0.3 L_head along). Returns (right_eye, left_eye) pixel (x, y) (right = image-left when the head is
    upright) or None when no such pair exists."""
    H, W = body.shape
    v = np.array([-u[1], u[0]])
    yy, xx = np.mgrid[0:H, 0:W]
    rel = np.stack([xx - centre[0], yy - centre[1]], axis=-1).astype(np.float32)
    a, b = rel @ v.astype(np.float32), rel @ u.astype(np.float32)
    box = body & (np.abs(a) < r) & (np.abs(b) < 0.3 * L_head)
    if box.sum() < 50:
        return None
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    dark = box & (gray < min(110.0, float(np.median(gray[box])) - 60.0))
    n, lab, stats, cents = cv2.connectedComponentsWithStats(dark.astype(np.uint8), connectivity=8)
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    ok = (area >= max(4.0, 2e-4 * box.sum())) & (area <= 0.06 * box.sum())
    # an eye is an isolated dot: the 3-px ring around it is light (not part of a dark scribble)
    gray_dark = gray < min(110.0, float(np.median(gray[box])) - 60.0)
    for k in np.nonzero(ok)[0]:
        x, y, w, h = stats[k + 1, :4]
        if max(w, h) > 3 * min(w, h) or area[k] < 0.4 * w * h:  # a stroke, not a dot
            ok[k] = False
            continue
        y0, y1, x0, x1 = max(y - 4, 0), min(y + h + 4, H), max(x - 4, 0), min(x + w + 4, W)
        blob = lab[y0:y1, x0:x1] == k + 1
        ring = cv2.dilate(blob.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool) & ~blob
        if gray_dark[y0:y1, x0:x1][ring].mean() > 0.2:
            ok[k] = False
    idx = np.nonzero(ok)[0] + 1
    if len(idx) < 2:
        return None
    P = cents[idx] - centre[None]
    A, B = P @ v, P @ u
    best, best_score = None, np.inf
    for i in range(len(idx)):
        for j in range(i + 1, len(idx)):
            da, db = abs(A[i] - A[j]), abs(B[i] - B[j])
            ratio = max(area[idx[i] - 1], area[idx[j] - 1]) / min(area[idx[i] - 1], area[idx[j] - 1])
            mid_a = 0.5 * (A[i] + A[j])
            if db > 0.15 * L_head or not 0.25 * r <= da <= 1.4 * r or abs(mid_a) > 0.35 * r or ratio > 3:
                continue
            score = db / L_head + abs(mid_a) / r + abs(0.5 * (B[i] + B[j])) / L_head
            if score < best_score:
                best, best_score = (i, j), score
    if best is None:
        return None
    i, j = best if A[best[0]] < A[best[1]] else best[::-1]
    return cents[idx[i]].astype(np.float64), cents[idx[j]].astype(np.float64)


def nearest_inside(mask: np.ndarray, pts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each point (name -> (2,) pixel (x, y)) kept when on ``mask`` (H, W) bool, else moved to its nearest mask pixel."""
    H, W = mask.shape
    fy, fx = np.nonzero(mask)
    out = {}
    for n, p in pts.items():
        j, i = int(np.clip(round(p[0]), 0, W - 1)), int(np.clip(round(p[1]), 0, H - 1))
        if mask[i, j]:
            out[n] = p
        else:
            k = int(np.argmin((fx - p[0]) ** 2 + (fy - p[1]) ** 2))
            out[n] = np.array([fx[k], fy[k]], np.float64)
    return out


def canonical_to_ad(joints: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The 16 AD joints from canonical ones (AD neck = head centre, as AD annotates it)."""
    out = {"root": joints["hips"], "hip": joints["hips"],
           "neck": 0.5 * (np.asarray(joints["head"]) + np.asarray(joints["head_top"]))}
    out.update({a: joints[c] for a, c in AD_TO_CANONICAL.items()})
    return {n: np.asarray(out[n], np.float32) for n in AD_JOINTS}

