"""Test utilities of the reconstruction tests: an independent orthographic rasteriser,
IoU, a generalised winding number, and Drawing builders."""

from __future__ import annotations

import numpy as np

from rig2wave.domain import Drawing, Framing, Mesh


def front_silhouette(mesh: Mesh, framing: Framing, faces: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool orthographic front silhouette of the mesh in the drawing's pixels: a pixel
    is set when its centre lies in the projection of a camera-facing triangle (exact
    edge-function test, vectorised over triangles; each triangle on its own, so overlapping
    layers never cancel as an even-odd polygon fill would)."""
    H, W = framing.image_size
    f = mesh.faces if faces is None else faces
    tri = framing.to_pixels(mesh.vertices).astype(np.float64)[f]
    area = ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
            - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1]))
    # n_z > 0 in world (y up) is a clockwise triangle in the image (y down): area < 0.
    tri = tri[area < 0]
    lo = np.floor(tri.min(axis=1)).astype(np.int64)
    span = int((np.ceil(tri.max(axis=1)).astype(np.int64) - lo).max()) + 1
    oy, ox = np.mgrid[0:span, 0:span]
    cx = lo[:, 0, None] + ox.ravel()[None, :]
    cy = lo[:, 1, None] + oy.ravel()[None, :]
    inside = np.ones(cx.shape, bool)
    for k in range(3):
        a, b = tri[:, k], tri[:, (k + 1) % 3]
        e = (b[:, 0, None] - a[:, 0, None]) * (cy - a[:, 1, None]) - (b[:, 1, None] - a[:, 1, None]) * (cx - a[:, 0, None])
        inside &= e <= 0
    inside &= (cx >= 0) & (cx < W) & (cy >= 0) & (cy < H)
    out = np.zeros((H, W), bool)
    out[cy[inside], cx[inside]] = True
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / float(max((a | b).sum(), 1))


def winding_number(verts: np.ndarray, faces: np.ndarray, points: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Generalised winding number (P,) of a closed mesh at points (P, 3) (solid angles of the
    triangles, Van Oosterom & Strackee): ~1 inside, ~0 outside for outward CCW faces."""
    tri = np.asarray(verts, np.float64)[faces]
    out = np.zeros(len(points))
    for s in range(0, len(points), chunk):
        p = points[s:s + chunk, None, None, :]
        a, b, c = (tri[None, :, k, :] - p[:, :, 0, :] for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc + np.einsum("pfi,pfi->pf", b, c) * la
               + np.einsum("pfi,pfi->pf", c, a) * lb)
        out[s:s + chunk] = 2.0 * np.arctan2(num, den).sum(axis=1) / (4 * np.pi)
    return out


def make_drawing(mask: np.ndarray, image: np.ndarray | None = None, **kw) -> Drawing:
    """A domain.Drawing built directly (image_nc = image), for tests that do not need the
    drawing stage."""
    mask = np.asarray(mask, bool)
    if image is None:
        image = np.full(mask.shape + (3,), 255, np.uint8)
        image[mask] = (200, 120, 90)
    kw.setdefault("joints2d", {})
    return Drawing(image=image, mask=mask, image_nc=image, contour_mask=np.zeros_like(mask), **kw)


def voxelize(verts: np.ndarray, faces: np.ndarray, xs: np.ndarray, ys: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """(len(ys), len(xs), len(zs)) bool inside test of a closed mesh by ray parity along +z:
    for every (x, y) column the crossings of the triangles above each z are counted (exact
    edge-function tests, vectorised over triangles). xs, ys, zs: sorted, uniform spacing."""
    tri = np.asarray(verts, np.float64)[faces]
    dx, dy = xs[1] - xs[0], ys[1] - ys[0]
    lo_i = np.floor((tri[:, :, 0].min(1) - xs[0]) / dx).astype(int)
    lo_j = np.floor((tri[:, :, 1].min(1) - ys[0]) / dy).astype(int)
    span = int(max(np.ceil((tri[:, :, 0].max(1) - tri[:, :, 0].min(1)) / dx).max(),
                   np.ceil((tri[:, :, 1].max(1) - tri[:, :, 1].min(1)) / dy).max())) + 2
    oj, oi = np.mgrid[0:span, 0:span]
    ci = lo_i[:, None] + oi.ravel()[None, :]
    cj = lo_j[:, None] + oj.ravel()[None, :]
    valid = (ci >= 0) & (ci < len(xs)) & (cj >= 0) & (cj < len(ys))
    px = xs[np.clip(ci, 0, len(xs) - 1)]
    py = ys[np.clip(cj, 0, len(ys) - 1)]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]

    def edge(p, q):
        return (q[:, 0, None] - p[:, 0, None]) * (py - p[:, 1, None]) - (q[:, 1, None] - p[:, 1, None]) * (px - p[:, 0, None])

    w0, w1, w2 = edge(b, c), edge(c, a), edge(a, b)
    area = w0 + w1 + w2
    inside = valid & (((w0 >= 0) & (w1 >= 0) & (w2 >= 0)) | ((w0 <= 0) & (w1 <= 0) & (w2 <= 0))) & (area != 0)
    z = (w0 * a[:, 2, None] + w1 * b[:, 2, None] + w2 * c[:, 2, None]) / np.where(area == 0, 1, area)
    kz = np.searchsorted(zs, z[inside])  # crossings above zs[k] for k < kz
    hist = np.zeros((len(ys), len(xs), len(zs) + 1), np.int32)
    np.add.at(hist, (cj[inside], ci[inside], kz), 1)
    above = np.cumsum(hist[:, :, ::-1], axis=2)[:, :, ::-1][:, :, 1:]
    return (above % 2) == 1
