"""Image primitives shared by the drawing and reconstruction stages, with results that do not depend on the machine."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

#: Largest distance (px) below which cv2's float32 result is snapped to the exact value: its squared error stays
#: well under 0.5 there (a few float32 ulps of d, times 2d), so rounding d^2 to an integer is exact.
SNAP_MAX_PX = 512.0


def precise_distance(mask: np.ndarray) -> np.ndarray:
    """(H, W) uint8 -> (H, W) float32: exact Euclidean distance in px of every non-zero pixel to the nearest zero one.

    cv2's ``DIST_MASK_PRECISE`` transform is exact up to float32 rounding, but that rounding changes with the number
    of OpenCV threads and even with the buffers' memory alignment (two calls on one thread can differ in the last
    bit), so a character built from one drawing would depend on the machine and the process. The squared distance
    of an exact Euclidean transform is an integer: snapping ``d**2`` to it gives the same bits every time; beyond
    SNAP_MAX_PX, where float32 cannot carry that, scipy's exact transform is used instead.
    """
    m = np.ascontiguousarray(mask, np.uint8)
    d = cv2.distanceTransform(m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if d.size and float(d.max()) > SNAP_MAX_PX:
        return ndimage.distance_transform_edt(m).astype(np.float32)
    return np.sqrt(np.rint(np.square(d, dtype=np.float64))).astype(np.float32)
