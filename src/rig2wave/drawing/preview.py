"""Preview of a prepared drawing: the drawing with its joints and bones | I_nc | masks."""

from __future__ import annotations

import cv2
import numpy as np

from rig2wave.domain import CANONICAL_JOINTS, Drawing

_SIDE_COLORS = {"right": (230, 60, 40), "left": (40, 90, 230), "": (30, 160, 60)}


def _side(name: str) -> str:
    return "right" if name.startswith("right_") else "left" if name.startswith("left_") else ""


def drawing_preview(d: Drawing) -> np.ndarray:
    """(H, 3 W, 3) uint8: the drawing with bones and joints (character's right in red, left in blue),
    the contour-free image I_nc, and the masks (silhouette grey, contour lines black, hair brown,
    SDI front hatched in magenta)."""
    H, W = d.size
    r = max(2, round(min(H, W) / 120))
    a = d.image.copy()
    J = {n: tuple(int(round(float(v))) for v in p) for n, p in d.joints2d.items()}
    for n, parent in CANONICAL_JOINTS:
        if parent and n in J and parent in J:
            cv2.line(a, J[parent], J[n], _SIDE_COLORS[_side(n)], max(1, r // 2), cv2.LINE_AA)
    for n, p in J.items():
        cv2.circle(a, p, r, _SIDE_COLORS[_side(n)], -1, cv2.LINE_AA)
        cv2.circle(a, p, r, (255, 255, 255), 1, cv2.LINE_AA)
    m = np.full((H, W, 3), 255, np.uint8)
    m[d.mask] = (200, 200, 200)
    if d.hair_front is not None:
        m[d.hair_front] = (150, 100, 60)
    if d.sdi_front is not None:
        hatch = ((np.add.outer(np.arange(H), np.arange(W)) // max(2, r)) % 2).astype(bool)
        m[d.sdi_front & hatch] = (220, 40, 200)
    m[d.contour_mask] = (0, 0, 0)
    return np.hstack([a, d.image_nc, m])
