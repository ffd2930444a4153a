"""``edit``: propagate an edit of the reference drawing to every frame of an animation (the paper's
Applications section: "users can locally erase and repaint on the reference image, and the system
updates the SDI mask sequence accordingly ... without regenerating the 3D geometry").

One loop (:func:`edit_animation`):

1. edit mask E (H, W) bool in the drawing's pixels: where the edited drawing differs from the
   character's reference I_ref (largest channel difference > ``EditConfig.tolerance``, specks below
   ``min_area_px`` dropped), united with an optional painted mask;
2. the contour-free image I_nc and the contour mask are recomputed inside E grown by the inpainting
   reach (rig2wave.drawing.contours), the front/back textures re-derived with the build's rules
   (rig2wave.reconstruct.texture); only texels whose derived value changed are replaced, so every
   other texel of the character stays bit-identical;
3. the changed texels (front and back separately) are back-projected onto the rest surface exactly
   like the SDI masks (``back_project_sdi``), giving the per-vertex edit weight w_edit (V,);
4. the animation is re-rendered on the *same* geometry, rig, motion, dynamics and camera with the new
   textures; its mask sequence M is rendered from max(sdi_weight, w_edit) (M = SDI ∪ edit), so
   ``refine`` regenerates the edited regions; the dynamics still use the SDI weight alone.

Edited pixels outside the rest silhouette (shape edits) cannot be carried by the surface: they are
listed in the report as needing ``refine`` (with their bounding box) and kept in OUT/edit/.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rig2wave.config import check_range, from_dict, validate
from rig2wave.domain import Character, Drawing
from rig2wave.errors import InputError
from rig2wave.io.files import read_image

#: Files written into OUT/edit/ besides the re-rendered animation.
EDIT_FILES = ("drawing.png", "edit_mask.png", "outside_silhouette.png", "edit_weight.npy", "edit.json")

#: Rest normals with |n_z| below this lie near the front/back seam and take both sides' edits.
SEAM_NZ = 0.35


@dataclass
class EditConfig:
    """tolerance: largest RGB channel difference (0..255) still counted as unchanged; min_area_px:
    8-connected difference specks smaller than this are noise; dilate_px: the changed texels are grown by
    this much plus the mesh's edge length (95th percentile, px) before back-projection, so every
    pixel that shows a changed texel is inside M."""

    tolerance: int = 24
    min_area_px: int = 4
    dilate_px: int = 1

    def validate(self) -> None:
        check_range("edit", "tolerance", self.tolerance, 0, 254)
        check_range("edit", "min_area_px", self.min_area_px, 1, 10_000)
        check_range("edit", "dilate_px", self.dilate_px, 0, 32)


# ------------------------------------------------------------------------------------ pure parts
def difference_mask(original: np.ndarray, edited: np.ndarray, tolerance: int, min_area_px: int) -> np.ndarray:
    """(H, W) bool: max_c |edited - original| > tolerance, without 8-connected specks smaller than
    ``min_area_px``. Both (H, W, 3) uint8."""
    d = np.abs(edited.astype(np.int16) - original.astype(np.int16)).max(axis=2) > tolerance
    if min_area_px > 1 and d.any():
        n, lab, stats, _ = cv2.connectedComponentsWithStats(d.astype(np.uint8), connectivity=8)
        small = stats[:, cv2.CC_STAT_AREA] < min_area_px
        small[0] = False
        d &= ~small[lab]
    return d


def grow(mask: np.ndarray, radius: int) -> np.ndarray:
    """(H, W) bool dilated by a disc of ``radius`` px."""
    if radius <= 0 or not mask.any():
        return mask.copy()
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(mask.astype(np.uint8), k) > 0


def bbox(mask: np.ndarray) -> list[int] | None:
    """[x0, y0, x1, y1] (inclusive) of a bool mask, None when empty."""
    ys, xs = np.nonzero(mask)
    return None if len(xs) == 0 else [int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())]


def derived_textures(image_nc: np.ndarray, drawing: Drawing, pad_px: int) -> tuple[np.ndarray, np.ndarray]:
    """The build's front and back textures (H, W, 3) uint8 derived from an I_nc (the rules of
    rig2wave.reconstruct.texture.surface_textures, as rig2wave.reconstruct.single_view uses them)."""
    from rig2wave.reconstruct.hlm import back_hair_mask
    from rig2wave.reconstruct.texture import surface_textures

    mask = np.asarray(drawing.mask, bool)
    hair = None if drawing.hair_front is None else np.asarray(drawing.hair_front, bool)
    hair_back = back_hair_mask(hair) if hair is not None and hair.any() else None
    return surface_textures(image_nc, mask, hair, hair_back, drawing.joints2d, float(drawing.line_width_px), pad_px)


def derived_body_textures(image_nc: np.ndarray, character: Character, pad_px: int) -> tuple[np.ndarray, np.ndarray]:
    """The build's body-layer textures (rig2wave.reconstruct.texture.character_body_textures) derived from
    an I_nc; the character's own when it has no hair."""
    from rig2wave.reconstruct.texture import character_body_textures

    out = character_body_textures(image_nc, character.drawing, character.mesh, character.skeleton.parents,
                                  character.skin_joints, character.skin_weights, character.framing, pad_px)
    return out if out is not None else (character.texture_body_front, character.texture_body_back)


def edge_length_px(character: Character, q: float = 95.0) -> float:
    """The ``q``-th percentile of the rest mesh's edge lengths in drawing pixels."""
    v, f = character.mesh.vertices, character.mesh.faces
    if len(f) == 0:
        return 0.0
    e = np.linalg.norm(v[f[:, [1, 2, 0]]] - v[f], axis=2)
    return float(np.percentile(e, q)) / float(character.framing.metres_per_px)


@dataclass
class Edit:
    """The outcome of :func:`edit_character`: the re-textured character (same mesh, rig and
    sdi_weight), the edit weight w_edit (V,) float32 in [0, 1], and the drawing-space masks
    (H, W) bool: E (edited pixels), E inside / outside the silhouette, changed front / back texels."""

    character: Character
    edit_weight: np.ndarray
    edited: np.ndarray
    inside: np.ndarray
    outside: np.ndarray
    front_changed: np.ndarray
    back_changed: np.ndarray
    image: np.ndarray

    def report(self) -> dict:
        n_out = int(self.outside.sum())
        return {
            "edited_px": int(self.edited.sum()), "inside_silhouette_px": int(self.inside.sum()),
            "outside_silhouette_px": n_out, "edited_bbox": bbox(self.edited),
            "front_texels_changed": int(self.front_changed.sum()), "back_texels_changed": int(self.back_changed.sum()),
            "edit_vertices": int((self.edit_weight >= 0.5).sum()),
            "needs_refine": ([{"what": "shape edit outside the rest silhouette (the surface cannot carry it)",
                               "pixels": n_out, "bbox": bbox(self.outside)}] if n_out else []),
        }


def edit_character(character: Character, edited_rgb: np.ndarray, painted: np.ndarray | None,
                   cfg: EditConfig) -> Edit:
    """Re-texture ``character`` from an edited reference drawing (H, W, 3) uint8 on white (same size
    as the character's drawing) and an optional painted edit mask (H, W) bool; see the module doc."""
    from rig2wave.drawing import DrawingConfig
    from rig2wave.drawing.contours import detect_contours, max_line_width, remove_contours
    from rig2wave.reconstruct import ReconstructConfig
    from rig2wave.reconstruct.texture import back_project_sdi

    cfg = validate(cfg)
    d = character.drawing
    if d is None:
        raise InputError("the animation's character has no drawing (built from data, not a drawing); "
                         "edit propagation needs the reference drawing")
    dcfg = from_dict(DrawingConfig, {k: v for k, v in character.config.get("drawing", {}).items()
                                     if k in {f.name for f in dataclasses.fields(DrawingConfig)}}, "drawing")
    rcfg = from_dict(ReconstructConfig, {k: v for k, v in character.config.get("reconstruct", {}).items()
                                         if k in {f.name for f in dataclasses.fields(ReconstructConfig)}},
                     "reconstruct")
    mask = np.asarray(d.mask, bool)
    E = difference_mask(d.image[..., :3], edited_rgb, int(cfg.tolerance), int(cfg.min_area_px))
    if painted is not None:
        E |= painted
    inside, outside = E & mask, E & ~mask
    # the drawing inside the silhouette takes the edit; outside stays paper (white), as prepare_drawing does
    image = np.array(d.image[..., :3], np.uint8, copy=True)
    image[inside] = edited_rgb[inside]
    # contours and I_nc recomputed within the inpainting's reach of the edit
    reach = grow(inside, int(dcfg.inpaint_radius_px) + 2 * int(np.ceil(d.line_width_px)) + 2)
    width = dcfg.line_max_width_px or int(np.clip(round(1.5 * d.line_width_px) + 2, 5, max_line_width(image.shape)))
    contour = np.asarray(d.contour_mask, bool).copy()
    if inside.any():
        new_contour = detect_contours(image, mask, width, dcfg.line_min_darkness, color_tol=dcfg.line_color_tol)
        contour[reach] = new_contour[reach]
        nc_full = remove_contours(image, mask, contour, int(dcfg.inpaint_radius_px),
                                  dilate_px=1 + int(d.line_width_px // 8))
        image_nc = np.array(d.image_nc[..., :3], np.uint8, copy=True)
        image_nc[reach] = nc_full[reach]
    else:
        image_nc = np.array(d.image_nc[..., :3], np.uint8, copy=True)
    # texture deltas: only texels whose derived value changed are replaced in the stored textures
    old_f, old_b = derived_textures(np.asarray(d.image_nc)[..., :3], d, int(rcfg.texture_pad_px))
    new_f, new_b = derived_textures(image_nc, d, int(rcfg.texture_pad_px))
    front_changed = (old_f != new_f).any(axis=2)
    back_changed = (old_b != new_b).any(axis=2)
    tex_f = np.array(character.texture_front, copy=True)
    tex_b = np.array(character.texture_back, copy=True)
    tex_f[front_changed] = new_f[front_changed]
    tex_b[back_changed] = new_b[back_changed]
    # the body layer's own textures (the surfaces under the hair completed) take their deltas too
    body_tex, body_changed = {}, [np.zeros_like(front_changed), np.zeros_like(back_changed)]
    if character.texture_body_front is not None and character.texture_body_back is not None:
        old_body = derived_body_textures(np.asarray(d.image_nc)[..., :3], character, int(rcfg.texture_pad_px))
        new_body = derived_body_textures(image_nc, character, int(rcfg.texture_pad_px))
        for k, (key, old, new) in enumerate(zip(("texture_body_front", "texture_body_back"), old_body, new_body)):
            body_changed[k] = (old != new).any(axis=2)
            body_tex[key] = np.array(getattr(character, key), copy=True)
            body_tex[key][body_changed[k]] = new[body_changed[k]]
    # what the front of the surface shows changes where the texture or the interior lines change
    front_edit = front_changed | body_changed[0] | inside | (contour != np.asarray(d.contour_mask, bool))
    # a triangle whose texels changed must reach w >= 0.5 at its pixels: grow by the mesh's edge length
    mesh = character.mesh
    r = int(cfg.dilate_px) + int(np.ceil(edge_length_px(character)))
    # and a triangle across the front/back seam draws fragments of both sides: near the seam
    # (|n_z| < SEAM_NZ) a vertex takes the front and the back edit
    n = mesh.vertex_normals()
    lift = np.array([0.0, 0.0, SEAM_NZ], np.float32)
    w_edit = np.maximum(
        back_project_sdi(mesh.vertices, n + lift, character.framing, grow(front_edit, r), None, mask, r),
        back_project_sdi(mesh.vertices, n - lift, character.framing, None, grow(back_changed | body_changed[1], r),
                         mask, r))
    drawing = dataclasses.replace(d, image=image, image_nc=image_nc, contour_mask=contour)
    edited_char = dataclasses.replace(character, texture_front=tex_f, texture_back=tex_b, drawing=drawing, **body_tex,
                                      meta={**character.meta, "edited": True})
    return Edit(edited_char, w_edit.astype(np.float32), E, inside, outside, front_changed, back_changed,
                np.asarray(edited_rgb, np.uint8))


# ------------------------------------------------------------------------------------ the command
def read_edited_drawing(path: str | Path, shape: tuple[int, int], what: str = "edited drawing") -> np.ndarray:
    """The edited drawing as (H, W, 3) uint8 on white; InputError unless it has the drawing's size."""
    from rig2wave.drawing.foreground import composite_on_white

    img = read_image(path, what=what)
    rgb, _ = composite_on_white(img)
    if rgb.shape[:2] != tuple(shape):
        raise InputError(f"{what} '{path}' is {rgb.shape[1]}x{rgb.shape[0]} pixels but the character's drawing is "
                         f"{shape[1]}x{shape[0]}; edit ANIMATION/character/image.png (the reference in the "
                         f"drawing's own pixels) and pass that")
    return rgb


def read_painted_mask(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """An optional painted edit mask (255 = edited) of the drawing's size, as (H, W) bool."""
    img = read_image(path, mode="L", what="edit mask")
    if img.shape != tuple(shape):
        raise InputError(f"edit mask '{path}' is {img.shape[1]}x{img.shape[0]} pixels but the drawing is "
                         f"{shape[1]}x{shape[0]}; paint it on ANIMATION/character/image.png's grid")
    return img > 127


def read_animation(anim_dir: str | Path) -> tuple[dict, Path]:
    """run.json of an animation folder written by ``animate`` (or ``edit``) and its character folder."""
    anim_dir = Path(anim_dir)
    fix = "give a folder written by 'rig2wave animate'"
    if not anim_dir.is_dir():
        raise InputError(f"animation folder '{anim_dir}' does not exist; {fix}")
    try:
        run = json.loads((anim_dir / "run.json").read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"'{anim_dir / 'run.json'}' cannot be read ({type(exc).__name__}); {fix}") from None
    if not isinstance(run, dict) or run.get("command") != "animate" or not isinstance(run.get("config"), dict):
        raise InputError(f"'{anim_dir}' is not an animation folder (its run.json is not from 'animate'); {fix}")
    if not (anim_dir / "character").is_dir():
        raise InputError(f"'{anim_dir / 'character'}' is missing; {fix}")
    return run, anim_dir / "character"


def drawing_to_reference(framing, camera: dict) -> np.ndarray | None:
    """(2, 3) affine map drawing pixels -> pixels of guidance/ref (the rest pose seen by frame 0's camera),
    for the orthographic front camera; None for any other (perspective, orbit, elevation)."""
    az = camera.get("azimuth_deg") or [0.0]
    if camera.get("projection") != "orthographic" or abs(float(az[0])) > 1e-6 or \
            abs(float(camera.get("elevation_deg", 0.0))) > 1e-6:
        return None
    W, H = int(camera["width"]), int(camera["height"])
    half_h = float(camera["view_height_m"]) / 2
    half_w = half_h * W / H
    cx, cy = float(camera["center"][0]), float(camera["center"][1])
    m, (ox, oy) = float(framing.metres_per_px), (float(v) for v in framing.origin_px)
    ax, ay = m / half_w * W / 2, m / half_h * H / 2  # px per drawing px
    return np.array([[ax, 0.0, (-ox * m - cx) / half_w * W / 2 + W / 2 - 0.5],
                     [0.0, ay, (1 - (oy * m - cy) / half_h) / 2 * H - 0.5]], np.float64)


def composite_outside(stage: Path, framing, ed: "Edit") -> bool:
    """Paint the edited pixels outside the rest silhouette (shape edits) into guidance/ref/image.png and
    image_nc.png, so ``refine`` sees the edited reference; False when the camera is not the front one."""
    from rig2wave.io.files import write_image

    meta = json.loads((stage / "guidance" / "meta.json").read_text()) if (stage / "guidance" / "meta.json").is_file() \
        else None
    ref = stage / "guidance" / "ref"
    A = None if meta is None else drawing_to_reference(framing, meta["camera"])
    if A is None:
        return False
    W, H = int(meta["camera"]["width"]), int(meta["camera"]["height"])
    rgb = cv2.warpAffine(ed.image, A, (W, H), flags=cv2.INTER_LINEAR, borderValue=(255, 255, 255))
    sel = cv2.warpAffine(ed.outside.astype(np.float32), A, (W, H), flags=cv2.INTER_LINEAR) >= 0.5
    for name in ("image.png", "image_nc.png"):
        img = np.array(__import__("PIL.Image", fromlist=["Image"]).open(ref / name).convert("RGB"))
        img[sel] = rgb[sel]
        write_image(ref / name, img)
    return True


def edit_animation(anim_dir: str | Path, edited: str | Path, out_dir: str | Path, painted: str | Path | None = None,
                   cfg: EditConfig | None = None, motion: str | Path | None = None, timings=None) -> tuple[Path, dict]:
    """Write the edited animation folder ``out_dir`` (the layout of docs/conventions.md, plus edit/ with
    the edited drawing, the edit mask, the pixels outside the silhouette and edit.json) from the
    animation ``anim_dir`` and an edited reference drawing. Returns (out_dir, report)."""
    from rig2wave.animate import AnimateConfig, animate
    from rig2wave.build import load_character
    from rig2wave.io.files import check_out_dir, write_image, write_json
    from rig2wave.motion import list_motions
    from rig2wave.runtime import Timings

    cfg = validate(cfg or EditConfig())
    timings = timings or Timings()
    run, char_dir = read_animation(anim_dir)
    check_out_dir(out_dir, protect=[anim_dir, edited] + ([painted] if painted else []))
    with timings("load"):
        character = load_character(char_dir)
        if character.drawing is None:
            raise InputError(f"the character in '{char_dir}' has no drawing; edit propagation needs it")
        shape = character.drawing.image.shape[:2]
        rgb = read_edited_drawing(edited, shape)
        painted_mask = None if painted is None else read_painted_mask(painted, shape)
    acfg = from_dict(AnimateConfig, run["config"], where=f"{anim_dir}/run.json config")
    src = motion if motion is not None else (run.get("inputs") or {}).get("motion_arg") \
        or (run.get("motion") or {}).get("source")
    if src is None or not (Path(str(src)).is_file() or str(src) in dict(list_motions())):
        raise InputError(f"the motion of '{anim_dir}' ({src!r}) is neither a built-in motion nor an existing BVH "
                         f"file; pass it with --motion")
    with timings("edit"):
        ed = edit_character(character, rgb, painted_mask, cfg)
    if not ed.edited.any():
        raise InputError(f"'{edited}' does not differ from the reference drawing (tolerance {cfg.tolerance}); "
                         f"edit ANIMATION/character/image.png or paint an edit mask")
    report = ed.report()
    sdi = character.sdi_weight if character.sdi_weight is not None else np.zeros(character.mesh.num_vertices,
                                                                                  np.float32)
    previous = Path(anim_dir) / "edit" / "edit_weight.npy"  # edits accumulate: earlier ones still need refine
    w_edit = ed.edit_weight
    if previous.is_file():
        try:
            prev = np.load(previous, allow_pickle=False)
            if prev.shape == w_edit.shape:
                w_edit = np.maximum(w_edit, prev.astype(np.float32))
        except (OSError, ValueError):
            pass
    record = {"edit": {"source_animation": str(anim_dir), "edited_drawing": str(edited),
                       "painted_mask": None if painted is None else str(painted),
                       "config": dataclasses.asdict(cfg), **report},
              "seed": run.get("seed", 0), "inputs": {**(run.get("inputs") or {}), "motion_arg": str(src)}}

    def extra(stage: Path) -> None:  # OUT/edit/: what the edit was made from
        if ed.outside.any() and acfg.write_guidance:
            record["edit"]["reference_shows_shape_edit"] = composite_outside(stage, character.framing, ed)
        e = stage / "edit"
        e.mkdir()
        write_image(e / "drawing.png", ed.image)
        write_image(e / "edit_mask.png", ed.edited)
        write_image(e / "outside_silhouette.png", ed.outside)
        np.save(e / "edit_weight.npy", w_edit)
        write_json(e / "edit.json", record["edit"])

    animate(ed.character, str(src), acfg, out_dir, timings=timings, record=record,
            mask_weight=np.maximum(sdi, w_edit), extra=extra, protect=[anim_dir, edited, painted])
    return Path(out_dir), report
