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


def hair_fill(front: np.ndarray, mask: np.ndarray, hair_front: np.ndarray, hair_back: np.ndarray,
              line_width_px: float = 2.0) -> np.ndarray:
    """(H, W, 3) uint8: ``front`` with S_back^hair minus S_front^hair painted in hair colour.

    Each filled pixel takes the colour of the nearest pixel of the hair's interior (the hair
    mask eroded by the line width + 1 px, which skips outline pixels), then the fill is blurred (sigma 3 px)
    to hide the streaks of nearest-neighbour filling. The fill also covers the hair pixels
    within that distance of the holes (the outline between hair and face); other hair pixels
    are unchanged.
    """
    out = np.array(front[..., :3], np.uint8, copy=True)
    holes = hair_back & mask & ~hair_front
    if not holes.any():
        return out
    seam = disk(max(2.0, line_width_px + 1.0))
    holes = (cv2.dilate(holes.astype(np.uint8), seam) > 0) & hair_back & mask
    core = (cv2.erode(hair_front.astype(np.uint8), seam) > 0) & ~holes
    if not core.any():
        core = hair_front
    _, (iy, ix) = ndimage.distance_transform_edt(~core, return_indices=True)
    filled = out[iy, ix]
    blurred = cv2.GaussianBlur(filled, (0, 0), 3.0)
    out[holes] = blurred[holes]
    return out


def back_texture(front: np.ndarray, mask: np.ndarray, hair_front: np.ndarray | None,
                 hair_back: np.ndarray | None, joints2d: dict[str, np.ndarray],
                 line_width_px: float = 2.0) -> np.ndarray:
    """(H, W, 3) uint8 back texture, indexed with the front's (x, y) (not mirrored).

    Heuristics: (1) inside S_back^hair, everything that is not hair in front (the face, the
    neck between strands) takes hair colour (:func:`hair_fill`), so the back of the head
    carries hair; (2) without hair, small dark features (eyes, mouth, brows) inside
    the head region are inpainted from their surroundings; (3) elsewhere the back repeats
    the front (clothes continue round the body).
    """
    if hair_front is not None and hair_back is not None and hair_front.any():
        return hair_fill(front, mask, hair_front, hair_back, line_width_px)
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
