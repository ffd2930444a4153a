"""Single-drawing reconstruction: silhouette inflation into an implicit field, Hair Layering
Modeling as CSG, marching cubes, textures and SDI weights.

Inflation (half-thickness t of the surface above the mid-plane z = 0, in px): the union of
the maximal inscribed balls of the silhouette, t(p)^2 = max_q (D(q)^2 - |p - q|^2) with D the
distance to the silhouette boundary. A disc of radius R becomes a sphere of radius R; a limb
of half-width a gets a round cross-section of radius a (Poisson inflation would make it
sqrt(2) a). Then t <- cap * tanh(depth_scale * t / cap) and a light Gaussian smoothing.
The implicit field is F(x, y, z) = max(|z| - t(x, y), sd(x, y)), sd the 2D signed distance of
the silhouette: negative inside, its zero set is a closed surface whose front projection is
the silhouette.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from rig2wave.domain import CHARACTER_HEIGHT_M, FIRST_LIMB_PART, Drawing, Framing, Mesh
from rig2wave.errors import InputError
from rig2wave.reconstruct import hlm, limbs
from rig2wave.reconstruct.config import ReconstructConfig
from rig2wave.reconstruct.fields import Grid, ball_union_half_thickness, grid_around, shape_thickness, signed_distance
from rig2wave.reconstruct.surface import extract_surface, orient_outward
from rig2wave.reconstruct.texture import back_project_sdi, surface_textures

#: Hair pixels outside the foreground tolerated (anti-aliasing) before the hair mask is refused.
_HAIR_OUTSIDE_TOLERANCE = 0.05
#: Smallest inscribed radius (px) a silhouette needs to be inflated.
_MIN_RADIUS_PX = 1.5


@dataclass
class Reconstruction:
    """Output of the reconstruction stage.

    mesh: body (part 0) then hair (part 1) vertices, each layer closed components, metres.
    framing: pixel <-> world map of the drawing. texture_front / texture_back: (H, W, 3) uint8,
    both indexed with the drawing's (x, y). sdi_weight: (V,) float32 in [0, 1].
    meta: plain-JSON figures of the run (timings in s, grid size, vertex counts, notes).
    body_mask / hair_back_mask: (H, W) bool completed S_front^body and S_back^hair used by
    Hair Layering Modeling (None without hair).
    arm_masks: side -> (H, W) bool pixels of an arm drawn over the torso that got its own surface (mesh part
    ``limbs.LIMB_PARTS[side]``, in front of the torso); empty when no arm lies over the body.
    """

    mesh: Mesh
    framing: Framing
    texture_front: np.ndarray
    texture_back: np.ndarray
    sdi_weight: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    body_mask: np.ndarray | None = None
    hair_back_mask: np.ndarray | None = None
    arm_masks: dict[str, np.ndarray] = field(default_factory=dict)


def framing_from_mask(mask: np.ndarray) -> Framing:
    """World framing of a silhouette: height CHARACTER_HEIGHT_M, feet (the bottom edge of the
    lowest foreground pixel) at y = 0, horizontally centred on the bounding box."""
    ys, xs = np.nonzero(mask)
    height_px = float(ys.max() - ys.min() + 1)
    origin = (0.5 * (float(xs.min()) + float(xs.max())), float(ys.max()) + 0.5)
    return Framing(image_size=tuple(int(s) for s in mask.shape), origin_px=origin,
                   metres_per_px=CHARACTER_HEIGHT_M / height_px)


def _check_drawing(drawing: Drawing) -> tuple[np.ndarray, np.ndarray | None, list[str]]:
    src = drawing.source or "the drawing"
    mask = np.asarray(drawing.mask, bool)
    if mask.ndim != 2:
        raise InputError(f"mask of {src} has shape {mask.shape}; it must be a 2D (H, W) mask")
    H, W = mask.shape
    n = int(mask.sum())
    if n == 0:
        raise InputError(f"the foreground mask of {src} is empty; give a mask with the character in white")
    if n == mask.size:
        raise InputError(f"the foreground mask of {src} covers the whole image; give a mask with the "
                         f"background in black")
    for name in ("image_nc", "hair_front", "hair_right", "sdi_front", "sdi_back"):
        arr = getattr(drawing, name)
        if arr is not None and tuple(np.shape(arr)[:2]) != (H, W):
            raise InputError(f"{name} of {src} is {np.shape(arr)[1]}x{np.shape(arr)[0]} pixels but the mask is "
                             f"{W}x{H}; give masks of the drawing's size")
    notes: list[str] = []
    hair = None
    if drawing.hair_front is not None:
        hair = np.asarray(drawing.hair_front, bool)
        if hair.any():
            outside = float((hair & ~mask).sum()) / float(hair.sum())
            if outside > _HAIR_OUTSIDE_TOLERANCE:
                raise InputError(f"{outside:.0%} of the hair mask of {src} lies outside the character's "
                                 f"foreground; the hair mask must mark hair pixels of the drawing only")
            if outside > 0:
                notes.append(f"{outside:.1%} of the hair mask outside the foreground ignored")
            hair = hair & mask
            if hair.sum() == mask.sum():
                raise InputError(f"the hair mask of {src} covers the whole character; it must mark the hair only")
        else:
            hair = None
    return mask, hair, notes


def _thickness(sd_grid: np.ndarray, grid: Grid, cfg: ReconstructConfig, cap_px: float) -> np.ndarray:
    D = np.maximum(-sd_grid, 0.0)
    t = ball_union_half_thickness(D, grid.step)
    t = shape_thickness(t, cfg.depth_scale, cap_px)
    if cfg.smooth_sigma_vox > 0:
        t = ndimage.gaussian_filter(t, cfg.smooth_sigma_vox)
    # Within one voxel of the rim keep t >= D (true of the unscaled ball union), so on the
    # mid-plane F = sd there and marching cubes puts the rim exactly on the silhouette.
    return np.maximum(t, np.minimum(D, grid.step))


def _extrude(sd2: np.ndarray) -> np.ndarray:
    return sd2[:, :, None]


def reconstruct(drawing: Drawing, cfg: ReconstructConfig | None = None) -> Reconstruction:
    """Reconstruct a closed, layered, textured mesh from one prepared drawing.

    Body and hair are inflated into implicit fields on one voxel grid (``grid_resolution``
    voxels along the character's longer side), separated by Hair Layering Modeling when the
    drawing has a hair mask, and meshed by marching cubes. See the module docs.
    """
    cfg = (cfg or ReconstructConfig()).validate()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    mask, hair, notes = _check_drawing(drawing)
    framing = framing_from_mask(mask)
    height_px = CHARACTER_HEIGHT_M / framing.metres_per_px
    cap_px = cfg.thickness_cap * height_px
    src = drawing.source or "the drawing"

    grid = grid_around(mask, cfg.grid_resolution, 0.0)
    sd_all = grid.sample_image(signed_distance(mask))
    if float(-sd_all.min()) < max(_MIN_RADIUS_PX, 0.75 * grid.step):
        raise InputError(f"the silhouette of {src} is too thin to inflate (widest part about "
                         f"{2 * max(float(-sd_all.min()), 0):.1f} px); give a filled mask, not an outline")
    t_all = _thickness(sd_all, grid, cfg, cap_px)
    timings["fields_2d"] = time.perf_counter() - t0

    layers: list[tuple[int, np.ndarray, Grid]] = []
    body_mask = mask
    hair_back = None
    arms = limbs.arms_in_front(mask, drawing.joints2d, np.asarray(drawing.image)[..., :3], hair,
                               drawing.contour_mask, float(drawing.line_width_px)) if cfg.separate_arms else {}
    off_torso = np.zeros_like(mask)
    if arms:  # the arms' parts off the torso belong to the arms' own surfaces, not to the body
        torso = limbs.torso_quad(mask, drawing.joints2d)
        for arm in arms.values():
            off_torso |= arm & ~torso
    if hair is None:
        sd_b, t_b = sd_all, t_all
        if off_torso.any():
            sd_b = grid.sample_image(signed_distance(mask & ~off_torso))
            t_b = _thickness(sd_b, grid, cfg, cap_px)
        arm_fields = _arm_fields(arms, t_b, grid, cfg, cap_px)
        z_half = max([float(t_all.max())] + [float(c.max() + t.max()) for _, _, t, c in arm_fields]) + grid.step
        grid = grid_around(mask, cfg.grid_resolution, z_half)
        z = grid.zs[None, None, :]
        F_body = np.maximum(np.abs(z) - t_b[:, :, None], _extrude(sd_b))
        layers.append((0, F_body, grid))
    else:
        t1 = time.perf_counter()
        tau = cfg.hair_thickness * height_px
        body_mask = hlm.complete_body(mask, hair, drawing.joints2d, cfg.body_close * height_px, tau + grid.step)
        if body_mask.sum() == 0:
            raise InputError(f"nothing of {src} is left as body once the hair mask is removed; check the hair mask")
        hair_back = hlm.back_hair_mask(hair)
        body_mask = body_mask & ~off_torso
        sd_body = grid.sample_image(signed_distance(body_mask))
        t_body = _thickness(sd_body, grid, cfg, cap_px)
        arm_fields = _arm_fields(arms, t_body, grid, cfg, cap_px)
        z_half = max([float(t_all.max()), float(t_body.max()) + tau]
                     + [float(c.max() + t.max()) for _, _, t, c in arm_fields]) + grid.step
        grid = grid_around(mask, cfg.grid_resolution, z_half)
        z = grid.zs[None, None, :]
        F_all = np.maximum(np.abs(z) - t_all[:, :, None], _extrude(sd_all))
        F_body = np.maximum(np.abs(z) - t_body[:, :, None], _extrude(sd_body))
        # I: the whole character, the body grown by the hair shell, inside the foreground's extrusion.
        I = np.maximum(np.minimum(F_all, F_body - tau), _extrude(sd_all))
        sd_hf = _extrude(grid.sample_image(signed_distance(hair)))
        sd_hb = _extrude(grid.sample_image(signed_distance(hair_back)))
        if drawing.hair_right is not None:
            ox = framing.origin_px[0]  # z is in px here: column = origin_x - z_px
            sd_hr = grid.sample_side_image(signed_distance(np.asarray(drawing.hair_right, bool)),
                                           lambda zpx: ox - zpx)[:, None, :]
        else:
            sd_hr = z  # derived S_right^hair: the back half, z < 0
        # S_hair = S_front^hair ∪ (S_back^hair ∩ S_right^hair) as signed distances (union = min, ∩ = max).
        D_hair = np.minimum(sd_hf, np.maximum(sd_hb, sd_hr))
        gap = cfg.hair_gap_vox * grid.step
        F_hair = np.maximum(I, D_hair)
        y_chin = hlm.chin_row(drawing.joints2d, hair, body_mask)
        if y_chin is not None and drawing.hair_right is None:
            # derived right view, below the chin: a sheet behind the back (+ hair drawn over the body)
            lower = grid.ys > y_chin
            zc = hlm.hanging_sheet_depth(t_body, tau, gap, grid.step)[lower][:, None, None]
            sd_hang = _extrude(grid.sample_image(signed_distance(hair | hair_back))[lower])
            sheet = np.maximum(np.maximum(np.abs(z - zc) - 0.5 * tau, sd_hang), _extrude(sd_all[lower]))
            over = np.maximum(np.maximum(I[lower], -z), _extrude(grid.sample_image(signed_distance(hair & body_mask))[lower]))
            F_hair[lower] = np.minimum(sheet, over)
        F_hair = np.maximum(F_hair, gap - F_body)
        for _, sd_a, t_a, c_a in arm_fields:  # hair stays out of the arms in front
            F_hair = np.maximum(F_hair, gap - np.maximum(np.abs(z - c_a[:, :, None]) - t_a[:, :, None], _extrude(sd_a)))
        layers.append((0, F_body, grid))
        layers.append((1, F_hair, grid))
        timings["hlm"] = time.perf_counter() - t1

    z = grid.zs[None, None, :]
    for part, sd_a, t_a, c_a in arm_fields:  # each arm drawn over the torso: its own tube in front of it
        layers.append((part, np.maximum(np.abs(z - c_a[:, :, None]) - t_a[:, :, None], _extrude(sd_a)), grid))
    t2 = time.perf_counter()
    verts_list, faces_list, part_list = [], [], []
    offset = 0
    for part, F, g in layers:
        v_px, f = extract_surface(F, g, cfg.min_component_faces)
        if len(f) == 0:
            if part == 0:
                raise InputError(f"the body of {src} produced no surface at grid_resolution="
                                 f"{cfg.grid_resolution}; raise reconstruct.grid_resolution")
            notes.append("the hair layer produced no surface (too thin at this resolution)" if part == 1 else
                         f"an arm over the body (part {part}) produced no surface (too thin at this resolution)")
            continue
        xy = framing.to_world(v_px[:, :2])
        v = np.concatenate([xy, (v_px[:, 2:3] * framing.metres_per_px).astype(np.float32)], axis=1)
        f = orient_outward(v, f)
        verts_list.append(v)
        faces_list.append(f + offset)
        part_list.append(np.full(len(v), part, np.uint8))
        offset += len(v)
    mesh = Mesh(np.concatenate(verts_list), np.concatenate(faces_list), np.concatenate(part_list))
    timings["marching_cubes"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    image_nc = np.asarray(drawing.image_nc)[..., :3]
    texture_front, texture_back = surface_textures(image_nc, mask, hair, hair_back, drawing.joints2d,
                                                   float(drawing.line_width_px), cfg.texture_pad_px,
                                                   image=np.asarray(drawing.image)[..., :3])
    sdi = back_project_sdi(mesh.vertices, mesh.vertex_normals(), framing,
                           None if drawing.sdi_front is None else np.asarray(drawing.sdi_front, bool),
                           None if drawing.sdi_back is None else np.asarray(drawing.sdi_back, bool),
                           mask, cfg.sdi_dilate_px)
    timings["textures_sdi"] = time.perf_counter() - t3
    meta = {
        "timings_s": timings,
        "grid": [grid.ny, grid.nx, grid.nz],
        "voxel_px": float(grid.step),
        "vertices": {"body": int((mesh.part == 0).sum()), "hair": int((mesh.part == 1).sum()),
                     "arms_in_front": int((mesh.part >= FIRST_LIMB_PART).sum())},
        "faces": int(len(mesh.faces)),
        "hlm": hair is not None,
        "hair_right": "given" if drawing.hair_right is not None else ("derived" if hair is not None else None),
        "notes": notes,
    }
    return Reconstruction(mesh, framing, texture_front, texture_back, sdi, meta,
                          body_mask=body_mask if hair is not None else None, hair_back_mask=hair_back,
                          arm_masks=arms)


def _arm_fields(arms: dict[str, np.ndarray], t_body: np.ndarray, grid: Grid, cfg: ReconstructConfig,
                cap_px: float) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """(part, sd (ny, nx), half-thickness t (ny, nx), axis depth c (ny, nx)) of every arm drawn over the body
    (:func:`limbs.arms_in_front`), px on ``grid``: a round tube (the arm's own ball-union inflation) whose axis
    lies in front of the torso's surface (:func:`limbs.arm_centre_depth`); the left arm (drawn over the right
    where they cross) rises over the right one."""
    out = []
    gap = max(cfg.hair_gap_vox, 1.0) * grid.step
    below = None
    for side in ("right", "left"):
        if side not in arms:
            continue
        sd_a = grid.sample_image(signed_distance(arms[side]))
        t_a = _thickness(sd_a, grid, cfg, cap_px)
        c_a = limbs.arm_centre_depth(t_body, t_a, gap, grid.step, below)
        out.append((limbs.LIMB_PARTS[side], sd_a, t_a, c_a))
        below = sd_a < 0 if below is None else below | (sd_a < 0)
    return out
