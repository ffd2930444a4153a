"""Foreground of a drawing: from its alpha channel, a given mask, or segmentation of paper.

Segmentation of a drawing photographed or scanned on paper (uneven, non-white backgrounds):

1. Background model B(x, y): a quadratic colour ramp per channel fitted robustly, starting from a
   border strip and re-fitted on the pixels it explains (lighting gradients, tinted paper).
2. Ink: pixels whose colour distance to B exceeds ``max(k_sigma * sigma, min_contrast)``, where
   sigma is the robust spread of the background residuals; a small closing joins broken strokes.
3. Flood fill from the image border through non-ink pixels: whatever the fill reaches is paper.
   Regions enclosed by strokes (a line drawing's body) become foreground, while gaps between an arm
   and the torso that open to the border stay background (no convex or morphological hull). Of what only
   the closing encloses, thin slivers (between a raised stick arm and the head) go back to the paper;
   interiors behind a broken stroke stay.
4. A halo of faint ink around the strong strokes (JPEG ringing, chroma bleeding) is dropped where it is
   a thin band more than SOFT_EDGE_PX beyond them (see :func:`segment_paper`).
5. Keep the largest component and grow it by ``grow_px`` to include the soft outer edge of the strokes
   (as AnimatedDrawings' annotation masks do).

The closing and growing radii are meant for a drawing of 384 px or more and shrink with smaller ones (:func:`scaled_px`).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from rig2wave.errors import InputError

#: A mask covering more than this fraction of the image is refused as "all foreground".
MAX_FOREGROUND_FRACTION = 0.98
#: A mask with fewer pixels than this is refused as empty.
MIN_FOREGROUND_PIXELS = 64


def _quadratic_basis(h: int, w: int) -> np.ndarray:
    """(h, w, 6) basis [1, x, y, x^2, xy, y^2] on pixel centres, coordinates in [-0.5, 0.5]."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    x = (x + 0.5) / w - 0.5
    y = (y + 0.5) / h - 0.5
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)


def _ramp_rows(coef: np.ndarray, H: int, W: int, r0: int, r1: int) -> np.ndarray:
    """Rows r0:r1 of the ramp B = basis @ coef: (r1 - r0, W, 3) float32, evaluated separably (no
    (H, W, 6) basis: 3.2 GB at 8192x8192)."""
    c = coef.astype(np.float32)  # (6, 3): [1, x, y, x^2, xy, y^2]
    x = ((np.arange(W, dtype=np.float32) + 0.5) / W - 0.5)[None, :, None]
    y = ((np.arange(r0, r1, dtype=np.float32) + 0.5) / H - 0.5)[:, None, None]
    return (c[0] + c[2] * y + c[5] * y * y) + x * (c[1] + c[4] * y) + c[3] * x * x


def background_model(rgb: np.ndarray, iters: int = 4, step: int = 4) -> tuple[np.ndarray, float]:
    """Robust quadratic colour ramp of the paper.

    rgb: (H, W, 3) uint8. Returns B: (H, W, 3) float32 and sigma: the robust standard deviation
    (colour distance, 0..441) of the pixels taken as paper. The fit runs on a ``step``-times
    downsampled image.
    """
    coef, sigma = _background_fit(rgb, iters, step)
    H, W = rgb.shape[:2]
    return _ramp_rows(coef, H, W, 0, H), sigma


#: The background fit starts from the border strip's pixels within BORDER_START_K robust deviations (at least
#: BORDER_START_MIN, RGB distance) of the strip's median colour (see _background_fit).
BORDER_START_K, BORDER_START_MIN = 4.0, 24.0


def _background_fit(rgb: np.ndarray, iters: int = 4, step: int = 4) -> tuple[np.ndarray, float]:
    """(6, 3) float64 coefficients of the ramp on the quadratic basis, and sigma (background_model)."""
    H, W = rgb.shape[:2]
    step = max(step, -(-max(H, W) // 1024))  # a smooth ramp: at most 1024 pixels a side are fitted
    small = cv2.resize(rgb, (max(W // step, 8), max(H // step, 8)), interpolation=cv2.INTER_AREA)
    h, w = small.shape[:2]
    A = _quadratic_basis(h, w).reshape(-1, 6)
    X = small.reshape(-1, 3).astype(np.float64)
    b = max(2, min(h, w) // 20)
    sel = np.zeros((h, w), bool)
    sel[:b], sel[-b:], sel[:, :b], sel[:, -b:] = True, True, True, True
    sel = sel.ravel()
    # the border strip is mostly paper, but a character touching the page's edge puts its colours in it: start
    # from the strip's pixels near its median colour (within BORDER_START_K robust deviations, at least
    # BORDER_START_MIN), or the first fit bends through the character and sigma takes in everything
    dev = np.linalg.norm(X - np.median(X[sel], axis=0), axis=1)
    sel &= dev <= max(BORDER_START_K * 1.4826 * float(np.median(dev[sel])), BORDER_START_MIN)
    sigma = 1.0
    for _ in range(iters):
        As = A[sel]  # normal equations of the 6-term least-squares fit
        coef = np.linalg.solve(As.T @ As + 1e-9 * np.eye(6), As.T @ X[sel])
        r = np.linalg.norm(X - A @ coef, axis=1)
        sigma = float(1.4826 * np.median(r[sel]) + 1e-3)
        sel = r < max(3.0 * sigma, 6.0)
    return coef, sigma


def _flood(ink: np.ndarray) -> np.ndarray:
    """(H, W) bool: the ink (uint8 0/1) and everything the paper around it cannot reach (flood fill from the
    border through non-ink)."""
    paper = np.pad(ink == 0, 1, constant_values=True).astype(np.uint8)  # a paper ring: the border is one region
    _, lab = cv2.connectedComponents(paper, connectivity=4)
    return lab[1:-1, 1:-1] != lab[0, 0]


def _enclosed(ink: np.ndarray, close_px: int) -> np.ndarray:
    """(H, W) bool: :func:`_flood` of the ink (uint8 0/1) closed by ``close_px`` (broken strokes joined), but
    of what only the closing encloses, just the parts thicker than ``2 close_px + 3``: the interior behind a
    broken stroke stays, a sliver between two strokes the closing bridged (a raised arm beside the head)
    goes back to the paper."""
    if close_px <= 0:
        return _flood(ink)
    open_fg = _flood(ink)
    closed = _flood(cv2.morphologyEx(ink, cv2.MORPH_CLOSE, _disk(close_px)))
    only = (closed & ~open_fg).astype(np.uint8)
    if not only.any():
        return closed
    kept = cv2.morphologyEx(only, cv2.MORPH_OPEN, _disk(close_px + 1))
    # with the joins of the broken strokes around a kept interior (thin, but next to it)
    return open_fg | (only.astype(bool) & cv2.dilate(kept, _disk(close_px + 1)).astype(bool))


def segment_paper(rgb: np.ndarray, k_sigma: float = 4.0, min_contrast: float = 12.0,
                  close_px: int = 3, grow_px: int = 2, fringe_px: int = 3) -> np.ndarray:
    """Foreground of a drawing on paper: (H, W, 3) uint8 -> (H, W) bool (see the module doc).

    Faint ink outside the strong strokes (JPEG ringing and chroma bleeding, a few px around every line) is
    kept only where it is thicker than ``2 fringe_px + 1``: the foreground of the faint threshold minus that
    of the strong one (half the drawing's 90th-percentile contrast) is opened by a disk of ``fringe_px``.
    A drawing with hard edges has no such band and is segmented exactly as with the faint threshold alone;
    ``fringe_px`` 0 keeps every band."""
    coef, sigma = _background_fit(rgb)
    H, W = rgb.shape[:2]
    close_px, grow_px = scaled_px(close_px, H, W, 1), scaled_px(grow_px, H, W, 0)
    fringe_px = scaled_px(fringe_px, H, W, 1)
    thr = float(max(k_sigma * sigma, min_contrast))
    dist = np.empty((H, W), np.uint8)  # colour distance to the paper, clipped to 255
    rows = max(1, (1 << 22) // max(W, 1))  # ~4 M pixels per chunk: memory bounded at any image size
    for r0 in range(0, H, rows):
        r1 = min(H, r0 + rows)
        d = rgb[r0:r1].astype(np.float32) - _ramp_rows(coef, H, W, r0, r1)
        dist[r0:r1] = np.minimum(np.sqrt(np.einsum("ijc,ijc->ij", d, d)), 255.0)
    ink = dist > thr
    fg = _enclosed(ink.astype(np.uint8), close_px)
    if ink.any():
        strong = max(thr, 0.5 * float(np.percentile(dist[ink], 90)))
        if strong > thr:
            core = _enclosed((dist > strong).astype(np.uint8), close_px)
            fringe = (fg & ~core).astype(np.uint8)
            if fringe.any():  # the strokes' own soft edge (SOFT_EDGE_PX) stays, wider thin bands go
                near = cv2.dilate(core.astype(np.uint8), _disk(SOFT_EDGE_PX)).astype(bool)
                fg = core | (fg & near) | cv2.morphologyEx(fringe, cv2.MORPH_OPEN, _disk(fringe_px)).astype(bool)
    fg = largest_component(fg)
    if grow_px > 0 and fg.any():
        fg = cv2.dilate(fg.astype(np.uint8), _disk(grow_px)).astype(bool)
    return fg


#: Drawing size (longest side, px) the pixel parameters of the segmentation are meant for; smaller drawings
#: scale them down (a 3-px closing merges a 128-px drawing's arm with its body).
REFERENCE_SIDE_PX = 384


#: Faint ink this close (px) to the strong strokes is their own soft edge (pencil, antialiasing) and stays;
#: beyond it, thin bands of faint ink are a halo (JPEG ringing, chroma bleeding), see segment_paper.
SOFT_EDGE_PX = 1


def scaled_px(px: int, H: int, W: int, least: int) -> int:
    """A pixel radius meant for a REFERENCE_SIDE_PX drawing, for an (H, W) one: scaled down (never up) with
    its longest side, at least ``least`` when ``px`` > 0 (0 stays 0)."""
    if px <= 0:
        return 0
    return max(least, int(px * min(1.0, max(H, W) / REFERENCE_SIDE_PX)))


def _disk(r: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def separate_figures(mask: np.ndarray, min_share: float = 0.25) -> list[int]:
    """Pixel areas of the 8-connected components of a (H, W) bool mask that hold at least ``min_share``
    of the largest one's area, largest first: more than one means the mask holds several figures."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    areas = sorted((int(a) for a in stats[1:, cv2.CC_STAT_AREA]), reverse=True)
    return [a for a in areas if a >= min_share * areas[0]] if areas else []


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a (H, W) bool mask (the mask itself if empty)."""
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask.astype(bool)
    return lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def composite_on_white(img: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(H, W), (H, W, 3) or (H, W, 4) uint8 -> ((H, W, 3) uint8 RGB on white, alpha (H, W) uint8 or
    None when the image has no informative alpha channel: absent or constant)."""
    if img.ndim == 2:
        return np.repeat(img[..., None], 3, axis=2), None
    rgb = img[..., :3]
    if img.shape[2] < 4:
        return rgb.copy(), None
    a = img[..., 3]
    if a.min() == a.max():
        return rgb.copy(), None
    af = a[..., None].astype(np.float32) / 255.0
    out = np.round(rgb.astype(np.float32) * af + 255.0 * (1.0 - af)).astype(np.uint8)
    return out, a


#: An alpha channel is a page (not a cut-out of the character) when this share of the opaque region's rim is
#: one light colour (see canvas_colour).
CANVAS_RIM_SHARE = 0.8


def canvas_colour(rgb: np.ndarray, opaque: np.ndarray) -> np.ndarray | None:
    """The paper colour (3,) uint8 when an alpha channel's opaque region (H, W) bool is a page rather than the
    character cut out: its rim (within 2 px of a transparent pixel or the image border) is mostly
    (CANVAS_RIM_SHARE) one light colour (an opaque white page with a transparent margin, or a drawing saved
    with an alpha channel that is opaque nearly everywhere); None for a cut-out, whose rim is its outline
    and colours."""
    if not opaque.any():
        return None
    inner = cv2.erode(np.pad(opaque, 1).astype(np.uint8), _disk(2))[1:-1, 1:-1].astype(bool)
    rim = rgb[opaque & ~inner].astype(np.float32)
    med = np.median(rim, axis=0)
    share = float(np.mean(np.linalg.norm(rim - med, axis=1) < 24.0))
    light = float(med @ np.array([0.299, 0.587, 0.114])) > 150.0
    return np.round(med).astype(np.uint8) if share >= CANVAS_RIM_SHARE and light else None


def check_mask(mask: np.ndarray, shape: tuple[int, int], what: str, path: str | Path | None,
               image_path: str | Path | None = None, allow_full: bool = False) -> np.ndarray:
    """Validate a (H, W) bool mask: size equal to ``shape`` (H, W), not empty, not everything.

    Raises InputError naming the file, the value and the fix.
    """
    src = f"{what} '{path}'" if path else what
    if mask.shape != tuple(shape):
        raise InputError(
            f"{src} is {mask.shape[1]}x{mask.shape[0]} pixels but the drawing"
            f"{f' {image_path!s}' if image_path else ''} is {shape[1]}x{shape[0]}; "
            f"give a mask of the same size as the drawing")
    n = int(mask.sum())
    if n < MIN_FOREGROUND_PIXELS:
        if path:
            hint = "white (255) must mark the region, black (0) the rest"
        elif "alpha" in what:
            hint = "the character must be opaque (alpha 255) on a transparent background"
        else:
            hint = "nothing in the drawing stands out from the paper (is it blank, or drawn very faintly?)"
        raise InputError(f"{src} is empty ({n} pixels selected); {hint}")
    if not allow_full and n > MAX_FOREGROUND_FRACTION * mask.size:
        raise InputError(f"{src} selects {100.0 * n / mask.size:.1f}% of the image, i.e. everything; "
                         f"white (255) must mark only the character, black (0) the background "
                         f"(is the mask inverted?)")
    return mask
