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

from rig2wave.imaging import precise_distance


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


#: Below this luminance step (0..255) between a stroke's surroundings and the line colour a pixel's coverage
#: is not measurable; such pixels count as covered when they are line pixels, else not (see stroke_width).
MIN_STROKE_CONTRAST = 20.0
#: The soft edge of a stroke beside its line pixels reaches this fraction of its binary width (at least 1 px;
#: strokes scaled up from a smaller drawing have wide soft edges).
STROKE_EDGE = 0.25


def _axis_length(axis: np.ndarray) -> float:
    """Length (px) of a one-pixel-thin medial axis (H, W) bool: Kulpa's estimate 0.948 n_e + 1.343 n_o over its
    n_e row/column steps and n_o diagonal steps (a diagonal pair joined through a shared 4-neighbour on the
    axis is a corner of two row/column steps, not a step of its own); unbiased over directions, 1-2 %."""
    a = np.pad(np.asarray(axis, bool), 1)
    c, r, d = a[1:-1, 1:-1], a[1:-1, 2:], a[2:, 1:-1]  # the pixel, its right and lower neighbours
    n_e = int((c & r).sum() + (c & d).sum())
    dr, dl = a[2:, 2:], a[2:, :-2]  # lower-right and lower-left neighbours
    n_o = int((c & dr & ~r & ~d).sum() + (c & dl & ~a[1:-1, :-2] & ~d).sum())
    return 0.948 * n_e + 1.343 * n_o


def stroke_width(rgb: np.ndarray, lines: np.ndarray, line_rgb: np.ndarray) -> float:
    """Sub-pixel stroke width (px): the strokes' integrated coverage across them divided by their length.

    rgb: (H, W, 3) uint8 drawing; lines: (H, W) bool line pixels; line_rgb: (3,) the line colour. Each pixel's
    coverage alpha = (B - Y) / (B - Y_line) clipped to [0, 1], where Y is its luminance, Y_line the line
    colour's and B the stroke's surroundings: on line pixels the luminance closed by the binary width + 1 px
    (as the detector's black-hat does, so a fill beside the stroke, light or dark, is its own background), on
    the ring beside them the lightest of the 3x3 neighbours. Summed
    over the line pixels and a ring around them (the anti-aliased edge: STROKE_EDGE x the binary width, at least
    1 px), divided by the length of
    their medial axis (:func:`_axis_length`). Where B - Y_line < MIN_STROKE_CONTRAST a line pixel counts 1,
    another 0. Exact for solid strokes on a flat fill; an 0.75-px anti-aliased stroke measures ~0.75, where
    the pixel count (line pixels per medial-axis pixel) gives 2-3. 2.0 for fewer than 10 line pixels.
    """
    from skimage.morphology import skeletonize

    lines = np.asarray(lines, bool)
    n = int(lines.sum())
    if n < 10:
        return 2.0
    ys, xs = np.nonzero(lines)
    axis = skeletonize(lines[ys.min():ys.max() + 1, xs.min():xs.max() + 1])
    w_bin = max(n / max(int(axis.sum()), 1), 1.0)  # binary width: line pixels per medial-axis pixel
    r, ring = int(np.ceil(w_bin)) + 1, max(1, int(round(STROKE_EDGE * w_bin)))
    pad = 2 * r + 2
    y0, y1 = max(0, ys.min() - pad), min(lines.shape[0], ys.max() + pad + 1)
    x0, x1 = max(0, xs.min() - pad), min(lines.shape[1], xs.max() + pad + 1)
    box, gray = lines[y0:y1, x0:x1], luminance(np.ascontiguousarray(rgb[y0:y1, x0:x1, :3]))
    Y = gray.astype(np.float32)
    # the surroundings: closed over the stroke on the line pixels, the lightest 3x3 neighbour on the ring
    # beside them (a closing lets a fill one side of the stroke darken the other side's edge)
    B = np.where(box, _close(gray, r), cv2.dilate(gray, _RECT3)).astype(np.float32)
    y_line = float(np.asarray(line_rgb, np.float32)[:3] @ np.array([0.299, 0.587, 0.114], np.float32))
    step = B - y_line
    alpha = np.where(step >= MIN_STROKE_CONTRAST, np.clip((B - Y) / np.maximum(step, 1e-3), 0.0, 1.0),
                     box.astype(np.float32))
    near = _octagon(box.astype(np.uint8), cv2.dilate, ring).astype(bool)
    length = _axis_length(axis)
    return max(float(alpha[near].sum()) / max(length, 1.0), 0.25)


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


#: A drawing whose longest side is below this (px) has its line style measured on a copy scaled up to it
#: (see line_style): its strokes are thinner than the detector's smallest scale. One larger than 1.25 x
#: MEASURE_LARGE_PX has its width measured on a copy scaled down to it (area averaging keeps each stroke's
#: integrated darkness; wide strokes' junctions and skeleton spurs lengthen the medial axis: 10.2 px for the
#: 11.2 px strokes of a 2000-px drawing measured at full size).
MEASURE_SIDE_PX = 384
MEASURE_LARGE_PX = 512


def line_style(rgb: np.ndarray, contour: np.ndarray, width: bool = True,
               mask: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Measured line colour (3,) uint8 (median colour of the darker half of the line pixels) and line
    width in px, sub-pixel (:func:`stroke_width` against that colour; skipped, 2.0, when ``width`` is False).

    mask: the (H, W) bool foreground. When given, a drawing larger than 1.25 x MEASURE_LARGE_PX has its width
    measured on the strokes :func:`detect_contours` finds on a copy scaled down to it (area averaging), the
    width scaled back; one whose longest side is below MEASURE_SIDE_PX has colour and width measured on a copy
    scaled up (bilinear) to MEASURE_SIDE_PX, against the ink: the median of the darkest INK_SHARE of the line
    pixels (a stroke thinner than a pixel never shows its own colour, the darker half is a mix with the fills;
    at 512 px and more the darkest pixels are grain, JPEG or resampling overshoot instead). At 128 px a 0.75-px
    outline is fainter than the detector's threshold and thin fills (hair beside the body) pass for lines:
    2.53 px measured before, 0.86 now."""
    side = max(rgb.shape[0], rgb.shape[1])
    small, large = side < MEASURE_SIDE_PX, side > 1.25 * MEASURE_LARGE_PX
    if width and mask is not None and (small or large):
        f = (MEASURE_SIDE_PX if small else MEASURE_LARGE_PX) / side
        size = (max(1, round(rgb.shape[1] * f)), max(1, round(rgb.shape[0] * f)))
        copy = cv2.resize(np.ascontiguousarray(rgb[..., :3]), size,
                          interpolation=cv2.INTER_LINEAR if small else cv2.INTER_AREA)
        copy_mask = cv2.resize(np.asarray(mask, np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
        color, w = _line_style(copy, detect_contours(copy, copy_mask), True, INK_SHARE if small else 0.5)
        if large:  # the colour from the drawing itself (a downscaled copy's is the same but for rounding)
            color = _line_style(rgb, contour, False, 0.5)[0]
        return color, w * rgb.shape[1] / size[0]
    return _line_style(rgb, contour, width, 0.5)


#: The ink's colour of a drawing smaller than MEASURE_SIDE_PX (see line_style): the median of this darkest share
#: of its line pixels.
INK_SHARE = 0.1


def _line_style(rgb: np.ndarray, contour: np.ndarray, width: bool, share: float) -> tuple[np.ndarray, float]:
    """line_style's colour (the median of the darkest ``share`` of the line pixels) and width against it."""
    if contour.sum() < 10:
        return np.zeros(3, np.uint8), 2.0
    px = rgb[contour]
    lum = px.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    color = np.median(px[lum <= np.quantile(lum, share)], axis=0).round().astype(np.uint8)
    if not width:
        return color, 2.0
    return color, stroke_width(rgb, contour, color)


#: Contour pixels nearer than this many line widths to the drawing's silhouette are its outline,
#: which the geometric silhouette line replaces; the rest are interior lines.
OUTLINE_BAND_WIDTHS = 1.5


def interior_lines(drawing) -> np.ndarray:
    """(H, W) float32 in {0, 1}: the drawing's contour pixels (``contour_mask``) farther than
    OUTLINE_BAND_WIDTHS line widths inside the silhouette of ``drawing.mask`` (the outline is left
    to the geometric silhouette line), in the drawing's framing."""
    mask = np.asarray(drawing.mask, bool)
    inside = precise_distance(np.pad(mask, 1).astype(np.uint8))[1:-1, 1:-1]
    band = OUTLINE_BAND_WIDTHS * max(float(drawing.line_width_px), 1.0)
    return (np.asarray(drawing.contour_mask, bool) & (inside > band)).astype(np.float32)
