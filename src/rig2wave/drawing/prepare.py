"""``prepare_drawing``: one drawing (+ optional masks and joints) -> a validated ``domain.Drawing``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig2wave.config import check_range
from rig2wave.domain import Drawing
from rig2wave.drawing.contours import detect_contours, line_style, remove_contours
from rig2wave.drawing.foreground import (canvas_colour, check_mask, composite_on_white, segment_paper,
                                         separate_figures)
from rig2wave.drawing.body_plan import BODY_PLANS, silhouette_plan
from rig2wave.drawing.char_cfg import EXTRA_JOINTS_MODES, SNAP_PX, read_char_cfg_joints
from rig2wave.drawing.detect_joints import auto_joints_and_hair
from rig2wave.errors import ConfigError, InputError
from rig2wave.io.files import MAX_DRAWING_PIXELS, read_image, read_mask
from rig2wave.runtime import Timings, info

#: A hair or SDI mask with more than this fraction of its pixels off the silhouette is refused.
MAX_OFF_SILHOUETTE = 0.2

#: DrawingConfig.hair_source values.
HAIR_SOURCES = ("given", "colour")

#: hair_source "colour": hair found by its colour covering less than this fraction of the silhouette is no layer (on
#: the test set such finds are a fringe or a parting: 11-44 % of the drawn hair, whose derived back hair then
#: covers the whole back of the head); the joints are still found with it removed from the silhouette.
HAIR_LAYER_MIN_SHARE = 0.05


@dataclass
class DrawingConfig:
    """Inputs and parameters of the drawing stage.

    image: the drawing (PNG/JPEG; RGBA alpha is used as the foreground when it is not constant);
    mask: foreground mask file (255 = character), else alpha, else segmentation of the paper;
    joints: AnimatedDrawings char_cfg.yaml, else automatic joints; hair_front / hair_right: hair masks
    S_front_hair / S_right_hair; sdi_front / sdi_back: SDI masks (255 = regenerate).
    hair_source: where the front hair the character is layered with comes from: "given" (default) only a
    hair_front file (no hair layer without one; a note names the hair found by colour), "colour" without a
    hair_front file the hair the automatic joints found by its colour (``detect_joints.hair_by_colour``, when it
    covers HAIR_LAYER_MIN_SHARE of the silhouette or more; a note says so). Opt-in: on the test set it frees a
    raised arm drawn against the hair (noisy_jpeg, bob_skirt_raised, pigtails_trousers_raised) but a partial
    find draws long hair as a bob (long_trousers_raised) or drags a strand over the face (leaning_long_dress).
    With joints from a char_cfg or a four-legged body plan, only a given file.
    """

    image: str = ""
    mask: str | None = None
    joints: str | None = None
    hair_front: str | None = None
    hair_right: str | None = None
    sdi_front: str | None = None
    sdi_back: str | None = None
    hair_source: str = "given"  # "given": a hair_front file only; "colour": else the hair found by colour
    # segmentation of drawings on paper (foreground.segment_paper)
    seg_k_sigma: float = 4.0
    seg_min_contrast: float = 12.0
    seg_close_px: int = 3
    seg_grow_px: int = 2
    seg_fringe_px: int = 3  # faint bands thinner than 2x this beside the strokes are a JPEG halo (0: kept)
    # contour lines (contours.detect_contours / remove_contours)
    line_max_width_px: int | None = None  # None: estimated from the drawing
    line_min_darkness: float = 40.0
    line_color_tol: float | None = 80.0
    inpaint_radius_px: int = 3
    # joints
    snap_px: float = SNAP_PX
    extra_joints: str = "extend"  # joints beyond AD's 16: "extend" (extra limbs), "error", "ignore"
    body_plan: str = "auto"  # of a char_cfg skeleton: "auto" (from its joints), "biped", "quadruped"

    def validate(self) -> None:
        w = "drawing"
        check_range(w, "seg_k_sigma", self.seg_k_sigma, 0.5, 50.0)
        check_range(w, "seg_min_contrast", self.seg_min_contrast, 1.0, 255.0)
        check_range(w, "seg_close_px", self.seg_close_px, 0, 50)
        check_range(w, "seg_grow_px", self.seg_grow_px, 0, 50)
        check_range(w, "seg_fringe_px", self.seg_fringe_px, 0, 50)
        if self.line_max_width_px is not None:
            check_range(w, "line_max_width_px", self.line_max_width_px, 1, 64)
        check_range(w, "line_min_darkness", self.line_min_darkness, 1.0, 255.0)
        if self.line_color_tol is not None:
            check_range(w, "line_color_tol", self.line_color_tol, 0.0, 442.0)
        check_range(w, "inpaint_radius_px", self.inpaint_radius_px, 1, 32)
        check_range(w, "snap_px", self.snap_px, 0.0, 100.0)
        if self.hair_source not in HAIR_SOURCES:
            raise ConfigError(f"drawing.hair_source = {self.hair_source!r}; use one of "
                              f"{', '.join(repr(m) for m in HAIR_SOURCES)}")
        if self.body_plan not in BODY_PLANS:
            raise ConfigError(f"drawing.body_plan = {self.body_plan!r}; use one of "
                              f"{', '.join(repr(m) for m in BODY_PLANS)}")
        if self.extra_joints not in EXTRA_JOINTS_MODES:
            raise ConfigError(f"drawing.extra_joints = {self.extra_joints!r}; use one of "
                              f"{', '.join(repr(m) for m in EXTRA_JOINTS_MODES)}")


def _optional_mask(path: str | None, what: str, shape, image_path, silhouette=None) -> np.ndarray | None:
    if not path:
        return None
    m = check_mask(read_mask(path, what=what), shape, what, path, image_path)
    if silhouette is not None:
        off = float((m & ~silhouette).sum()) / float(m.sum())
        if off > MAX_OFF_SILHOUETTE:
            raise InputError(f"{what} '{path}' has {100 * off:.0f}% of its pixels outside the character's "
                             f"silhouette; it does not seem to belong to this drawing (or is inverted)")
        m = m & silhouette
    return m


def _warn_if_cut(mask: np.ndarray, image) -> None:
    """One warning line when the segmented character runs into the page border: its outline is open there,
    so an unfilled inside that reaches the border is taken for paper (a line drawing cut at the edge)."""
    sides = [name for name, edge in (("top", mask[0]), ("bottom", mask[-1]), ("left", mask[:, 0]),
                                     ("right", mask[:, -1])) if edge.sum() > 2]
    if sides:
        info(f"warning: the character in drawing '{image}' touches the page's {' and '.join(sides)} border; an "
             f"outline cut by the border is open there, and a white inside reaching it becomes background. Give "
             f"a --mask (255 = character), or a drawing with some paper around the character")


def prepare_drawing(cfg: DrawingConfig, timings: Timings | None = None) -> Drawing:
    """Read, validate and prepare a drawing: foreground, masks, joints, contour-free image, line style.

    Raises InputError (file, value and fix in the message) on bad input; see DrawingConfig.
    """
    cfg.validate()
    t = timings or Timings()
    if not cfg.image:
        raise InputError("no drawing given; pass the drawing's image file")
    with t("drawing.read"):
        raw = read_image(cfg.image, what="drawing", max_pixels=MAX_DRAWING_PIXELS)
        rgb, alpha = composite_on_white(raw)
        shape = rgb.shape[:2]
    with t("drawing.foreground"):
        if cfg.mask:
            mask = check_mask(read_mask(cfg.mask, what="mask"), shape, "mask", cfg.mask, cfg.image)
            source = "mask file"
        elif alpha is not None and (paper_rgb := canvas_colour(rgb, alpha > 127)) is None:
            mask = check_mask(alpha > 127, shape, f"alpha channel of drawing '{cfg.image}'", None)
            source = "alpha"
        else:
            if alpha is not None:  # an opaque page with a transparent margin: the character is on the page
                info(f"note: the alpha channel of drawing '{cfg.image}' is opaque around the character (a page, "
                     f"not a cut-out); the character is segmented from the page")
                rgb[alpha <= 127] = paper_rgb
            mask = segment_paper(rgb, cfg.seg_k_sigma, cfg.seg_min_contrast, cfg.seg_close_px, cfg.seg_grow_px,
                                 cfg.seg_fringe_px)
            try:
                check_mask(mask, shape, f"automatic foreground of drawing '{cfg.image}'", None)
            except InputError as exc:
                raise InputError(f"{exc}. Give the character's mask with --mask (255 = character)") from None
            source = "segmentation"
        figures = separate_figures(mask)
        if len(figures) > 1:  # two characters side by side would be rigged as one spread skeleton
            info(f"warning: the foreground ({source}) of drawing '{cfg.image}' holds {len(figures)} separate figures "
                 f"({', '.join(str(a) for a in figures[:4])} pixels); they are rigged as ONE character. Give one "
                 f"character per drawing, or a --mask of one of them")
        if source == "segmentation":
            _warn_if_cut(mask, cfg.image)
        paper = rgb.copy()  # the drawing on its own background: strokes are measured against it
        rgb[~mask] = 255
        hair_front = _optional_mask(cfg.hair_front, "hair_front mask", shape, cfg.image, mask)
        hair_right = _optional_mask(cfg.hair_right, "hair_right mask", shape, cfg.image)
        sdi_front = _optional_mask(cfg.sdi_front, "sdi_front mask", shape, cfg.image, mask)
        sdi_back = _optional_mask(cfg.sdi_back, "sdi_back mask", shape, cfg.image, mask)
        hair_source = "mask file" if hair_front is not None else "none"
    with t("drawing.joints"):
        if cfg.joints:
            layout = read_char_cfg_joints(cfg.joints, shape, mask=mask, hair=hair_front, snap_px=cfg.snap_px,
                                          extra_joints=cfg.extra_joints, image=rgb, body_plan=cfg.body_plan)
            joints, joints_meta = layout.joints, layout.meta()
        else:
            plan, feet = silhouette_plan(mask)
            if plan == "quadruped" or cfg.body_plan == "quadruped":  # a four-legged animal: its own joints
                from rig2wave.drawing.char_cfg import layout_joints
                from rig2wave.drawing.detect_quadruped import quadruped_ad_joints

                ad, parents = quadruped_ad_joints(mask, f"drawing '{cfg.image}'")
                layout = layout_joints(ad, parents, f"automatic joints of '{cfg.image}'", shape[1], shape[0],
                                       mask, hair_front, rgb, max(cfg.snap_px, 3.0), body_plan="quadruped")
                joints, joints_meta = layout.joints, layout.meta()
            else:
                try:
                    joints, found = auto_joints_and_hair(mask, rgb, hair=hair_front)
                    joints_meta = {}
                except InputError as exc:
                    raise InputError(f"drawing '{cfg.image}': {exc}") from None
                found_px = int((found & mask).sum()) if hair_front is None and found is not None else None
                if found_px is not None and found_px >= HAIR_LAYER_MIN_SHARE * mask.sum():
                    share = 100 * found_px / mask.sum()
                    if cfg.hair_source == "colour":
                        hair_front, hair_source = found & mask, "colour"
                        info(f"note: no hair mask given for drawing '{cfg.image}'; the hair found by its colour "
                             f"({share:.0f}% of the character) is its hair layer (drawing.hair_source: colour). "
                             f"Give --hair-front (255 = hair) to choose it")
                    else:
                        info(f"note: drawing '{cfg.image}' shows hair ({share:.0f}% of the character, found by its "
                             f"colour) but no hair mask was given: it is built without a hair layer. Give "
                             f"--hair-front (255 = hair), or drawing.hair_source: colour to layer the hair found")
    with t("drawing.contours"):
        contour = detect_contours(paper, mask, cfg.line_max_width_px, cfg.line_min_darkness,
                                  color_tol=cfg.line_color_tol)
        color, width = line_style(paper, contour, mask=mask)
    with t("drawing.inpaint"):
        # wide strokes have wider soft edges: dilate the line mask by 1 px per 8 px of line width
        image_nc = remove_contours(rgb, mask, contour, cfg.inpaint_radius_px, dilate_px=1 + int(width // 8))
    meta = {"mask_source": source, "joints_source": "char_cfg" if cfg.joints else "auto", "hair_source": hair_source,
            "image_size": [int(shape[1]), int(shape[0])], **joints_meta}
    return Drawing(image=rgb, mask=mask, image_nc=image_nc, contour_mask=contour, joints2d=joints,
                   hair_front=hair_front, hair_right=hair_right, sdi_front=sdi_front, sdi_back=sdi_back,
                   line_color=color, line_width_px=float(width), source=str(Path(cfg.image)), meta=meta)
