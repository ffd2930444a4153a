"""Drawing-style frames: contour lines re-rendered from the geometry of every frame.

Edges are found on the rasterizer's per-pixel buffers, between 4-neighbours, and drawn on the
*front* pixel of each pair (the occluding side):

* silhouette: character / background (``alpha``), the line centred on the boundary;
* occlusion contours: a depth jump larger than ``depth_jump_m`` (an arm in front of the torso);
* creases: normals turning by more than ``crease_deg``;
* layer boundaries: ``part`` changes (hair over body);
* the drawing's interior lines (faces, pleats, waistbands): :func:`rig2wave.drawing.contours.interior_lines`,
  carried by the surface — the rasterizer samples it at each visible point's rest position on the
  front-facing surface (its ``line`` buffer, see ``Rasterizer.set_lines``).

Lines take the drawing's measured colour and width (``Drawing.line_color``, ``line_width_px``),
scaled by the render's pixels per metre relative to the drawing's; coverage is an antialiased
ramp on the distance to the edge pixels (cv2.distanceTransform), composited over ``color``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rig2wave.config import check_range
from rig2wave.domain import CHARACTER_HEIGHT_M, Character
from rig2wave.errors import ConfigError, InputError

#: Buffers stylize reads from the rasterizer (``line`` is optional).
STYLE_BUFFERS = ("color", "alpha", "depth", "normal", "part", "line")

#: The same from a rasterizer that finds the edges itself (``Rasterizer.set_edges(**edge_params(cfg))``):
#: its ``edges`` buffer replaces depth, normal and part (which are then not read back).
GPU_STYLE_BUFFERS = ("color", "alpha", "edges", "line")

#: Bits of an ``edges`` buffer (rig2wave.render.raster's EDGE_INNER, EDGE_SIL_IN, EDGE_SIL_OUT).
_INNER, _SIL_IN, _SIL_OUT = 1, 2, 4

#: Orthographic view height over the character height when the render's scale is unknown.
DEFAULT_VIEW_SCALE = 1.35


@dataclass
class StyleConfig:
    """enabled: draw the lines (False: frames are the plain coarse render);
    line_color: (3,) RGB or None = the drawing's; line_width_px: width in *drawing* pixels or None =
    the drawing's; scale_width: scale the width by the render's resolution relative to the drawing;
    min_width_px: lower bound of the drawn width (output pixels); silhouette_inside: the outline
    lies inside the silhouette, as a drawn outline lies inside the drawing's mask (False: centred
    on the boundary); depth_jump_m: occlusion contour threshold; crease_deg: normal crease angle;
    min_line_px: inner lines shorter than this (8-connected pixels; specks of folded skinning or
    mesh noise) are dropped; silhouette / occlusion / creases / parts: which lines; interior: the
    drawing's interior lines carried by the surface (the ``line`` buffer)."""

    enabled: bool = True
    line_color: tuple[int, int, int] | None = None
    line_width_px: float | None = None
    scale_width: bool = True
    min_width_px: float = 1.0
    silhouette_inside: bool = True
    depth_jump_m: float = 0.04
    crease_deg: float = 70.0
    min_line_px: int = 8
    silhouette: bool = True
    occlusion: bool = True
    creases: bool = True
    parts: bool = True
    interior: bool = True

    def validate(self) -> None:
        if self.line_color is not None and (len(self.line_color) != 3
                                            or not all(0 <= int(c) <= 255 for c in self.line_color)):
            raise ConfigError(f"style.line_color = {self.line_color!r}; give three values in 0..255")
        if self.line_width_px is not None:
            check_range("style", "line_width_px", self.line_width_px, 0.0, 100.0)
        check_range("style", "min_width_px", self.min_width_px, 0.0, 100.0)
        check_range("style", "depth_jump_m", self.depth_jump_m, 1e-4, 10.0)
        check_range("style", "crease_deg", self.crease_deg, 1.0, 180.0)
        check_range("style", "min_line_px", self.min_line_px, 0, 10_000)


def _inner_edges(a: dict, b: dict, both: np.ndarray, cfg: StyleConfig, cos_crease: float) -> np.ndarray:
    """Inner edge flags between neighbouring foreground pixel arrays a and b."""
    inner = np.zeros(both.shape, bool)
    if cfg.occlusion:
        inner |= np.abs(a["depth"] - b["depth"]) > cfg.depth_jump_m
    if cfg.creases:  # n_a . n_b, summed in np.sum's order (bit-identical) without the (.., 3) temporary
        na, nb = a["normal"], b["normal"]
        dot = na[..., 0] * nb[..., 0]
        dot += na[..., 1] * nb[..., 1]
        dot += na[..., 2] * nb[..., 2]
        inner |= dot < cos_crease
    if cfg.parts:
        inner |= a["part"] != b["part"]
    return inner & both


def edge_params(cfg: StyleConfig) -> dict:
    """Keyword arguments of ``Rasterizer.set_edges`` for ``cfg``: the rasterizer's ``edges`` buffer then
    holds what :func:`edge_map` finds on the depth / normal / part buffers."""
    return {"depth_jump_m": cfg.depth_jump_m, "cos_crease": float(np.cos(np.radians(cfg.crease_deg))),
            "occlusion": cfg.occlusion, "creases": cfg.creases, "parts": cfg.parts, "silhouette": cfg.silhouette}


def edge_map(buffers: dict, cfg: StyleConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three (H, W) bool maps: inner-edge pixels (the nearer pixel of each occlusion / crease /
    layer pair), and the silhouette's foreground-side and background-side pixels. With an ``edges``
    buffer (the rasterizer's, set from :func:`edge_params` of the same cfg) they are its bits."""
    if "edges" in buffers:
        e = np.asarray(buffers["edges"])
        return (e & _INNER) != 0, (e & _SIL_IN) != 0, (e & _SIL_OUT) != 0
    fg = np.asarray(buffers["alpha"], bool)
    H, W = fg.shape
    bufs = {"depth": np.where(fg, np.nan_to_num(np.asarray(buffers["depth"], np.float32), posinf=1e9), 1e9),
            "normal": np.asarray(buffers["normal"], np.float32),
            "part": np.asarray(buffers["part"])}
    cos_crease = float(np.cos(np.radians(cfg.crease_deg)))
    inner = np.zeros((H, W), bool)
    sil_in = np.zeros((H, W), bool)
    sil_out = np.zeros((H, W), bool)
    for sa, sb in (((slice(None), slice(0, -1)), (slice(None), slice(1, None))),
                   ((slice(0, -1), slice(None)), (slice(1, None), slice(None)))):
        a = {k: v[sa] for k, v in bufs.items()}
        b = {k: v[sb] for k, v in bufs.items()}
        e = _inner_edges(a, b, fg[sa] & fg[sb], cfg, cos_crease)
        a_front = a["depth"] <= b["depth"]
        inner[sa] |= e & a_front
        inner[sb] |= e & ~a_front
        if cfg.silhouette:
            cut = fg[sa] != fg[sb]
            sil_in[sa] |= cut & fg[sa]
            sil_in[sb] |= cut & fg[sb]
            sil_out[sa] |= cut & ~fg[sa]
            sil_out[sb] |= cut & ~fg[sb]
    return inner, sil_in, sil_out


def drop_short(edges: np.ndarray, min_px: int) -> np.ndarray:
    """Edge pixels without the 8-connected pieces of fewer than ``min_px`` pixels.

    Edge pixels are sparse (a few hundred in a 500-px frame), so the pieces are found on the pixel list, not
    the image: each pixel is linked to its right and three lower 8-neighbours (found by binary search in the
    sorted row-major keys, row stride W + 1 so that no key wraps to the next row) and the pieces are the graph's
    connected components (:func:`_components`); the same pieces as a labelling of the image
    (cv2.connectedComponents), at a fraction of its cost."""
    if min_px <= 1 or not edges.any():
        return edges
    W = edges.shape[1]
    flat = np.flatnonzero(edges)  # row-major, ascending
    n = len(flat)
    if n < min_px:
        return np.zeros(edges.shape, bool)
    key = flat + flat // W  # y (W + 1) + x, ascending
    src, dst = [], []
    for step in (1, W, W + 1, W + 2):  # right, lower left, below, lower right
        at = np.searchsorted(key, key + step)
        hit = at < n
        hit[hit] = key[at[hit]] == key[hit] + step
        src.append(np.flatnonzero(hit))
        dst.append(at[hit])
    label = _components(n, np.concatenate(src), np.concatenate(dst))
    out = np.zeros(edges.shape, bool)
    out.ravel()[flat[np.bincount(label)[label] >= min_px]] = True
    return out


def _components(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(n,) int64: each node's component of the undirected graph with edges src[k] -- dst[k] (src < dst), as the
    smallest node of the component. Min-label propagation over the edges with pointer jumping (label = label[label]
    until it stands): a few vectorised sweeps over the edge list, no sparse-matrix set-up."""
    label = np.arange(n)
    while True:
        low = np.minimum(label[src], label[dst])
        new = label.copy()
        np.minimum.at(new, label[src], low)  # hook each edge's two roots to the smaller
        np.minimum.at(new, label[dst], low)
        while True:  # jump to the roots
            up = new[new]
            if np.array_equal(up, new):
                break
            new = up
        if np.array_equal(new, label):
            return label
        label = new


#: cv2.distanceTransform's mask: the 5x5 chamfer distance (Borgefors' weights 1, 1.4, 2.1969) is within
#: 0.12 px of the exact Euclidean one (cv2.DIST_MASK_PRECISE) out to the widest line of the test set
#: (10 px at 500 px) and 3x cheaper; the lines' antialiased edges move by at most that much.
DISTANCE_MASK = cv2.DIST_MASK_5


def _distance(mask: np.ndarray) -> np.ndarray:
    """(H, W) float32 Euclidean distance (px) of every pixel centre to the nearest True pixel (the 5x5
    chamfer approximation, :data:`DISTANCE_MASK`)."""
    if not mask.any():
        return np.full(mask.shape, np.inf, np.float32)
    return cv2.distanceTransform((~mask).view(np.uint8), cv2.DIST_L2, DISTANCE_MASK)


def line_style(character: Character | None, cfg: StyleConfig, px_per_m: float | None, height: int):
    """(colour (3,) float, width in output pixels) from the config, else the drawing."""
    d = character.drawing if character is not None else None
    color = cfg.line_color if cfg.line_color is not None else (d.line_color if d is not None else (0, 0, 0))
    width = cfg.line_width_px if cfg.line_width_px is not None else (d.line_width_px if d is not None else 2.0)
    if cfg.scale_width and character is not None:
        if px_per_m is None:  # the paper's orthographic framing of a CHARACTER_HEIGHT_M character
            px_per_m = height / (DEFAULT_VIEW_SCALE * CHARACTER_HEIGHT_M)
        width = width * px_per_m * character.framing.metres_per_px
    return np.asarray(color, np.float32), max(float(width), cfg.min_width_px)


def stylize(buffers: dict, character: Character | None, cfg: StyleConfig | None = None,
            px_per_m: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8 frame: ``buffers['color']`` with contour lines drawn over it.

    buffers: the rasterizer's dict (color (H,W,3) uint8, alpha (H,W) bool, depth (H,W) float32
    metres, normal (H,W,3) float32 camera space, part (H,W) int16, -1 background; optional line
    (H,W) float32 0..1 coverage of the drawing's interior lines, drawn with cfg.interior);
    px_per_m: the render's pixels per metre (orthographic), for the line width (None: the paper's
    framing, output height / (1.35 * 1.7 m))."""
    cfg = cfg or StyleConfig()
    if not cfg.enabled:
        return np.asarray(buffers["color"]).copy()
    missing = [k for k in (GPU_STYLE_BUFFERS[:3] if "edges" in buffers else STYLE_BUFFERS[:5]) if k not in buffers]
    if missing:
        raise InputError(f"stylize: the render buffers lack {missing}; render them with the rasterizer")
    color = np.asarray(buffers["color"])
    H, W = color.shape[:2]
    line_rgb, width = line_style(character, cfg, px_per_m, H)
    out = color.copy()
    fg = np.asarray(buffers["alpha"], bool)
    rows, cols = np.nonzero(fg.any(1))[0], np.nonzero(fg.any(0))[0]
    if len(rows) == 0:
        return out
    # work on the character's bounding box, grown by the line width (lines never leave it)
    pad = int(np.ceil(width)) + 2
    box = (slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, H)),
           slice(max(cols[0] - pad, 0), min(cols[-1] + pad + 1, W)))
    crop = {k: np.asarray(buffers[k])[box] for k in STYLE_BUFFERS + ("edges",) if k in buffers}
    out[box] = _draw_lines(crop, cfg, line_rgb, width)
    return out


def _draw_lines(buffers: dict, cfg: StyleConfig, line_rgb: np.ndarray, width: float) -> np.ndarray:
    """The lines of ``stylize`` drawn over ``buffers['color']`` (any crop of the buffers)."""
    color = buffers["color"]
    inner, sil_in, sil_out = edge_map(buffers, cfg)
    inner = drop_short(inner, cfg.min_line_px)
    drawn = buffers.get("line") if cfg.interior else None  # sampled interior-line coverage, 0..1
    if not (inner.any() or sil_in.any() or (drawn is not None and drawn.any())):
        return color.copy()
    # distance (px) to the line centre: inner lines are centred on their front pixels; the
    # silhouette line runs along the boundary (half-way between its inside and outside pixels),
    # centred on it or, with silhouette_inside, lying inside it like a drawn outline
    # (float32 throughout, in place: the same values as the plain expressions in the comments)
    boundary = _distance(sil_in)
    boundary += _distance(sil_out)
    boundary *= np.float32(0.5)  # 0.5 * (d_in + d_out)
    if cfg.silhouette_inside:  # where(fg, |b - w / 2|, b + w / 2)
        fg = np.asarray(buffers["alpha"], bool)
        half = np.float32(0.5 * width)
        inside = boundary - half
        np.abs(inside, out=inside)
        boundary += half
        np.copyto(boundary, inside, where=fg)
    # the inner lines' distance only where it can draw (within w / 2 + 1 / 2 of an inner pixel): on the inner
    # pixels' box grown by that, exactly the whole image's there (a nearest pixel's shortest chamfer path stays in
    # their common box); beyond it the silhouette's distance gives the same clipped coverage
    dist = boundary
    if inner.any():
        rows, cols = np.flatnonzero(inner.any(1)), np.flatnonzero(inner.any(0))
        g = int(np.ceil(0.5 * width + 0.5)) + 1
        box = (slice(max(rows[0] - g, 0), rows[-1] + g + 1), slice(max(cols[0] - g, 0), cols[-1] + g + 1))
        np.minimum(_distance(inner[box]), dist[box], out=dist[box])
    coverage = np.subtract(np.float32(0.5 * width + 0.5), dist, out=dist)  # clip(w / 2 + 1 / 2 - dist, 0, 1)
    if drawn is not None:  # max(clip(c), clip(drawn)) = clip(max(c, drawn))
        np.maximum(coverage, drawn, out=coverage)
    np.maximum(coverage, np.float32(0.0), out=coverage)
    np.minimum(coverage, np.float32(1.0), out=coverage)
    # colour * (1 - c) + line * c where c > 0 (elsewhere it is the colour itself, exactly): the line's colour where
    # c = 1, and on the antialiased fringe 0 < c < 1 gathered as (n, 3) rows (the same float32 operations per pixel
    # as over the whole crop, where c = 1 gives rint(line) exactly)
    out = color.copy()
    rows = out.reshape(-1, 3)
    rows[np.flatnonzero(coverage >= 1)] = np.clip(np.rint(line_rgb), 0, 255).astype(np.uint8)
    at = np.flatnonzero((coverage > 0) & (coverage < 1))
    c = coverage.ravel()[at][:, None]
    p = rows[at].astype(np.float32)
    p *= np.float32(1.0) - c
    p += line_rgb[None, :] * c
    np.rint(p, out=p)
    np.clip(p, 0, 255, out=p)
    rows[at] = p.astype(np.uint8)
    return out
