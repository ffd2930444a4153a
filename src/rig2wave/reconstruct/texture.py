"""Front/back textures and SDI back-projection (image-space heuristics, documented)."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from rig2wave.domain import Framing
from rig2wave.reconstruct.fields import disk

#: Face features to wipe from the back texture: pixels at least this much darker (0..255
#: luminance) than their local median, inside the head region.
_DARK_FEATURE_DELTA = 40.0


def pad_texture(image: np.ndarray, mask: np.ndarray, pad_px: int) -> np.ndarray:
    """(H, W, 3) uint8 copy of ``image`` whose pixels within ``pad_px`` outside ``mask`` take
    the colour of the nearest foreground pixel (so bilinear lookups at the rim never blend
    in the background). Foreground pixels are unchanged."""
    out = np.array(image[..., :3], np.uint8, copy=True)
    if pad_px <= 0 or not mask.any():
        return out
    dist, (iy, ix) = ndimage.distance_transform_edt(~mask, return_indices=True)
    band = (dist > 0) & (dist <= pad_px)
    out[band] = out[iy[band], ix[band]]
    return out


def head_region(mask: np.ndarray, joints2d: dict[str, np.ndarray]) -> np.ndarray:
    """(H, W) bool region whose face details are removed on the back of a hairless drawing:
    a disc around the head joints (head..head_top) when they exist, else the top sixth of
    the silhouette."""
    region = np.zeros(mask.shape, np.uint8)
    if "head" in joints2d and "head_top" in joints2d:
        top = np.asarray(joints2d["head_top"], float)
        base = np.asarray(joints2d["head"], float)
        c = 0.5 * (top + base)
        r = 0.6 * float(np.linalg.norm(top - base))
        cv2.circle(region, (int(round(c[0])), int(round(c[1]))), max(int(round(r)), 1), 1, thickness=-1)
        return (region > 0) & mask
    ys = np.nonzero(mask.any(axis=1))[0]
    y_cut = ys.min() + (ys.max() - ys.min() + 1) / 6.0
    rows = np.arange(mask.shape[0])[:, None] < y_cut
    return rows & mask


#: Hair pixels farther than this (RGB, 0..255) from the hair's median colour are not used as fill
#: sources (pixels the contour removal mistook for lines and inpainted in the skin's colour).
_HAIR_COLOUR_TOL = 60.0
#: The back of the head covered by hair ends this far (fraction of head height from the top) down
#: the head ellipse: the nape below it stays the body's colour.
_NAPE = 0.85


def back_of_head(shape: tuple[int, int], joints2d: dict[str, np.ndarray], hair_front: np.ndarray,
                 mask: np.ndarray) -> np.ndarray:
    """(H, W) bool: the head seen from behind, which any head of hair covers (short hair, buns and
    ponytails included): the head ellipse of :func:`rig2wave.reconstruct.hlm.head_ellipse` above the
    nape (``_NAPE`` of its height), inside ``mask``; empty when the head cannot be placed."""
    from rig2wave.reconstruct.hlm import head_ellipse

    ell = head_ellipse(shape, joints2d, hair_front, mask & ~hair_front)
    if ell is None:
        return np.zeros(shape, bool)
    rows = np.nonzero(ell.any(axis=1))[0]
    nape = rows.min() + _NAPE * (rows.max() - rows.min() + 1)
    return ell & (np.arange(shape[0])[:, None] <= nape) & mask


def hair_fill(front: np.ndarray, mask: np.ndarray, hair_front: np.ndarray, hair_back: np.ndarray,
              line_width_px: float = 2.0) -> np.ndarray:
    """(H, W, 3) uint8: ``front`` with S_back^hair painted in hair colour wherever it is not hair in
    front (HLM: from behind, S_back^hair = S_front^hair with its holes filled is all hair).

    Sources are the hair's interior pixels (the hair mask eroded by the line width + 1 px, which skips
    outline pixels) within ``_HAIR_COLOUR_TOL`` of the hair's median colour; every filled pixel takes
    the colour of the nearest source, then the fill is blurred (sigma 3 px) to hide the streaks of
    nearest-neighbour filling. Filled: S_back^hair minus the front hair, grown over the outline between
    hair and face, plus front hair pixels far from the hair colour; other hair pixels are unchanged.
    """
    out = np.array(front[..., :3], np.uint8, copy=True)
    region = hair_back & mask
    seam = disk(max(2.0, line_width_px + 1.0))
    core = (cv2.erode(hair_front.astype(np.uint8), seam) > 0)
    if core.sum() < 16:
        core = hair_front.copy()
    if not core.any() or not region.any():
        return out
    ref = np.median(out[core].astype(np.float32), axis=0)
    near = np.linalg.norm(out.astype(np.float32) - ref, axis=-1) <= _HAIR_COLOUR_TOL
    holes = region & ~hair_front
    holes = ((cv2.dilate(holes.astype(np.uint8), seam) > 0) & region) | (region & hair_front & ~near)
    src = core & near & ~holes
    if not src.any():
        out[holes] = np.round(ref).astype(np.uint8)
        return out
    _, (iy, ix) = ndimage.distance_transform_edt(~src, return_indices=True)
    filled = out[iy, ix]
    blurred = cv2.GaussianBlur(filled, (0, 0), 3.0)
    out[holes] = blurred[holes]
    return out


def back_texture(front: np.ndarray, mask: np.ndarray, hair_front: np.ndarray | None,
                 hair_back: np.ndarray | None, joints2d: dict[str, np.ndarray],
                 line_width_px: float = 2.0) -> np.ndarray:
    """(H, W, 3) uint8 back texture, indexed with the front's (x, y) (not mirrored).

    Heuristics: (1) with hair, S_back^hair together with the back of the head
    (:func:`back_of_head`) takes hair colour (:func:`hair_fill`), so the back of the head carries
    hair and never the face; (2) without hair, small dark features (eyes, mouth, brows) inside
    the head region are inpainted from their surroundings; (3) elsewhere the back repeats
    the front (clothes continue round the body).
    """
    if hair_front is not None and hair_front.any():
        back = np.asarray(hair_back, bool) if hair_back is not None else np.zeros(mask.shape, bool)
        back = back | back_of_head(mask.shape, joints2d, np.asarray(hair_front, bool), np.asarray(mask, bool))
        return hair_fill(front, mask, hair_front, back, line_width_px)
    bgr = np.ascontiguousarray(front[..., ::-1])
    radius = 5
    head = head_region(mask, joints2d)
    lum = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.float32)
    k = max(3, (int(np.sqrt(head.sum()) * 0.25) // 2) * 2 + 1)
    local = cv2.medianBlur(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), min(k, 255)).astype(np.float32)
    features = head & (lum < local - _DARK_FEATURE_DELTA)
    if features.any():
        features = cv2.dilate(features.astype(np.uint8), disk(2)) > 0
        bgr = cv2.inpaint(bgr, (features & mask).astype(np.uint8), radius, cv2.INPAINT_TELEA)
    return np.ascontiguousarray(bgr[..., ::-1])


def dilate_outside(sdi: np.ndarray, mask: np.ndarray, radius: int) -> np.ndarray:
    """The SDI mask grown by ``radius`` px outside the silhouette only (as the paper's code
    does with a 9x9 kernel), so rim vertices that project just outside are still covered."""
    if radius <= 0:
        return sdi.copy()
    grown = cv2.dilate(sdi.astype(np.uint8), disk(radius)) > 0
    return sdi | (grown & ~mask)


def back_project_sdi(vertices: np.ndarray, normals: np.ndarray, framing: Framing,
                     sdi_front: np.ndarray | None, sdi_back: np.ndarray | None,
                     mask: np.ndarray, dilate_px: int) -> np.ndarray:
    """Per-vertex SDI weight (V,) float32 in [0, 1] (1 = regenerate).

    A vertex whose rest normal faces the camera (n_z >= 0) samples M_front^SDI at its
    projected pixel, any other vertex M_back^SDI (same (x, y), not mirrored), bilinearly;
    a missing mask counts as all zeros.
    """
    V = len(vertices)
    w = np.zeros(V, np.float32)
    px = framing.to_pixels(vertices)
    front = normals[:, 2] >= 0
    for sel, m in ((front, sdi_front), (~front, sdi_back)):
        if m is None or not sel.any():
            continue
        img = dilate_outside(np.asarray(m, bool), mask, dilate_px).astype(np.float32)
        p = px[sel]
        w[sel] = ndimage.map_coordinates(img, [p[:, 1], p[:, 0]], order=1, mode="constant", cval=0.0)
    return np.clip(w, 0.0, 1.0)
