"""Guidance sequences for the diffusion stage (paper: "Guidance Sequence Rendering"), in the layout
of docs/conventions.md (``guidance/``):

* ``coarse/`` C_n: RGB uint8, the textured render composited on ``background`` (white by default).
* ``mask/`` M_n: L uint8, 255 = regenerate. ``character.sdi_weight`` is rendered as the per-vertex
  attribute, interpolated, and thresholded at ``sdi_threshold`` (0.5); background = 0 (the
  silhouette is stored separately, the diffusion stage adds the background to its model mask).
* ``coarse_masked/`` C_n * (1 - M_n): regenerate pixels set to 0 (black), background kept.
* ``pose/`` P_n: OpenPose-18 (rig2wave.render.openpose), channel order in meta.json.
* ``depth/``: uint16, 0 = background; value v >= 1 encodes camera distance
  d = far - (v - 1) / 65534 * (far - near), near/far in meta.json (larger v = nearer).
* ``silhouette/``: L uint8, 255 = character.

The caller writes them with rig2wave.io.png (:class:`PngPool`: the fast encoder on worker threads,
Up filter, zlib level 1 RLE; about 3x faster than Pillow).
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from rig2wave.config import check_range
from rig2wave.errors import ConfigError
from rig2wave.io.png import as_rgb
from rig2wave.render.openpose import CHANNEL_ORDERS

#: Folder name per guidance sequence, in the order they are written.
SEQUENCES = ("coarse", "mask", "coarse_masked", "pose", "depth", "silhouette")

#: Buffers the rasterizer must return for the guidance sequences.
GUIDANCE_BUFFERS = ("color", "alpha", "depth", "attr")


@dataclass
class GuidanceConfig:
    """pose_channel_order: "unianimate" (R/B swapped as UniAnimate stores its poses; default) or "rgb";
    background: RGB of C_n outside the character; sdi_threshold: M_n = attr >= threshold."""

    pose_channel_order: str = "unianimate"
    background: tuple[int, int, int] = (255, 255, 255)
    sdi_threshold: float = 0.5

    def validate(self) -> None:
        if self.pose_channel_order not in CHANNEL_ORDERS:
            raise ConfigError(f"guidance.pose_channel_order = {self.pose_channel_order!r}; "
                              f"choose one of {sorted(CHANNEL_ORDERS)}")
        if len(self.background) != 3 or not all(0 <= int(c) <= 255 for c in self.background):
            raise ConfigError(f"guidance.background = {self.background!r}; give three values in 0..255")
        check_range("guidance", "sdi_threshold", self.sdi_threshold, 0.0, 1.0)


def sdi_mask(attr: np.ndarray, alpha: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """M_n (H, W) bool, True = regenerate: rendered sdi_weight >= threshold on the character, False on
    the background."""
    return alpha & (attr >= threshold)


def masked_coarse(color: np.ndarray, M: np.ndarray) -> np.ndarray:
    """C_n * (1 - M_n) for color (H, W, 3) uint8 and M (H, W) bool."""
    return color * ~M[..., None]  # uint8 x bool: 0 where regenerate, unchanged elsewhere


def depth_to_uint16(depth: np.ndarray, near: float, far: float) -> np.ndarray:
    """(H, W) camera distance (inf background) -> uint16, 0 background, 1..65535 far..near."""
    finite = np.isfinite(depth)
    v = np.zeros(depth.shape, np.uint16)
    q = np.clip((far - depth[finite]) / (far - near), 0.0, 1.0) * 65534 + 1
    v[finite] = np.rint(q).astype(np.uint16)
    return v


def frame_guidance(buffers: dict[str, np.ndarray], pose: np.ndarray, near: float, far: float,
                   cfg: GuidanceConfig) -> dict[str, np.ndarray]:
    """The guidance images of one frame from the rasterizer buffers and the pose image."""
    M = sdi_mask(buffers["attr"], buffers["alpha"], cfg.sdi_threshold)
    C = buffers["color"]
    return {"coarse": C, "mask": M.astype(np.uint8) * 255, "coarse_masked": masked_coarse(C, M),
            "pose": pose, "depth": depth_to_uint16(buffers["depth"], near, far),
            "silhouette": buffers["alpha"].astype(np.uint8) * 255}


#: Columns of the guidance contact sheet (preview.png).
PREVIEW_COLUMNS = ("coarse", "mask", "coarse_masked", "pose", "depth")
#: Longest side of one contact-sheet cell in pixels: larger frames are shrunk (area average), so the
#: preview of a 4096x4096 clip is 3072 pixels wide, not 24576, and the sampled rows stay small.
PREVIEW_CELL_SIDE = 512


def _cell(img: np.ndarray, scale: float) -> np.ndarray:
    """(h, w, 3) uint8 cell of one guidance image (grey and 16-bit depth shown as grey), shrunk by ``scale``."""
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    if scale < 1.0:
        import cv2

        h, w = img.shape[:2]
        img = cv2.resize(img, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return img[..., :3]


def sheet_row(g: dict[str, np.ndarray], final: np.ndarray | None = None,
              max_side: int = PREVIEW_CELL_SIDE) -> np.ndarray:
    """One contact-sheet row (h, 5 or 6 w, 3) uint8: C, M, C(1-M), P, depth (and the final frame) of one
    frame, each cell shrunk to at most ``max_side`` pixels on its long side (the caller keeps only rows,
    never a sampled frame's full-size buffers)."""
    H, W = g["coarse"].shape[:2]
    scale = min(1.0, max_side / max(H, W))
    cells = [_cell(g[k], scale) for k in PREVIEW_COLUMNS]
    if final is not None:
        cells.append(_cell(as_rgb(final), scale))  # RGBA (transparent) frames composited on white
    return np.concatenate(cells, axis=1)


def contact_sheet(frames: list[dict[str, np.ndarray]] | list[np.ndarray],
                  final: list[np.ndarray] | None = None) -> np.ndarray:
    """One RGB uint8 image: a row per sampled frame with C, M, C(1-M), P, depth (and the final frame),
    depth shown as grey (near = bright). ``frames``: guidance dicts, or rows made by :func:`sheet_row`."""
    rows = [g if isinstance(g, np.ndarray) else sheet_row(g, None if final is None else final[i])
            for i, g in enumerate(frames)]
    return np.concatenate(rows, axis=0)
