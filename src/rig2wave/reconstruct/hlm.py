"""Hair Layering Modeling (paper, Method: "Hair Layering Modeling") as CSG on implicit fields.

The paper separates one implicit field I with masks,

    S_hair = S_front^hair ∪ (S_back^hair ∩ S_right^hair),   S_body = S_front^body ∩ S_right^body,
    I_hair = I ⊙ S_hair,   I_body = I ⊙ S_body,

and runs marching cubes on each. Multiplying a signed field by a 0/1 mask sets it to 0
(= "on the surface") wherever the mask is 0, which makes false sheets, so here every mask
becomes a signed distance of its extrusion along its view direction and the products
become CSG: intersection = max, union = min, complement = negation.

Views and their framing (world units: metres; +X image right, +Y up, +Z to the camera):

* S_front masks are the drawing's pixels; extruded along z.
* S_back^hair is S_front^hair with its interior filled (the paper), here also filled
  column-wise, then row-wise between the outermost hair pixels, so hair that frames the face
  or hangs on both sides of the body (and behind the shoulders) also covers the back of the
  head and the back (a documented heuristic;
  the paper's hole filling alone leaves a face that is open at the chin unfilled).
* S_right^hair is Wonder3D's "right" view, orthographic, the camera on +X looking towards
  -X: image columns are depth, column = origin_px[0] - z / metres_per_px (the character's
  front is on the image's left), rows are the drawing's rows. When it is not given it is
  derived: the hair occupies the back half (z < 0) of every row the hair spans -- the back
  half of the head and a layer hanging behind the back.

Without a given S_right^hair, below the chin the hair hangs behind the back as a sheet (:func:`hanging_sheet_depth`): in
those rows S_hair ∩ I is replaced by a slab of the hair thickness just behind the body's
back, spanning S_front^hair ∪ S_back^hair, plus a front shell only where the drawing shows
hair over the body. (Inflating the whole silhouette there would turn strands drawn beside the
torso into thick blocks in front of the body's sides.)

The body is not cut out of a shared field; it is its own inflation of the completed body
mask (foreground minus hair, completed under the hair), so lifting the hair never exposes
a hole. The hair is the part of I = (body grown by the hair thickness) ∪ (inflated
foreground), bounded by the foreground's extrusion, that lies in S_hair and outside the
body grown by a small gap: hair and body are disjoint closed meshes, and S_body ∩ S_hair = ∅
holds by construction.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from rig2wave.reconstruct.fields import disk, fill_holes, row_span

#: Joints that define the head ellipse used to complete the body under the hair.
_HEAD_JOINTS = ("head", "head_top")


def back_hair_mask(hair_front: np.ndarray) -> np.ndarray:
    """S_back^hair (H, W) bool: S_front^hair with holes filled and rows filled between the
    outermost hair pixels, after filling columns too (hair seen above and below the shoulders
    continues behind them)."""
    hair = np.asarray(hair_front, bool)
    return fill_holes(hair) | row_span(hair | row_span(hair.T).T)


def head_ellipse(shape: tuple[int, int], joints2d: dict[str, np.ndarray], hair_front: np.ndarray,
                 body: np.ndarray) -> np.ndarray | None:
    """(H, W) bool ellipse prior for the head under the hair, or None when it cannot be placed.

    From the joints when ``head`` (neck top) and ``head_top`` exist: the ellipse spans them
    vertically, with a width of 0.8 x its height (or the ear distance when both ears exist).
    Otherwise from the visible face: body pixels inside the filled hair region.
    """
    H, W = shape
    if all(k in joints2d for k in _HEAD_JOINTS):
        top = np.asarray(joints2d["head_top"], np.float64)
        base = np.asarray(joints2d["head"], np.float64)
        centre = 0.5 * (top + base)
        b = 0.5 * float(np.linalg.norm(top - base))
        a = 0.4 * 2 * b
        if "left_ear" in joints2d and "right_ear" in joints2d:
            a = max(a, 0.5 * float(np.linalg.norm(np.asarray(joints2d["left_ear"]) - np.asarray(joints2d["right_ear"]))))
    else:
        face = visible_face(body, hair_front)
        if face is None:
            return None
        ys, xs = np.nonzero(face)
        y_top = float(np.nonzero(hair_front.any(axis=1))[0].min())
        y_bot = float(ys.max())
        centre = np.array([xs.mean(), 0.5 * (y_top + y_bot)])
        b = 0.5 * (y_bot - y_top)
        a = 0.5 * (xs.max() - xs.min() + 1)
    if b < 2 or a < 2:
        return None
    out = np.zeros((H, W), np.uint8)
    cv2.ellipse(out, (int(round(centre[0])), int(round(centre[1]))), (int(round(a)), int(round(b))),
                0.0, 0.0, 360.0, 1, thickness=-1)
    return out > 0


def visible_face(body: np.ndarray, hair_front: np.ndarray) -> np.ndarray | None:
    """(H, W) bool body pixels framed by the hair above the neck, or None.

    The body pixels inside S_back^hair, row by row; the face ends at the neck, the narrowest
    row below the widest row of the upper half of the hair's rows.
    """
    inside = body & back_hair_mask(hair_front)
    rows = np.nonzero(hair_front.any(axis=1))[0]
    r0, r1 = int(rows.min()), int(rows.max())
    width = inside[r0:r1 + 1].sum(axis=1)
    half = max((r1 - r0) // 2, 1)
    if r1 - r0 < 8 or width[:half].max() == 0:
        return None
    widest = int(np.argmax(width[:half]))
    below = width[widest:]
    candidates = np.nonzero(below > 0)[0]
    neck = widest + int(candidates[np.argmin(below[candidates])])
    face = np.zeros_like(inside)
    face[r0:r0 + neck + 1] = inside[r0:r0 + neck + 1]
    return face if face.sum() >= 16 else None


def complete_body(mask: np.ndarray, hair_front: np.ndarray, joints2d: dict[str, np.ndarray],
                  close_px: float, margin_px: float) -> np.ndarray:
    """S_front^body completed under the hair: (H, W) bool inside ``mask``.

    body = foreground minus hair; plus its morphological closing (radius ``close_px``) where
    the foreground is (thin strands over the shoulders); plus the head ellipse prior; the
    additions are kept ``margin_px`` inside the silhouette so the hair shell can cover them.
    Below the chin (:func:`chin_row`), hair pieces that reach the background and lie mostly
    outside the shoulders' span (strands hanging beside the torso) get no body under them:
    they hang behind it (see the module doc); hair over the chest keeps the body under it.
    """
    body = mask & ~hair_front
    inner = cv2.erode(mask.astype(np.uint8), disk(margin_px)) > 0
    add = np.zeros_like(body)
    if close_px >= 1:
        add |= cv2.morphologyEx(body.astype(np.uint8), cv2.MORPH_CLOSE, disk(close_px)) > 0
    ell = head_ellipse(mask.shape, joints2d, hair_front, body)
    if ell is not None:
        add |= ell
    add &= inner & hair_front
    y_chin = chin_row(joints2d, hair_front, body)
    if y_chin is not None:  # below the chin, strands reaching the background hang free: no body under them
        below = np.zeros_like(body)
        below[int(np.floor(y_chin)) + 1:] = True
        n, lab = cv2.connectedComponents((hair_front & below).astype(np.uint8), connectivity=8)
        free = np.zeros(n, bool)
        free[np.unique(lab[cv2.dilate((~mask).astype(np.uint8), disk(1)) > 0])] = True
        if "right_arm" in joints2d and "left_arm" in joints2d:  # hair over the chest (between the
            x_arms = sorted(float(joints2d[k][0]) for k in ("right_arm", "left_arm"))  # shoulders) is in front
            ys, xs = np.nonzero(lab > 0)
            between = np.bincount(lab[ys, xs], (xs >= x_arms[0]) & (xs <= x_arms[1]), n)
            free &= between < 0.5 * np.maximum(np.bincount(lab[ys, xs], minlength=n), 1)
        free[0] = False
        add &= ~free[lab]
    done = body | add
    # Keep only the body pieces connected to the visible body (drop islands under the hair).
    n, lab = cv2.connectedComponents(done.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[np.unique(lab[body])] = True
    keep[0] = False
    return keep[lab]


def chin_row(joints2d: dict[str, np.ndarray], hair_front: np.ndarray, body: np.ndarray) -> float | None:
    """Pixel row (y) of the chin, below which hair hangs as a sheet: the ``head`` joint (skull
    base / chin) when given, else the bottom of the visible face, else None."""
    if "head" in joints2d:
        return float(np.asarray(joints2d["head"], np.float64)[1])
    face = visible_face(body, hair_front)
    return None if face is None else float(np.nonzero(face.any(axis=1))[0].max())


def hanging_sheet_depth(t_body: np.ndarray, tau: float, gap: float, step: float) -> np.ndarray:
    """Depth z_c (ny,) px of the middle of the hanging hair sheet on each grid row.

    t_body: (ny, nx) body half-thickness on the grid (px; 0 off the body); tau: hair
    thickness (px); gap: hair-body gap (px); step: voxel size (px). The sheet lies behind the
    thickest body point of its row, z in [-(T + gap + tau), -(T + gap)], with T the row maxima
    taken over +-tau rows and smoothed (sigma tau / 2) so the sheet falls smoothly from the back of the
    head over the shoulders."""
    T = t_body.max(axis=1)
    k = max(int(np.ceil(tau / step)), 1)
    T = ndimage.maximum_filter1d(T, 2 * k + 1, mode="nearest")
    T = ndimage.gaussian_filter1d(T, max(0.5 * k, 0.5), mode="nearest")
    return -(T + gap + 0.5 * tau)
