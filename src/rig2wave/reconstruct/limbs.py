"""Arms drawn over the body (issue 11): their own surfaces in front of a torso completed behind them.

A single drawing shows crossed forearms (or a hand on the belly) where the torso is; inflating the silhouette
as one surface makes arm and torso one sheet, so raising the arm tears the torso with it and leaves the hand's
texture on the chest. Here an arm whose hand lies on the torso (inside the quadrilateral of the shoulders and
hips, canonical ``*_arm`` / ``*_up_leg`` joints) is cut out as a mask of its own (:func:`arms_in_front`): the
pixels within ``ARM_REACH`` arm half-widths of its bones. The body is inflated without the parts of those arms
that stick out of the torso; each arm is its own closed tube lying in front of the torso's surface
(:func:`arm_centre_depth`), with its own mesh part (:data:`LIMB_PARTS`), so it is skinned, lifted and textured
apart from the torso (the torso under it takes the torso's own colours: ``texture.torso_behind_arms``).

Pixels are (x, y) image pixels; depths are in px on the reconstruction grid (+z towards the camera).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from rig2wave.domain import LIMB_PARTS  # noqa: F401  (re-exported: the arms' mesh parts)
from rig2wave.imaging import precise_distance

ARM_CHAINS = {"right": ("right_arm", "right_forearm", "right_hand"), "left": ("left_arm", "left_forearm", "left_hand")}
TORSO_CORNERS = ("right_arm", "left_arm", "left_up_leg", "right_up_leg")
#: An arm's own surface spans this many arm half-widths around its bones (1.0 = the drawn width).
ARM_REACH = 1.1
#: Bounds of the arm half-width, as fractions of the silhouette's height.
ARM_RADIUS_RANGE = (1 / 60, 1 / 25)


def torso_quad(mask: np.ndarray, joints2d: dict[str, np.ndarray]) -> np.ndarray:
    """(H, W) bool: the quadrilateral of the shoulders and hips (TORSO_CORNERS) inside ``mask``; empty
    without those joints."""
    m = np.asarray(mask, bool)
    if not all(k in joints2d for k in TORSO_CORNERS):
        return np.zeros(m.shape, bool)
    quad = np.zeros(m.shape, np.uint8)
    cv2.fillPoly(quad, [np.round(np.stack([joints2d[k] for k in TORSO_CORNERS])).astype(np.int32)], 1)
    return (quad > 0) & m


def segment_distance(shape: tuple[int, int], a, b) -> np.ndarray:
    """(H, W) float32 distance (px) of every pixel to the segment a -> b (pixel (x, y))."""
    H, W = shape
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    ab = b - a
    t = np.clip(((xx - a[0]) * ab[0] + (yy - a[1]) * ab[1]) / max(float(ab @ ab), 1e-6), 0.0, 1.0)
    return np.hypot(xx - (a[0] + t * ab[0]), yy - (a[1] + t * ab[1]))


def arm_radius(mask: np.ndarray, joints2d: dict[str, np.ndarray], side: str, torso: np.ndarray) -> float:
    """Half-width (px) of an arm: the silhouette's inscribed radius at the middle of its upper arm when that
    lies off the torso, else 1/40 of the silhouette's height; clipped to ARM_RADIUS_RANGE of the height."""
    m = np.asarray(mask, bool)
    rows = np.nonzero(m.any(axis=1))[0]
    h = float(rows.max() - rows.min() + 1)
    a, b = (np.asarray(joints2d[k], np.float64) for k in ARM_CHAINS[side][:2])
    mid = np.round(0.5 * (a + b)).astype(int)
    y, x = int(np.clip(mid[1], 0, m.shape[0] - 1)), int(np.clip(mid[0], 0, m.shape[1] - 1))
    D = precise_distance(np.pad(m, 1).astype(np.uint8))[1:-1, 1:-1]
    r = float(D[y, x]) if m[y, x] and not torso[y, x] else h / 40.0
    return float(np.clip(r, ARM_RADIUS_RANGE[0] * h, ARM_RADIUS_RANGE[1] * h))


def arm_mask(mask: np.ndarray, joints2d: dict[str, np.ndarray], side: str, reach: float, torso: np.ndarray) -> np.ndarray:
    """(H, W) bool pixels of ``mask`` within ``reach`` x :func:`arm_radius` of the arm's two bones."""
    p = [np.asarray(joints2d[k], np.float64) for k in ARM_CHAINS[side]]
    r = reach * arm_radius(mask, joints2d, side, torso)
    d = np.minimum(segment_distance(mask.shape, p[0], p[1]), segment_distance(mask.shape, p[1], p[2]))
    return (d <= r) & np.asarray(mask, bool)


#: Off the torso an arm takes the silhouette's pixels nearer its bones than any other limb's, up to this many
#: half-widths from them (its drawn elbow and sleeve, whatever their width).
OFF_TORSO_REACH = 1.6
_OTHER_CHAINS = (("hips", "spine", "chest", "neck", "head"), ("right_up_leg", "right_leg", "right_foot"),
                 ("left_up_leg", "left_leg", "left_foot"))


def chain_distance(shape: tuple[int, int], joints2d: dict[str, np.ndarray], chain) -> np.ndarray:
    """(H, W) float32 distance (px) of every pixel to the polyline through the joints of ``chain`` present."""
    p = [np.asarray(joints2d[k], np.float64) for k in chain if k in joints2d]
    out = np.full(shape, np.inf, np.float32)
    for a, b in zip(p[:-1], p[1:]):
        out = np.minimum(out, segment_distance(shape, a, b))
    return out


def off_torso_arm(mask: np.ndarray, joints2d: dict[str, np.ndarray], side: str, torso: np.ndarray,
                  hair: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool pixels of ``mask`` off the torso and off the hair that may belong to the arm: nearer its bones
    than any other limb's (the other arm, the legs, the spine to the head) and within OFF_TORSO_REACH half-widths
    (:func:`arms_in_front` keeps the pieces that touch the arm)."""
    d = chain_distance(mask.shape, joints2d, ARM_CHAINS[side])
    other = np.minimum.reduce([chain_distance(mask.shape, joints2d, c) for c in
                               _OTHER_CHAINS + (ARM_CHAINS["left" if side == "right" else "right"],)])
    out = np.asarray(mask, bool) & ~torso & (d < other) & (d <= OFF_TORSO_REACH * arm_radius(mask, joints2d, side, torso))
    return out if hair is None else out & ~np.asarray(hair, bool)


#: With the drawing's lines, an arm is the outlined regions within OUTLINED_REACH half-widths of its bones that its
#: bones' cores (CORE half-widths) and its forearm's drawn pixels reach without crossing a line, nearer its bones
#: than any other limb's, plus the lines bordering them (grown by the line width).
OUTLINED_REACH = 1.6
CORE = 0.35
#: ... where pixels of the torso's colour (within HAND_COLOUR_TOL of its median off the arm; ``image`` given) count
#: only within this many half-widths (a sleeve), so a gap in the arm's outline does not let the torso in.
TORSO_COLOUR_REACH = 1.3


def outlined_arm(mask: np.ndarray, joints2d: dict[str, np.ndarray], side: str, torso: np.ndarray,
                 arm: np.ndarray, lines: np.ndarray, line_width_px: float, hair: np.ndarray | None = None,
                 image: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: the arm as the drawing outlines it (see OUTLINED_REACH / CORE; the flood runs over the region
    opened by the line width, and pixels of the torso's colour count only within TORSO_COLOUR_REACH, so a gap in a
    broken line does not let it into the torso), from ``arm`` (its capsules with
    the forearm refined by colour, :func:`forearm_pixels`) and ``lines`` ((H, W) bool contour pixels). A sleeve in
    the torso's colour ends at its outline, not at a capsule that would draw a line down the chest. ``arm``
    unchanged when the lines do not close the arm (the result under a quarter of it)."""
    r = arm_radius(mask, joints2d, side, torso)
    d = chain_distance(mask.shape, joints2d, ARM_CHAINS[side])
    other = np.minimum.reduce([chain_distance(mask.shape, joints2d, c) for c in
                               _OTHER_CHAINS + (ARM_CHAINS["left" if side == "right" else "right"],)])
    p = [np.asarray(joints2d[k], np.float64) for k in ARM_CHAINS[side]]
    fore = arm & (segment_distance(mask.shape, p[1], p[2]) <= FOREARM_REACH * r)
    near = np.asarray(mask, bool) & (d <= OUTLINED_REACH * r) & ((d < other) | fore)
    if hair is not None:
        near &= ~np.asarray(hair, bool)
    ink = np.asarray(lines, bool)
    allowed = near & ~ink
    if image is not None:  # the torso's own colour (a sleeve of it) only within TORSO_COLOUR_REACH half-widths
        img = np.asarray(image)[..., :3].astype(np.float32)
        body = torso & ~ink & (d > OUTLINED_REACH * r)
        if body.sum() >= 16:
            ref = np.median(img[body], axis=0)
            allowed &= ~((np.linalg.norm(img - ref, axis=-1) <= HAND_COLOUR_TOL) & (d > TORSO_COLOUR_REACH * r))
    k = max(int(np.ceil(line_width_px)), 1)
    ball = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))
    # flood over the region opened by the line width, so gaps in broken (pencil) lines do not leak into the torso
    opened = cv2.morphologyEx(allowed.astype(np.uint8), cv2.MORPH_OPEN, ball) > 0
    seeds = opened & ((d <= CORE * r) | fore)
    n, lab = cv2.connectedComponents(opened.astype(np.uint8), connectivity=4)
    keep = np.zeros(n, bool)
    keep[np.unique(lab[seeds])] = True
    keep[0] = False
    inner = (cv2.dilate(keep[lab].astype(np.uint8), ball) > 0) & allowed
    border = (cv2.dilate(inner.astype(np.uint8), ball) > 0) & ink & near
    out = inner | border
    return out if out.sum() >= 0.25 * arm.sum() else arm


#: A hanging arm is merged with the torso when at least MERGED_INSIDE of the points MERGED_OFFSET half-widths
#: beside its forearm, towards the spine, are silhouette (no paper between arm and torso), and at least
#: MERGED_DRAWN of its forearm capsule is drawn in the hand's colour, which differs from the torso's (an arm
#: drawn beside the torso, not one hidden under a cloak or hair).
MERGED_OFFSET, MERGED_INSIDE, MERGED_DRAWN = 1.8, 0.7, 0.4
#: An arm of which less than this fraction of its capsule is visible outside the front hair gets no surface
#: of its own.
HAIR_HIDDEN = 0.6


def merged_hanging_arm(mask: np.ndarray, image: np.ndarray, joints2d: dict[str, np.ndarray], side: str,
                       torso: np.ndarray, hair: np.ndarray | None = None) -> bool:
    """Whether an arm hanging below its shoulder is drawn against the torso, its silhouette merged with it (see
    MERGED_OFFSET / MERGED_INSIDE / MERGED_DRAWN): raising it would tear the torso's side with it."""
    p = [np.asarray(joints2d[k], np.float64) for k in ARM_CHAINS[side]]
    if p[2][1] <= p[0][1] or "hips" not in joints2d or "neck" not in joints2d:
        return False
    r = arm_radius(mask, joints2d, side, torso)
    spine_x = 0.5 * (float(joints2d["hips"][0]) + float(joints2d["neck"][0]))
    t = np.linspace(0.1, 0.9, 9)[:, None]
    pts = p[1] + t * (p[2] - p[1])
    d = p[2] - p[1]
    n = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-6)
    n = n if np.sign(n[0]) == np.sign(spine_x - float(pts[:, 0].mean())) else -n
    q = np.round(pts + MERGED_OFFSET * r * n).astype(int)
    H, W = mask.shape
    ok = (q[:, 0] >= 0) & (q[:, 0] < W) & (q[:, 1] >= 0) & (q[:, 1] < H)
    body = np.asarray(mask, bool) & (~np.asarray(hair, bool) if hair is not None else True)
    if not ok.any() or body[q[ok, 1], q[ok, 0]].mean() < MERGED_INSIDE:
        return False
    img = image.astype(np.float32)
    yy, xx = np.mgrid[0:H, 0:W]
    near = body & (np.hypot(xx - p[2][0], yy - p[2][1]) <= 0.5 * r)
    rest = torso & body & (segment_distance(mask.shape, p[0], p[2]) > 2.0 * r)
    if near.sum() < 4 or rest.sum() < 16:
        return False
    ref = np.median(img[near], axis=0)
    if np.linalg.norm(np.median(img[rest], axis=0) - ref) <= HAND_COLOUR_TOL:
        return False
    fore = body & (segment_distance(mask.shape, p[1], p[2]) <= r)
    return bool(fore.any()) and float((np.linalg.norm(img[fore] - ref, axis=-1) <= HAND_COLOUR_TOL).mean()) >= MERGED_DRAWN


def arms_in_front(mask: np.ndarray, joints2d: dict[str, np.ndarray],
                  image: np.ndarray | None = None, hair: np.ndarray | None = None,
                  lines: np.ndarray | None = None, line_width_px: float = 2.0) -> dict[str, np.ndarray]:
    """side -> (H, W) bool mask of each arm whose hand lies on the torso (:func:`torso_quad`), or that hangs
    drawn against the torso's side (:func:`merged_hanging_arm`, needs ``image``): its pixels within ARM_REACH
    half-widths of its bones (:func:`arm_mask`), the parts off the torso included. Other arms (A-pose, raised,
    hanging apart) are not listed: their silhouette already separates them.
    image: (H, W, 3) uint8 drawing; when given, the forearm keeps only the pixels of its capsule (FOREARM_REACH
    half-widths) drawn in the hand's colour or in line colour (:func:`forearm_pixels`), so the arm's own surface
    follows the drawn forearm, not the torso beside it. lines: (H, W) bool the drawing's contour pixels; when
    given, the arm is what they outline (:func:`outlined_arm`), else off the torso it also takes the silhouette
    around its elbow and sleeve (:func:`off_torso_arm`). ``hair``: (H, W) bool front hair, never an arm's. An arm mostly under the hair (less than HAIR_HIDDEN visible) is not listed."""
    m = np.asarray(mask, bool)
    torso = torso_quad(m, joints2d)
    out: dict[str, np.ndarray] = {}
    if not torso.any():
        return out
    for side, chain in ARM_CHAINS.items():
        if not all(k in joints2d for k in chain):
            continue
        hx, hy = np.round(np.asarray(joints2d[chain[2]], np.float64)).astype(int)
        inside = 0 <= hy < m.shape[0] and 0 <= hx < m.shape[1]
        if not (inside and torso[hy, hx]) and not (image is not None and np.shape(image)[:2] == m.shape and
                                                   merged_hanging_arm(m, np.asarray(image)[..., :3], joints2d, side,
                                                                      torso, hair)):
            continue
        arm = arm_mask(m, joints2d, side, ARM_REACH, torso)
        if hair is not None and (arm & ~np.asarray(hair, bool)).sum() < HAIR_HIDDEN * arm.sum():
            continue  # mostly under the hair: completed as a hidden surface instead
        if image is not None and np.shape(image)[:2] == m.shape:
            ink = np.asarray(lines, bool) if lines is not None and np.shape(lines) == m.shape else None
            arm = forearm_pixels(np.asarray(image)[..., :3], m, joints2d, side, torso, arm, ink)
        if lines is not None and np.shape(lines) == m.shape and np.asarray(lines).any():
            arm = outlined_arm(m, joints2d, side, torso, arm, lines, line_width_px, hair, image)
        else:  # without lines: the capsules, and off the torso the silhouette's pieces that touch them
            extra = off_torso_arm(m, joints2d, side, torso, hair)
            n, lab = cv2.connectedComponents((extra | arm).astype(np.uint8), connectivity=8)
            keep = np.zeros(n, bool)
            keep[np.unique(lab[arm])] = True
            keep[0] = False
            arm = arm | (extra & keep[lab])
        if hair is not None:
            arm &= ~np.asarray(hair, bool)
        if arm.sum() >= 16:
            out[side] = arm
    return out


#: Forearm refinement: the capsule searched (half-widths), the colour distance to the hand's colour (RGB
#: 0..255) and the luminance fraction of the hand's below which a pixel is a drawn line.
FOREARM_REACH = 1.4
HAND_COLOUR_TOL = 40.0
LINE_LUMA = 0.6


def forearm_pixels(image: np.ndarray, mask: np.ndarray, joints2d: dict[str, np.ndarray], side: str,
                   torso: np.ndarray, arm: np.ndarray, lines: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool ``arm`` whose forearm part follows the drawing: the upper arm's capsule (sleeves may have the
    torso's colour) plus the forearm's capsule of FOREARM_REACH half-widths restricted to pixels within
    HAND_COLOUR_TOL of the hand's colour (the median within half a half-width of the hand joint) or darker than
    LINE_LUMA of it (its outlines), closed over 2 px. ``arm`` unchanged when the hand's colour is the torso's (a
    forearm in the torso's colour cannot be told from it by colour)."""
    p = [np.asarray(joints2d[k], np.float64) for k in ARM_CHAINS[side]]
    r = arm_radius(mask, joints2d, side, torso)
    img = image.astype(np.float32)
    d_hand = np.hypot(*(np.mgrid[0:mask.shape[0], 0:mask.shape[1]][::-1] - p[2][:, None, None]))
    near = mask & (d_hand <= 0.5 * r)
    body = torso & ~arm
    if near.sum() < 4 or body.sum() < 16:
        return arm
    ref = np.median(img[near], axis=0)
    if np.linalg.norm(np.median(img[body], axis=0) - ref) <= HAND_COLOUR_TOL:
        return arm
    luma = img @ np.array([0.299, 0.587, 0.114], np.float32)
    ink = np.asarray(lines, bool) if lines is not None else luma < LINE_LUMA * float(ref @ [0.299, 0.587, 0.114])
    like = (np.linalg.norm(img - ref, axis=-1) <= HAND_COLOUR_TOL) | ink
    fore = (segment_distance(mask.shape, p[1], p[2]) <= FOREARM_REACH * r) & mask
    upper = (segment_distance(mask.shape, p[0], p[1]) <= ARM_REACH * r) & mask
    keep = cv2.morphologyEx((fore & like).astype(np.uint8), cv2.MORPH_CLOSE,
                            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))) > 0
    return upper | (keep & fore)


def arm_centre_depth(t_body: np.ndarray, t_arm: np.ndarray, gap: float, step: float,
                     over: np.ndarray | None = None) -> np.ndarray:
    """Depth c (ny, nx) px of an arm tube's axis on the grid: just in front of the torso's surface.

    t_body: (ny, nx) body half-thickness (px, 0 off the body); t_arm: (ny, nx) the arm's own half-thickness
    (its inflation); gap: px kept between the surfaces; step: voxel size (px); over: (ny, nx) bool, another arm
    this one lies on (crossed forearms), whose thickness it rises over. c = B + R + gap with R = max t_arm and
    B the body's front surface maximum-filtered over the arm's width and smoothed (sigma R / 2), so the tube
    axis is straight across the chest and the tube never cuts the torso (c - t_arm >= B + gap)."""
    R = float(t_arm.max())
    k = 2 * int(np.ceil(R / step)) + 1
    B = ndimage.maximum_filter(np.asarray(t_body, np.float32), size=k, mode="nearest")
    B = ndimage.gaussian_filter(B, max(0.5 * R / step, 0.5), mode="nearest")
    c = B + R + gap
    if over is not None and over.any():
        bump = ndimage.gaussian_filter(over.astype(np.float32), max(0.5 * R / step, 0.5))
        c = c + np.clip(2.0 * bump, 0.0, 1.0) * (2.0 * R + gap)
    return np.maximum(c, np.maximum(B, t_body) + R + gap).astype(np.float32)


def lines_off_arms(lines: np.ndarray, mask: np.ndarray, joints2d: dict[str, np.ndarray], band_px: float,
                   parts: np.ndarray, image: np.ndarray | None = None, hair: np.ndarray | None = None,
                   contour: np.ndarray | None = None, line_width_px: float = 2.0) -> np.ndarray:
    """(H, W) float32 ``lines`` (the drawing's interior line coverage) without the lines of the arms that have
    their own surfaces (:func:`arms_in_front`, those whose part ``parts`` (V,) holds; ``image``: the drawing, as
    there): every pixel of such an arm mask grown by ``band_px`` is cleared. These are the body layer's lines:
    the arm's outlines, hands and the other arm crossing it move with the arms, so no copy of them stays painted
    on the torso behind when an arm moves away (the arms themselves keep the drawing's lines)."""
    out = np.array(lines, np.float32, copy=True)
    arms = [a for side, a in arms_in_front(mask, joints2d, image, hair, contour, line_width_px).items()
            if (np.asarray(parts) == LIMB_PARTS[side]).any()]
    if not arms:
        return out
    r = max(int(np.ceil(band_px)), 1)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    for a in arms:
        out[cv2.dilate(a.astype(np.uint8), k) > 0] = 0.0
    return out
