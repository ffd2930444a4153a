"""Contour lines of a drawing: detection, removal (the contour-free image I_nc) and line style.

Detection: a drawn line is a thin stroke darker than what surrounds it. The black-hat transform
(closing minus image, on luminance, with an octagon of radius ``max_width_px``; the width is
estimated from the drawing unless given) measures how much
darker a pixel is than its neighbourhood once strokes thinner than the disk are closed over. Pixels with
black-hat above ``min_darkness`` inside the foreground (plus a band of ``band_px`` around it) are
stroke candidates; thick dark blobs (filled eyes, dark fills) are removed with a morphological
opening of diameter ``max_width_px``: whatever survives the opening is not thin.

Removal: Telea inpainting (``cv2.inpaint``) of the (slightly dilated) line pixels, with the outside of
the silhouette replaced by the nearest fill colour first, so rim colours come from the fills and not
from the paper; outside the silhouette I_nc is white.

Interior lines (:func:`interior_lines`): the detected lines away from the silhouette (faces, pleats,
waistbands), which the drawing-style frames carry on the surface; the outline itself is redrawn from
the geometry.
"""

from __future__ import annotations

import cv2
import numpy as np


def _disk(d: int) -> np.ndarray:
    d = max(1, int(d))
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


_RECT3 = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))
_CROSS3 = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def _octagon(img: np.ndarray, op, r: int) -> np.ndarray:
    """Dilate or erode (``op`` = cv2.dilate / cv2.erode) by an octagon of radius ``r`` px: alternating 3x3
    square and cross steps (a close, separable-speed stand-in for a disk; 100x faster than cv2's
    elliptic kernels at r = 25)."""
    for k in range(int(r)):
        img = op(img, _RECT3 if k % 2 == 0 else _CROSS3)
    return img


def _close(img: np.ndarray, r: int) -> np.ndarray:
    return _octagon(_octagon(img, cv2.dilate, r), cv2.erode, r)


def _open(img: np.ndarray, r: int) -> np.ndarray:
    return _octagon(_octagon(img, cv2.erode, r), cv2.dilate, r)


def luminance(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 -> (H, W) uint8 Rec. 601 luma."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


#: Widest stroke (px) taken for a line when the width is estimated automatically.
MAX_LINE_WIDTH_PX = 25


def max_line_width(shape: tuple[int, ...]) -> int:
    """Widest accepted stroke for an image of ``shape`` (H, W, ...): MAX_LINE_WIDTH_PX per 512 px."""
    return int(round(MAX_LINE_WIDTH_PX * max(1.0, max(shape[0], shape[1]) / 512.0)))


def estimate_line_width(rgb: np.ndarray, mask: np.ndarray, min_darkness: float = 40.0, band_px: int = 2) -> float:
    """Dominant stroke width (px): twice the median distance-to-edge on the medial axis of the thin
    dark strokes found with the widest accepted width, :func:`max_line_width` (on a 512-px copy of
    larger images)."""
    from skimage.morphology import skeletonize

    scale = max(rgb.shape[0], rgb.shape[1]) / 512.0
    if scale > 1.25:  # estimate on a 512-px copy: the width only sets the detector's scale
        size = (max(16, round(rgb.shape[1] / scale)), max(16, round(rgb.shape[0] / scale)))
        small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        small_mask = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
        return scale * estimate_line_width(small, small_mask, min_darkness, band_px)
    cand = _thin_dark(rgb, mask, max_line_width(rgb.shape), min_darkness, band_px)
    axis = skeletonize(cand)
    if axis.sum() < 10:
        return 2.0
    # the median of the local width on the medial axis ignores blobs and junctions
    dt = cv2.distanceTransform(np.pad(cand, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
    return max(2.0 * float(np.median(dt[axis])), 1.0)


def _width(lines: np.ndarray) -> float:
    from skimage.morphology import skeletonize

    if lines.sum() < 10:
        return 2.0
    return max(float(lines.sum()) / max(int(skeletonize(lines).sum()), 1), 1.0)


def _thin_dark(rgb, mask, max_width_px, min_darkness, band_px) -> np.ndarray:
    gray = luminance(rgb)
    blackhat = cv2.subtract(_close(gray, max_width_px), gray)
    cand = (blackhat > min_darkness).astype(np.uint8)
    region = cv2.dilate(mask.astype(np.uint8), _disk(2 * band_px + 1))
    cand &= region
    # thick dark blobs survive an opening wider than any line; drop them (and their rims)
    thick = _open(cand, (max_width_px + 1) // 2)
    if thick.any():
        rim = max_width_px // 2 + 1  # the part of a blob's rim the opening misses is at most this thick
        cand &= 1 - _octagon(thick, cv2.dilate, rim)
    # specks smaller than a square of the line width (corners of dark fills, noise) are not strokes
    n, lab, stats, _ = cv2.connectedComponentsWithStats(cand, connectivity=8)
    small = stats[:, cv2.CC_STAT_AREA] < max_width_px ** 2
    small[0] = False
    if small.any():
        cand[small[lab]] = 0
    return cand.astype(bool)


def detect_contours(rgb: np.ndarray, mask: np.ndarray, max_width_px: int | None = None, min_darkness: float = 40.0,
                    band_px: int = 2, color_tol: float | None = 80.0) -> np.ndarray:
    """Drawn contour-line pixels: (H, W, 3) uint8 RGB on white, (H, W) bool foreground -> (H, W) bool.

    ``max_width_px``: widest stroke taken for a line; None estimates it as 1.5 times the dominant stroke
    width plus 2 (:func:`estimate_line_width`), clipped to [5, :func:`max_line_width`].

    ``color_tol``: strokes (8-connected pieces) whose median colour lies farther than this (RGB
    distance) from the dominant line colour are details drawn in another colour (a red mouth) and are
    kept in the drawing; None removes every thin dark stroke.
    """
    if max_width_px is None:
        w = estimate_line_width(rgb, mask, min_darkness, band_px)
        max_width_px = int(np.clip(round(1.5 * w) + 2, 5, max_line_width(rgb.shape)))
    cand = _thin_dark(rgb, mask, max_width_px, min_darkness, band_px).astype(np.uint8)
    if color_tol is not None and cand.any():
        n, lab = cv2.connectedComponents(cand, connectivity=8)
        line_color, _ = line_style(rgb, cand.astype(bool), width=False)
        dist = np.linalg.norm(rgb.astype(np.float32) - line_color.astype(np.float32), axis=2)
        # median colour distance per stroke, vectorised with a sort by label
        idx = np.nonzero(lab.ravel())[0]
        lab_v, dist_v = lab.ravel()[idx], dist.ravel()[idx]
        order = np.lexsort((dist_v, lab_v))
        lab_v, dist_v = lab_v[order], dist_v[order]
        start = np.searchsorted(lab_v, np.arange(1, n))
        count = np.diff(np.append(start, len(lab_v)))
        median = dist_v[start + count // 2]
        keep = np.zeros(n, np.uint8)
        keep[1:] = median <= color_tol
        cand = keep[lab]
    return cand.astype(bool)


def remove_contours(rgb: np.ndarray, mask: np.ndarray, contour: np.ndarray, radius_px: int = 3,
                    dilate_px: int = 1) -> np.ndarray:
    """Contour-free image I_nc: (H, W, 3) uint8, white outside ``mask``.

    contour: (H, W) bool line pixels, dilated by ``dilate_px`` (to take the strokes' soft edges), then
    filled by Telea inpainting of radius ``radius_px``. Outside the silhouette the source image holds
    the colour of the nearest kept fill pixel instead of paper, so no paper colour bleeds into the rim.
    """
    mask = mask.astype(bool)
    hole = contour.astype(np.uint8)
    if dilate_px > 0:
        hole = cv2.dilate(hole, _disk(2 * dilate_px + 1))
    hole = hole.astype(bool) & mask
    known = mask & ~hole
    if not hole.any() or not known.any():
        out = rgb.copy()
    else:
        # nearest kept pixel of every pixel (a Voronoi fill) for the outside of the silhouette
        _, lab = cv2.distanceTransformWithLabels((~known).astype(np.uint8), cv2.DIST_L2, 5,
                                                 labelType=cv2.DIST_LABEL_PIXEL)
        ky, kx = np.nonzero(known)
        lut = np.zeros((int(lab.max()) + 1, 3), np.uint8)
        lut[lab[ky, kx]] = rgb[ky, kx]
        src = rgb.copy()
        src[~mask] = lut[lab[~mask]]
        bgr = cv2.cvtColor(src, cv2.COLOR_RGB2BGR)
        out = cv2.cvtColor(cv2.inpaint(bgr, hole.astype(np.uint8), radius_px, cv2.INPAINT_TELEA), cv2.COLOR_BGR2RGB)
    out[~mask] = 255
    return out


def line_style(rgb: np.ndarray, contour: np.ndarray, width: bool = True) -> tuple[np.ndarray, float]:
    """Measured line colour (3,) uint8 (median colour of the darker half of the line pixels) and line
    width in px (2 * median distance-transform value on the lines' medial axis - 1; skipped, 2.0,
    when ``width`` is False)."""
    if contour.sum() < 10:
        return np.zeros(3, np.uint8), 2.0
    px = rgb[contour]
    lum = px.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    dark = px[lum <= np.median(lum)]
    color = np.median(dark, axis=0).round().astype(np.uint8)
    if not width:
        return color, 2.0
    return color, _width(contour)


#: Contour pixels nearer than this many line widths to the drawing's silhouette are its outline,
#: which the geometric silhouette line replaces; the rest are interior lines.
OUTLINE_BAND_WIDTHS = 1.5


def interior_lines(drawing) -> np.ndarray:
    """(H, W) float32 in {0, 1}: the drawing's contour pixels (``contour_mask``) farther than
    OUTLINE_BAND_WIDTHS line widths inside the silhouette of ``drawing.mask`` (the outline is left
    to the geometric silhouette line), in the drawing's framing."""
    mask = np.asarray(drawing.mask, bool)
    inside = cv2.distanceTransform(np.pad(mask, 1).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    band = OUTLINE_BAND_WIDTHS * max(float(drawing.line_width_px), 1.0)
    return (np.asarray(drawing.contour_mask, bool) & (inside > band)).astype(np.float32)
