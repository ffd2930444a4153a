"""Front/back textures and SDI back-projection (image-space heuristics, documented)."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from rig2wave.domain import Framing
from rig2wave.imaging import precise_distance
from rig2wave.reconstruct.fields import disk
from rig2wave.reconstruct.limbs import segment_distance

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


def wipe_dark_features(front: np.ndarray, mask: np.ndarray, joints2d: dict[str, np.ndarray]) -> np.ndarray:
    """(H, W, 3) uint8 ``front`` with its small dark features inside ``mask`` (eyes, mouth, brows,
    buttons, belly lines: pixels ``_DARK_FEATURE_DELTA`` darker than their local median, taken over
    a quarter of the head's size, grown by 2 px) repainted from the nearest other foreground pixel
    (blurred, sigma 2 px), so only the parts' own colours remain and nothing is blended with the
    paper outside the silhouette. Dark regions larger than the median window (black trousers) are
    kept."""
    out = np.array(front[..., :3], np.uint8, copy=True)
    mask = np.asarray(mask, bool)
    head = head_region(mask, joints2d)
    gray = cv2.cvtColor(out, cv2.COLOR_RGB2GRAY)
    k = max(3, (int(np.sqrt(head.sum()) * 0.25) // 2) * 2 + 1)
    local = cv2.medianBlur(gray, min(k, 255)).astype(np.float32)
    features = mask & (gray.astype(np.float32) < local - _DARK_FEATURE_DELTA)
    if not features.any():
        return out
    features = (cv2.dilate(features.astype(np.uint8), disk(2)) > 0) & mask
    keep = mask & ~features
    if keep.sum() < 16:
        return out
    _, (iy, ix) = ndimage.distance_transform_edt(~keep, return_indices=True)
    filled = cv2.GaussianBlur(out[iy, ix], (0, 0), 2.0)
    out[features] = filled[features]
    return out


#: Rim texels whose every channel is at least this are paper, not paint (0..255).
_PAPER_LEVEL = 200


def complete_rim(image: np.ndarray, mask: np.ndarray, band_px: float) -> np.ndarray:
    """(H, W, 3) uint8 ``image`` whose paper-coloured foreground pixels (every channel >=
    ``_PAPER_LEVEL``) within ``band_px`` of the silhouette take the colour of the nearest pixel
    farther inside; every other pixel is unchanged.

    Masks drawn a little wider than the drawing's outline (AnimatedDrawings' are) and outlines
    inpainted from the paper leave white texels on the silhouette band; the mesh's rim (and
    everything seen edge-on, e.g. from the side) samples exactly those, so without this it shows
    white streaks. Unchanged when the interior is empty."""
    out = np.array(image[..., :3], np.uint8, copy=True)
    m = np.asarray(mask, bool)
    if band_px <= 0 or not m.any():
        return out
    inside = precise_distance(np.pad(m, 1).astype(np.uint8))[1:-1, 1:-1]
    core = inside > band_px
    if core.sum() < 16:
        return out
    rim = m & ~core & (out >= _PAPER_LEVEL).all(axis=-1)
    if not rim.any():
        return out
    _, (iy, ix) = ndimage.distance_transform_edt(~core, return_indices=True)
    out[rim] = out[iy[rim], ix[rim]]
    return out


_TORSO_CORNERS = ("right_arm", "left_arm", "left_up_leg", "right_up_leg")
_ARM_CHAINS = (("right_arm", "right_forearm", "right_hand"), ("left_arm", "left_forearm", "left_hand"))


def arms_over_torso(mask: np.ndarray, joints2d: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(arms, torso): (H, W) bool pixels of arms drawn over the torso, and the torso's own pixels.

    The torso is the quadrilateral of the shoulders and hips (canonical ``*_arm`` / ``*_up_leg``
    joints) inside the mask; an arm is every pixel within 1.3 arm half-widths of its bones (the
    half-width is the inscribed radius of the silhouette at the upper arm's middle, when that lies
    outside the torso, else 1/40 of the silhouette's height). Both empty without those joints."""
    m = np.asarray(mask, bool)
    empty = np.zeros(m.shape, bool)
    if not all(k in joints2d for k in _TORSO_CORNERS + _ARM_CHAINS[0] + _ARM_CHAINS[1]):
        return empty, empty
    quad = np.zeros(m.shape, np.uint8)
    cv2.fillPoly(quad, [np.round(np.stack([joints2d[k] for k in _TORSO_CORNERS])).astype(np.int32)], 1)
    torso = (quad > 0) & m
    D = precise_distance(np.pad(m, 1).astype(np.uint8))[1:-1, 1:-1]
    rows = np.nonzero(m.any(axis=1))[0]
    arms = np.zeros(m.shape, bool)
    for chain in _ARM_CHAINS:
        p = [np.asarray(joints2d[k], np.float64) for k in chain]
        mid = np.round(0.5 * (p[0] + p[1])).astype(int)
        y, x = np.clip(mid[1], 0, m.shape[0] - 1), np.clip(mid[0], 0, m.shape[1] - 1)
        r = float(D[y, x]) if not torso[y, x] and D[y, x] > 0 else (rows.max() - rows.min() + 1) / 40.0
        for a, b in zip(p[:-1], p[1:]):
            arms |= segment_distance(m.shape, a, b) <= 1.3 * r
    arms &= torso
    return arms, torso & ~arms


def torso_behind_arms(image: np.ndarray, mask: np.ndarray, joints2d: dict[str, np.ndarray]) -> np.ndarray:
    """(H, W, 3) uint8 ``image`` with the arms drawn over the torso (:func:`arms_over_torso`)
    repainted from the torso's own nearest pixels (blurred, sigma 2 px): the back of a torso
    whose front is crossed by arms shows the torso, not a copy of the arms."""
    out = np.array(image[..., :3], np.uint8, copy=True)
    arms, torso = arms_over_torso(mask, joints2d)
    if not arms.any() or torso.sum() < 16:
        return out
    _, (iy, ix) = ndimage.distance_transform_edt(~torso, return_indices=True)
    filled = cv2.GaussianBlur(out[iy, ix], (0, 0), 2.0)
    out[arms] = filled[arms]
    return out


def plain_back(front: np.ndarray, mask: np.ndarray, joints2d: dict[str, np.ndarray]) -> np.ndarray:
    """(H, W, 3) uint8: the back of the body in the parts' own colours, before any hair: the front's
    small dark features wiped (:func:`wipe_dark_features`) and arms drawn across the torso replaced
    by the torso's colours (:func:`torso_behind_arms`)."""
    mask = np.asarray(mask, bool)
    return torso_behind_arms(wipe_dark_features(front, mask, joints2d), mask, joints2d)


def back_texture(front: np.ndarray, mask: np.ndarray, hair_front: np.ndarray | None,
                 hair_back: np.ndarray | None, joints2d: dict[str, np.ndarray],
                 line_width_px: float = 2.0) -> np.ndarray:
    """(H, W, 3) uint8 back texture, indexed with the front's (x, y) (not mirrored).

    Heuristics: (1) the back of the body shows the parts' own colours (:func:`plain_back`): no face
    or smile appears behind, and arms drawn across the torso are replaced by the torso's colours;
    (2) with hair, S_back^hair together with the back of the head (:func:`back_of_head`) takes hair
    colour (:func:`hair_fill`, HLM), so the back of the head carries hair; (3) elsewhere the back
    repeats the front's colours (clothes continue round the body).
    """
    mask = np.asarray(mask, bool)
    plain = plain_back(front, mask, joints2d)
    if hair_front is not None and hair_front.any():
        hair_front = np.asarray(hair_front, bool)
        plain[hair_front] = np.asarray(front)[..., :3][hair_front]  # hair keeps its strands
        return hair_fill(plain, mask, hair_front, hair_covered_back(mask, hair_front, hair_back, joints2d),
                         line_width_px)
    return plain


def hair_covered_back(mask: np.ndarray, hair_front: np.ndarray, hair_back: np.ndarray | None,
                      joints2d: dict[str, np.ndarray]) -> np.ndarray:
    """(H, W) bool: what the hair covers seen from behind, S_back^hair with the back of the head
    (:func:`back_of_head`)."""
    back = np.asarray(hair_back, bool) if hair_back is not None else np.zeros(mask.shape, bool)
    return back | back_of_head(mask.shape, joints2d, hair_front, mask)


def restore_hair(image_nc: np.ndarray, image: np.ndarray, hair_front: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 ``image_nc`` with the hair pixels the contour removal repainted given back.

    Dark hair close to the line colour is taken for drawn lines and inpainted from its
    surroundings (fringes come out in the face's colour). Inside S_front^hair, a pixel whose
    drawing colour is within ``_HAIR_COLOUR_TOL`` of the hair's median colour (of the drawing,
    over the hair mask) while its I_nc colour is not, takes the drawing's colour."""
    out = np.array(image_nc[..., :3], np.uint8, copy=True)
    hair = np.asarray(hair_front, bool)
    if hair.sum() < 16:
        return out
    img = np.asarray(image)[..., :3].astype(np.float32)
    ref = np.median(img[hair], axis=0)
    near_img = np.linalg.norm(img - ref, axis=-1) <= _HAIR_COLOUR_TOL
    near_nc = np.linalg.norm(out.astype(np.float32) - ref, axis=-1) <= _HAIR_COLOUR_TOL
    back = hair & near_img & ~near_nc
    out[back] = np.asarray(image)[..., :3][back]
    return out


def front_texture(image_nc: np.ndarray, mask: np.ndarray, hair_front: np.ndarray | None, line_width_px: float,
                  image: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 unpadded front texture from I_nc: hair pixels the contour removal repainted
    given back from the drawing ``image`` when given (:func:`restore_hair`), paper-white texels of
    the outline band completed (:func:`complete_rim`, line width + 2 px)."""
    if image is not None and hair_front is not None:
        image_nc = restore_hair(image_nc, image, hair_front)
    return complete_rim(image_nc, np.asarray(mask, bool), float(line_width_px) + 2.0)


def surface_textures(image_nc: np.ndarray, mask: np.ndarray, hair_front: np.ndarray | None,
                     hair_back: np.ndarray | None, joints2d: dict[str, np.ndarray], line_width_px: float,
                     pad_px: int, image: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The character's (front, back) textures, (H, W, 3) uint8 each: :func:`front_texture`, the back
    from :func:`back_texture`, both padded past the silhouette (:func:`pad_texture`). Arms drawn over the torso
    with their own surfaces (mesh parts >= 2) sample the front all round; the torso behind them samples the body's
    own pair (:func:`hidden_surface_textures`)."""
    mask = np.asarray(mask, bool)
    front = front_texture(image_nc, mask, hair_front, line_width_px, image)
    back = back_texture(front, mask, hair_front, hair_back, joints2d, line_width_px)
    return pad_texture(front, mask, pad_px), pad_texture(back, mask, pad_px)


def fill_behind_arms(texture: np.ndarray, mask: np.ndarray, joints2d: dict[str, np.ndarray],
                     arms: dict[str, np.ndarray], line_width_px: float) -> np.ndarray:
    """(H, W, 3) uint8 ``texture`` with the arms drawn over the torso (``arms``: side -> (H, W) bool, grown by
    the line width + 1 px to take their outlines) repainted from the torso's own colours: the nearest pixel of
    the torso (:func:`rig2wave.reconstruct.limbs.torso_quad` minus the arms, eroded by the line width so its
    outlines are no source), blurred (sigma ``_HIDDEN_BLUR_PX``). Never white, never the arm's colour: the torso
    completed behind the arms. Unchanged without arms or without torso pixels to copy."""
    from rig2wave.reconstruct.limbs import torso_quad

    out = np.array(texture[..., :3], np.uint8, copy=True)
    m = np.asarray(mask, bool)
    if not arms:
        return out
    grow = disk(float(line_width_px) + 1.0)
    region = (cv2.dilate(np.logical_or.reduce(list(arms.values())).astype(np.uint8), grow) > 0) & m
    torso = torso_quad(m, joints2d) & ~region
    src = cv2.erode(torso.astype(np.uint8), disk(max(1.0, float(line_width_px)))) > 0
    if src.sum() < _MIN_SOURCE_PX:
        src = torso
    if src.sum() < _MIN_SOURCE_PX:
        return out
    _, (iy, ix) = ndimage.distance_transform_edt(~src, return_indices=True)
    filled = cv2.GaussianBlur(np.ascontiguousarray(out[iy, ix]), (0, 0), _HIDDEN_BLUR_PX)
    out[region] = filled[region]
    return out


# ---------------------------------------------------------------- hidden surfaces (issue 11)
#: Blur (px) of the nearest-pixel fill of hidden texels, hiding its streaks.
_HIDDEN_BLUR_PX = 2.0
#: Fewest visible pixels a part needs to be its own colour source (else the whole visible body is).
_MIN_SOURCE_PX = 16


def limb_groups(parents: np.ndarray, skin_joints: np.ndarray, skin_weights: np.ndarray) -> np.ndarray:
    """(V,) int32 part of every vertex: the limb its strongest skin joint belongs to.

    A limb is the chain that ends at a branching joint: from the joint, walk up while the parent has
    a single child; the group is the joint reached (its index), so an arm (shoulder .. hand), a leg,
    the neck and head, the spine and chest, and the root form one group each. parents: (J,) int, -1
    at the root; skin_joints / skin_weights: (V, K)."""
    parents = np.asarray(parents, np.int64)
    J = len(parents)
    children = np.bincount(parents[parents >= 0], minlength=J)
    group = np.arange(J)
    for j in range(J):
        a = j
        while parents[a] >= 0 and children[parents[a]] < 2:
            a = int(parents[a])
        group[j] = a
    sj = np.asarray(skin_joints, np.int64)
    strongest = sj[np.arange(len(sj)), np.argmax(np.asarray(skin_weights), axis=1)]
    return group[strongest].astype(np.int32)


def splat_labels(shape: tuple[int, int], px: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(H, W) int32 label of every pixel: that of the nearest splatted point. px: (N, 2) pixel
    (x, y); labels: (N,) int >= 0. All -1 when no point falls inside the image."""
    H, W = shape
    out = np.full(shape, -1, np.int32)
    ij = np.round(np.asarray(px, np.float64)).astype(np.int64)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < W) & (ij[:, 1] >= 0) & (ij[:, 1] < H)
    if not ok.any():
        return out
    out[ij[ok, 1], ij[ok, 0]] = np.asarray(labels)[ok]
    _, (iy, ix) = ndimage.distance_transform_edt(out < 0, return_indices=True)
    return out[iy, ix]


def inpaint_by_label(texture: np.ndarray, labels: np.ndarray, hidden: np.ndarray, source: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 ``texture`` whose ``hidden`` pixels take, per label, the colour of the nearest
    ``source`` pixel of the same label (blurred, sigma ``_HIDDEN_BLUR_PX``): every part is completed
    from its own visible colours. A label with fewer than ``_MIN_SOURCE_PX`` source pixels takes the
    nearest source pixel of any label. labels: (H, W) int; hidden, source: (H, W) bool."""
    out = np.array(texture[..., :3], np.uint8, copy=True)
    hidden, source = np.asarray(hidden, bool), np.asarray(source, bool)
    if not hidden.any() or source.sum() < _MIN_SOURCE_PX:
        return out
    for g in np.unique(labels[hidden]):
        src = source & (labels == g)
        if src.sum() < _MIN_SOURCE_PX:
            src = source
        _, (iy, ix) = ndimage.distance_transform_edt(~src, return_indices=True)
        filled = cv2.GaussianBlur(np.ascontiguousarray(out[iy, ix]), (0, 0), _HIDDEN_BLUR_PX)
        sel = hidden & (labels == g)
        out[sel] = filled[sel]
    return out


def hidden_surface_textures(image_nc: np.ndarray, mask: np.ndarray, hair_front: np.ndarray | None,
                            joints2d: dict[str, np.ndarray], line_width_px: float, pad_px: int,
                            framing: Framing, vertices: np.ndarray, normals: np.ndarray, group: np.ndarray,
                            image: np.ndarray | None = None,
                            arms: dict[str, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(front, back) textures of the body layer, (H, W, 3) uint8 each, with the surfaces the hair
    hides completed; None without hair (the body then samples the character's own textures).

    The drawing shows the hair where the body under it is hidden (the arm under long hair, the back
    under S_back^hair), so the body sampling the drawing there carries hair colour when it moves out.
    Here every hidden texel takes the colours of its own part: ``group`` (V,) labels the body's
    vertices (e.g. :func:`limb_groups`, the limbs they move with); the front-facing (n_z >= 0)
    vertices, splatted at their rest pixels, label the front texture (:func:`splat_labels`), the
    others the back. Front: :func:`front_texture` with S_front^hair inpainted per label from the visible
    body (:func:`inpaint_by_label`; sources eroded by the line width). Back: :func:`plain_back` of that completed
    front (no face, no arms across the torso; clothes continue round the body), with the back of the
    head (:func:`back_of_head`, the scalp, which moves with the head) in the hair colour of
    :func:`back_texture`, and the pixels under the hair (S_front^hair, S_back^hair) whose back part
    differs from the front's inpainted per back label. Elsewhere both equal the character's own
    textures.
    arms: side -> (H, W) bool arms drawn over the torso with their own surfaces (mesh parts >= 2): the body
    layer is the torso behind them, so its front there is the torso completed (:func:`fill_behind_arms`), with
    or without hair (without hair the rest is the character's own textures).
    vertices / normals: (V, 3) rest, metres, of the body layer only."""
    has_hair = hair_front is not None and np.asarray(hair_front).any()
    if not has_hair and not arms:
        return None
    mask = np.asarray(mask, bool)
    if not has_hair:
        front = fill_behind_arms(front_texture(image_nc, mask, None, line_width_px, image), mask, joints2d, arms,
                                 line_width_px)
        return pad_texture(front, mask, pad_px), pad_texture(plain_back(front, mask, joints2d), mask, pad_px)
    from rig2wave.reconstruct.hlm import back_hair_mask

    hair = np.asarray(hair_front, bool)
    drawn = front_texture(image_nc, mask, hair, line_width_px, image)
    if arms:
        drawn = np.where(hair[..., None], drawn, fill_behind_arms(drawn, mask, joints2d, arms, line_width_px))
    hair_back = back_hair_mask(hair)
    scalp = back_of_head(mask.shape, joints2d, hair, mask)
    # sources skip the outline band along the hair (lines the contour removal left)
    erode = disk(max(1.0, float(line_width_px)))
    px = framing.to_pixels(np.asarray(vertices))
    facing = np.asarray(normals)[:, 2] >= 0
    group = np.asarray(group)
    labels = [splat_labels(mask.shape, px[sel], group[sel]) if sel.any() else None for sel in (facing, ~facing)]
    front = drawn
    if labels[0] is not None:
        source = cv2.erode((mask & ~hair).astype(np.uint8), erode) > 0
        front = inpaint_by_label(drawn, labels[0], hair & mask, source)
    # the back repeats the completed front of the same part (clothes continue round the body) ...
    back = plain_back(front, mask, joints2d)
    back[scalp] = back_texture(drawn, mask, hair, hair_back, joints2d, line_width_px)[scalp]
    if labels[1] is not None:
        # ... and where another part lies behind, that part's own colours
        other = (hair | hair_back) & mask & ~scalp
        if labels[0] is not None:
            other &= labels[1] != labels[0]
        source = cv2.erode((mask & ~other & ~scalp).astype(np.uint8), erode) > 0
        back = inpaint_by_label(back, labels[1], other, source)
    out = [pad_texture(front, mask, pad_px), pad_texture(back, mask, pad_px)]
    return out[0], out[1]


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


def character_body_textures(image_nc: np.ndarray, drawing, mesh, parents: np.ndarray, skin_joints: np.ndarray,
                            skin_weights: np.ndarray, framing: Framing, pad_px: int,
                            image: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`hidden_surface_textures` of a rigged character: the body layer (``mesh.part == 0``) of
    ``mesh`` (domain.Mesh), grouped by :func:`limb_groups` of its skin; ``drawing`` the prepared
    domain.Drawing (mask, hair, joints, line width); the arms over the torso are those of
    :func:`rig2wave.reconstruct.limbs.arms_in_front` that have their own mesh part; None without hair or such arms."""
    from rig2wave.reconstruct.limbs import LIMB_PARTS, arms_in_front

    part = np.asarray(mesh.part)
    body = part == 0
    arms = {k: v for k, v in arms_in_front(drawing.mask, drawing.joints2d, np.asarray(drawing.image)[..., :3],
                                                   drawing.hair_front, drawing.contour_mask,
                                                   float(drawing.line_width_px)).items() if (part == LIMB_PARTS[k]).any()}
    group = limb_groups(parents, np.asarray(skin_joints)[body], np.asarray(skin_weights)[body])
    return hidden_surface_textures(np.asarray(image_nc)[..., :3], drawing.mask, drawing.hair_front, drawing.joints2d,
                                   float(drawing.line_width_px), pad_px, framing, mesh.vertices[body],
                                   mesh.vertex_normals()[body], group, image=image, arms=arms)
