"""Mesh geometry kernels used by the rig: triangle/pixel coverage, z-ray crossings, cotan Laplacian.

All kernels are vectorised numpy; the only Python loops run over a handful of triangle-size
classes, never over vertices, faces or pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


def triangle_coverage(xy: np.ndarray, faces: np.ndarray, shape: tuple[int, int]):
    """Grid cells whose centres lie inside each projected triangle.

    xy: (V, 2) float, vertex positions in cell units (cell (r, c) has its centre at x = c, y = r);
    faces: (F, 3) int; shape: (rows, cols) of the grid.
    Returns (face (N,) int64, row (N,) int64, col (N,) int64, bary (N, 3) float64): one entry per
    (triangle, covered cell centre). Cells on a shared edge are reported for both triangles.
    """
    xy = np.asarray(xy, np.float64)
    tri = xy[faces]  # (F, 3, 2)
    lo = np.ceil(tri.min(axis=1)).astype(np.int64)  # first cell centre inside the bbox
    hi = np.floor(tri.max(axis=1)).astype(np.int64)
    ext = np.maximum(hi - lo + 1, 0).max(axis=1)  # (F,) bbox side in cells
    out_f, out_r, out_c, out_b = [], [], [], []
    size = 1
    todo = ext > 0
    while todo.any():  # bbox size classes of 1, 2, 3, 4, 6, 9, 14, ... cells
        sel = np.nonzero(todo & (ext <= size))[0]
        todo &= ext > size
        if len(sel):
            oy, ox = np.mgrid[0:size, 0:size]
            cx = lo[sel, 0, None] + ox.ravel()[None]  # (n, s*s)
            cy = lo[sel, 1, None] + oy.ravel()[None]
            a, b, c = tri[sel, 0], tri[sel, 1], tri[sel, 2]
            d = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
            ok_d = np.abs(d) > 1e-18
            d = np.where(ok_d, d, 1.0)[:, None]
            px, py = cx - c[:, 0, None], cy - c[:, 1, None]
            w0 = ((b[:, 1] - c[:, 1])[:, None] * px + (c[:, 0] - b[:, 0])[:, None] * py) / d
            w1 = ((c[:, 1] - a[:, 1])[:, None] * px + (a[:, 0] - c[:, 0])[:, None] * py) / d
            w2 = 1.0 - w0 - w1
            inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & ok_d[:, None]
            inside &= (cx >= 0) & (cx < shape[1]) & (cy >= 0) & (cy < shape[0])
            fi, ki = np.nonzero(inside)
            out_f.append(sel[fi])
            out_r.append(cy[fi, ki])
            out_c.append(cx[fi, ki])
            out_b.append(np.stack([w0[fi, ki], w1[fi, ki], w2[fi, ki]], axis=1))
        size = size + 1 if size < 4 else (3 * size + 1) // 2
    if not out_f:
        z = np.zeros(0, np.int64)
        return z, z, z, np.zeros((0, 3))
    return np.concatenate(out_f), np.concatenate(out_r), np.concatenate(out_c), np.concatenate(out_b)


@dataclass
class ZCrossings:
    """Where rays parallel to z cross a closed mesh, on a regular grid of (x, y) columns.

    Column (r, c) is the ray x = x0 + (c + 0.5) * cell, y = y0 + (r + 0.5) * cell (world metres).
    ``keys`` are the crossings sorted by column then z (key = column + z_normalised in [0, 1)),
    so "how many crossings lie above z" is one searchsorted. A point is inside when an odd
    number of crossings of its column lies above it (even-odd rule). Columns with an odd total
    (a ray grazing an edge) count everything between their lowest and highest crossing as inside.
    """

    x0: float
    y0: float
    cell: float
    shape: tuple[int, int]
    z0: float
    zspan: float
    keys: np.ndarray  # (N,) float64, sorted
    start: np.ndarray  # (rows*cols + 1,) int64 offsets into keys per column
    odd: np.ndarray  # (rows*cols,) bool

    @classmethod
    def build(cls, vertices: np.ndarray, faces: np.ndarray, cell: float) -> "ZCrossings":
        v = np.asarray(vertices, np.float64)
        # A small irrational offset keeps column rays off marching-cubes grid lines.
        x0 = v[:, 0].min() - 2.0 * cell - 0.1234567 * cell
        y0 = v[:, 1].min() - 2.0 * cell - 0.2345678 * cell
        cols = int(np.ceil((v[:, 0].max() - x0) / cell)) + 2
        rows = int(np.ceil((v[:, 1].max() - y0) / cell)) + 2
        xy = np.stack([(v[:, 0] - x0) / cell - 0.5, (v[:, 1] - y0) / cell - 0.5], axis=1)
        f, r, c, bary = triangle_coverage(xy, faces, (rows, cols))
        z = np.einsum("nk,nk->n", bary, v[faces[f], 2])
        z0 = v[:, 2].min() - cell
        zspan = (v[:, 2].max() + cell - z0) * 1.0001
        col = r * cols + c
        keys = np.sort(col + (z - z0) / zspan)
        ncol = rows * cols
        start = np.searchsorted(keys, np.arange(ncol + 1, dtype=np.float64))
        odd = (np.diff(start) % 2) == 1
        return cls(float(x0), float(y0), float(cell), (rows, cols), float(z0), float(zspan),
                   keys, start.astype(np.int64), odd)

    def column(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world (x, y) -> (N,) int64 column index, -1 outside the grid."""
        xy = np.asarray(xy, np.float64)
        c = np.floor((xy[:, 0] - self.x0) / self.cell).astype(np.int64)
        r = np.floor((xy[:, 1] - self.y0) / self.cell).astype(np.int64)
        ok = (c >= 0) & (c < self.shape[1]) & (r >= 0) & (r < self.shape[0])
        return np.where(ok, r * self.shape[1] + c, -1)

    def hits(self, xy: np.ndarray) -> list[np.ndarray]:
        """z of every crossing (ascending) of the column through each of the (N, 2) points."""
        col = self.column(xy)
        out = []
        for k in col:
            if k < 0:
                out.append(np.zeros(0))
            else:
                seg = self.keys[self.start[k]:self.start[k + 1]] - k
                out.append(seg * self.zspan + self.z0)
        return out

    def inside(self, p: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N,) bool inside the mesh (even-odd rule per column)."""
        p = np.asarray(p, np.float64)
        col = self.column(p[:, :2])
        ok = col >= 0
        colc = np.where(ok, col, 0)
        zn = np.clip((p[:, 2] - self.z0) / self.zspan, 0.0, 0.999999)
        below = np.searchsorted(self.keys, colc + zn) - self.start[colc]
        total = self.start[colc + 1] - self.start[colc]
        parity = (below % 2) == 1
        span = (below > 0) & (below < total)
        return ok & np.where(self.odd[colc], span, parity)


def edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, np.float64)[faces]
    return np.linalg.norm(v - np.roll(v, -1, axis=1), axis=2).ravel()


def cotan_laplacian(vertices: np.ndarray, faces: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """Cotangent stiffness K (V, V) (positive semi-definite: K = -L of libigl's cotmatrix) and the
    lumped barycentric mass (V,) in m². Cotangents of degenerate corners are clamped to +-1e4."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    V = len(v)
    rows, cols, vals = [], [], []
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    for k in range(3):
        i, j, o = f[:, (k + 1) % 3], f[:, (k + 2) % 3], f[:, k]
        a, b = v[i] - v[o], v[j] - v[o]
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        cot = np.clip(np.einsum("ij,ij->i", a, b) / np.maximum(cross, 1e-20), -1e4, 1e4)
        w = 0.5 * cot
        rows += [i, j, i, j]
        cols += [j, i, i, j]
        vals += [-w, -w, w, w]
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(V, V)).tocsr()
    mass = np.zeros(V)
    for k in range(3):
        np.add.at(mass, f[:, k], area / 3.0)
    return K, mass


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances (N, S) from points p (N, 3) to segments a->b (S, 3), and the closest-point
    parameters t (N, S) in [0, 1]."""
    ab = b - a  # (S, 3)
    denom = np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-20)
    t = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(-1) / denom, 0.0, 1.0)
    q = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None, :] - q, axis=2), t


def connected_components(num_vertices: int, faces: np.ndarray) -> np.ndarray:
    """(V,) int component label per vertex (vertices in no face get their own labels)."""
    from scipy.sparse.csgraph import connected_components as cc

    f = np.asarray(faces, np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    A = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(num_vertices, num_vertices))
    return cc(A, directed=False)[1]
