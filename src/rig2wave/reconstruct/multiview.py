"""Visual-hull reconstruction from Wonder3D's six orthographic views.

Camera convention (Wonder3D's fixed poses, converted from its z-up Blender world to ours:
+X image right, +Y up, +Z towards the front camera): every view is orthographic, looks at
the origin from azimuth phi about +Y (right-handed), with no elevation,

    camera direction d(phi) = (sin phi, 0, cos phi)   (from the object towards the camera)
    image right axis r(phi) = (cos phi, 0, -sin phi),  image up = +Y,

and phi = 0 (front), 45 (front_right), 90 (right), 180 (back), 270 (left), 315 (front_left)
degrees. So Wonder3D's "right" camera sits on +X, on the viewer's right of the front view
(it sees the character's left side), and the back view is the front mirrored left-right.
All views share one square size S and one scale: pixel (col, row) of any view shows the ray
through u = col - (S - 1) / 2 along r(phi) and v = (S - 1) / 2 - row along +Y.

Each view's mask becomes a 2D signed distance, extruded along d(phi); the hull field is
their maximum (intersection), meshed by marching cubes. Normal maps are not used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import cv2
import numpy as np

from rig2wave.errors import InputError
from rig2wave.reconstruct.config import ReconstructConfig
from rig2wave.reconstruct.fields import Grid, signed_distance
from rig2wave.reconstruct.single_view import Reconstruction, framing_from_mask
from rig2wave.reconstruct.surface import extract_surface, orient_outward
from rig2wave.domain import Mesh

#: Wonder3D's view names and their azimuths in degrees (see the module docs).
WONDER3D_AZIMUTHS_DEG: dict[str, float] = {
    "front": 0.0, "front_right": 45.0, "right": 90.0, "back": 180.0, "left": 270.0, "front_left": 315.0,
}


@dataclass
class View:
    """One orthographic view: mask (S, S) bool; image (S, S, 3) uint8 colour, optional."""

    mask: np.ndarray
    image: np.ndarray | None = None


def view_axes(azimuth_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(camera direction d, image right axis r), both (3,) unit vectors, for an azimuth."""
    phi = np.deg2rad(azimuth_deg)
    d = np.array([np.sin(phi), 0.0, np.cos(phi)])
    r = np.array([np.cos(phi), 0.0, -np.sin(phi)])
    return d, r


def _check_views(views: Mapping[str, View | np.ndarray]) -> dict[str, View]:
    out: dict[str, View] = {}
    for name, v in views.items():
        if name not in WONDER3D_AZIMUTHS_DEG:
            raise InputError(f"unknown view '{name}'; multi-view reconstruction takes Wonder3D's views "
                             f"{', '.join(WONDER3D_AZIMUTHS_DEG)}")
        out[name] = v if isinstance(v, View) else View(np.asarray(v))
    if "front" not in out or len(out) < 2:
        raise InputError(f"multi-view reconstruction needs the 'front' view and at least one other; got "
                         f"{sorted(out) or 'none'}")
    S = out["front"].mask.shape
    for name, v in out.items():
        m = np.asarray(v.mask)
        if m.ndim != 2 or m.shape != S or S[0] != S[1]:
            raise InputError(f"view '{name}' has a mask of shape {m.shape}; all views need square masks of "
                             f"one size (the front is {S})")
        if not m.astype(bool).any():
            raise InputError(f"the mask of view '{name}' is empty; give the object's silhouette in white")
        if v.image is not None and np.shape(v.image)[:2] != S:
            raise InputError(f"the image of view '{name}' is {np.shape(v.image)[:2]}, its mask {S}")
        out[name] = View(m.astype(bool), None if v.image is None else np.asarray(v.image, np.uint8)[..., :3])
    return out


def visual_hull_field(views: Mapping[str, View], grid: Grid) -> np.ndarray:
    """(ny, nx, nz) float32 field, max over views of the extruded mask signed distances (px),
    on a grid in front-view pixel coordinates (depth z in px, +z towards the front camera)."""
    S = next(iter(views.values())).mask.shape[0]
    c = (S - 1) / 2.0
    X = grid.xs - c  # (nx,)
    Z = grid.zs      # (nz,)
    rows = grid.ys.astype(np.float32)
    F = np.full((grid.ny, grid.nx, grid.nz), -np.inf, np.float32)
    for name, v in views.items():
        _, r = view_axes(WONDER3D_AZIMUTHS_DEG[name])
        col = (c + X[:, None] * r[0] + Z[None, :] * r[2]).astype(np.float32).ravel()  # (nx * nz,)
        map_x = np.broadcast_to(col[None, :], (grid.ny, col.size))
        map_y = np.broadcast_to(rows[:, None], (grid.ny, col.size))
        sd = signed_distance(v.mask)
        samp = cv2.remap(sd, np.ascontiguousarray(map_x), np.ascontiguousarray(map_y), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
        np.maximum(F, samp.reshape(grid.ny, grid.nx, grid.nz), out=F)
    return F


def reconstruct_multiview(views: Mapping[str, View | np.ndarray], cfg: ReconstructConfig | None = None) -> Reconstruction:
    """Visual hull of Wonder3D-style views -> Reconstruction (one body layer, part 0).

    views: name -> View (or a bare (S, S) mask) for any of WONDER3D_AZIMUTHS_DEG, 'front'
    required. The mesh is framed like a drawing by the front mask (height
    CHARACTER_HEIGHT_M, feet at y = 0, centred); texture_front is the front image and
    texture_back the back image mirrored into the front's (x, y) (mid-grey when missing).
    """
    cfg = (cfg or ReconstructConfig()).validate()
    vs = _check_views(views)
    S = vs["front"].mask.shape[0]
    N = cfg.multiview_resolution
    step = S / float(N)
    lo = -0.5 - step  # one voxel of margin around the image square
    n = int(np.ceil((S + 2 * step) / step)) + 1
    half = (n - 1) * step / 2.0
    grid = Grid(x0=lo, y0=lo, z0=-half, step=step, nx=n, ny=n, nz=n)
    F = visual_hull_field(vs, grid)
    v_px, f = extract_surface(F, grid, cfg.min_component_faces)
    if len(f) == 0:
        raise InputError("the views' silhouettes do not intersect in a common volume; check that the views "
                         "follow Wonder3D's layout (front, front_right, right, back, left, front_left)")
    framing = framing_from_mask(vs["front"].mask)
    xy = framing.to_world(v_px[:, :2])
    verts = np.concatenate([xy, (v_px[:, 2:3] * framing.metres_per_px).astype(np.float32)], axis=1)
    faces = orient_outward(verts, f)
    mesh = Mesh(verts, faces, np.zeros(len(verts), np.uint8))
    grey = np.full((S, S, 3), 128, np.uint8)
    front = vs["front"].image if vs["front"].image is not None else grey
    back = vs["back"].image[:, ::-1] if "back" in vs and vs["back"].image is not None else grey
    meta = {"views": sorted(vs), "grid": [n, n, n], "voxel_px": step,
            "azimuths_deg": {k: WONDER3D_AZIMUTHS_DEG[k] for k in vs}}
    return Reconstruction(mesh, framing, np.ascontiguousarray(front), np.ascontiguousarray(back),
                          np.zeros(len(verts), np.float32), meta)
