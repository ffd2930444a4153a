"""Automatic joints of a side-view four-legged animal, in AnimatedDrawings' quadruped naming.

From the silhouette only (row and column runs, vectorised per row):

* feet: the four runs of the row 4% of the height above the lowest row (:func:`silhouette_plan`);
* each leg is followed upwards (the run holding its last centre) until it merges with the body (the run
  grows beyond LEG_MERGE x the foot's width or holds a neighbour's centre): that row is its hip, the knee
  halfway between hip and foot, on the leg's centre line;
* the two legs on the side of the highest point (the head) are the front legs, the other two the hind
  legs (in each pair the image-left one is called 'right'); root and torso sit at the middle of the body's
  column above the hind and front hips; the AD 'neck' (the head's centre) is the centroid of the top
  quarter of the silhouette in front of the torso.

The result goes through the same renaming and canonical derivation as a char_cfg.yaml
(:func:`rig2wave.drawing.char_cfg.layout_joints`).
"""

from __future__ import annotations

import numpy as np

from rig2wave.errors import InputError

#: a leg ends (meets the body) where its run grows beyond this multiple of the foot's width
LEG_MERGE = 2.2


def _runs(row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.diff(np.concatenate([[0], row.astype(np.int8), [0]]))
    return np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]  # [start, end)


def quadruped_ad_joints(mask: np.ndarray, what: str = "drawing") -> tuple[dict[str, np.ndarray], dict[str, str | None]]:
    """AD-named joints (name -> (2,) float64 pixel (x, y)) and parents of a side-view quadruped silhouette
    (H, W) bool. Raises InputError (offering --joints) when it does not stand on exactly four feet."""
    ys, xs = np.nonzero(mask)
    y0, y1 = int(ys.min()), int(ys.max())
    h = y1 - y0 + 1
    y_probe = int(y1 - 0.04 * h)
    s, e = _runs(mask[y_probe])
    wide = (e - s) >= max(1.0, 0.01 * (xs.max() - xs.min() + 1))
    s, e = s[wide], e[wide]
    fix = ("give its joints with --joints char_cfg.yaml (root at the hips, torso at the shoulders, neck at the "
           "head's centre, legs right_hip_f/right_knee_f/right_foot_f and right_hip_b/..., the same for left)")
    if len(s) != 4:
        raise InputError(f"{what}: automatic joints of a four-legged animal need four separate feet on the "
                         f"ground, found {len(s)}; {fix}")
    legs = []
    centres = (s + e - 1) / 2.0
    for k in range(4):
        c, w0, y_hip = centres[k], float(e[k] - s[k]), y0
        xs_line = [(y_probe, c)]
        for y in range(y_probe - 1, y0 - 1, -1):
            rs, re_ = _runs(mask[y])
            hit = np.nonzero((rs <= c) & (re_ > c))[0]
            if not len(hit):
                y_hip = y + 1
                break
            a, b = rs[hit[0]], re_[hit[0]]
            others = [centres[j] for j in range(4) if j != k]
            if b - a > LEG_MERGE * w0 or any(a <= o < b for o in others):
                y_hip = y + 1
                break
            c = (a + b - 1) / 2.0
            xs_line.append((y, c))
        line = dict(xs_line)
        y_knee = int(round(0.5 * (y_hip + y1)))
        legs.append({"foot": np.array([centres[k], y1 - 0.02 * h]),
                     "knee": np.array([line.get(y_knee, centres[k]), float(y_knee)]),
                     "hip": np.array([line.get(y_hip, c), float(y_hip)])})
    x_top = float(xs[ys == y0].mean())
    facing = 1.0 if x_top > 0.5 * (xs.min() + xs.max()) else -1.0  # the head is on the front side
    pairs = [legs[:2], legs[2:]]
    front, hind = (pairs[1], pairs[0]) if facing > 0 else (pairs[0], pairs[1])

    def body_mid(x: float, y_hip: float) -> np.ndarray:
        col = np.nonzero(mask[:, int(round(x))])[0]
        top = float(col[col <= y_hip].min()) if (col <= y_hip).any() else y_hip
        return np.array([x, 0.5 * (top + y_hip)])

    root = body_mid(np.mean([lg["hip"][0] for lg in hind]), min(lg["hip"][1] for lg in hind))
    torso = body_mid(np.mean([lg["hip"][0] for lg in front]), min(lg["hip"][1] for lg in front))
    ahead = mask & ((np.arange(mask.shape[1])[None, :] - torso[0]) * facing > 0)
    ahead &= np.arange(mask.shape[0])[:, None] < y0 + 0.25 * h
    hy, hx = np.nonzero(ahead)
    neck = np.array([hx.mean(), hy.mean()]) if len(hy) else np.array([x_top, y0 + 0.1 * h])
    J: dict[str, np.ndarray] = {"root": root, "hip": root.copy(), "torso": torso, "neck": neck}
    P: dict[str, str | None] = {"root": None, "hip": "root", "torso": "hip", "neck": "torso"}
    for tag, pair in (("f", front), ("b", hind)):
        for side, lg in zip(("right", "left"), sorted(pair, key=lambda lg: lg["foot"][0])):
            for part, parent in (("hip", "root"), ("knee", f"{side}_hip_{tag}"), ("foot", f"{side}_knee_{tag}")):
                J[f"{side}_{part}_{tag}"] = lg[part]
                P[f"{side}_{part}_{tag}"] = parent
    return J, P
