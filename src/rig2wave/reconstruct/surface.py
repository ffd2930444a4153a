"""Implicit field on a voxel grid -> closed triangle mesh (marching cubes), plus mesh checks."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from rig2wave.reconstruct.fields import Grid

#: Field values closer to the iso-level than this are pushed off it, so marching cubes never
#: meets a voxel exactly on the surface (which produces zero-area faces and split vertices).
_ISO_EPS = 1e-4


def extract_surface(F: np.ndarray, grid: Grid, min_component_faces: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Zero level set of F (negative inside) as a closed mesh in grid pixel coordinates.

    F: (ny, nx, nz) float field on ``grid``. Returns vertices (V, 3) float64 as pixel
    (x, y, z) -- note y grows downwards, as in the image -- and faces (F, 3) int64, wound
    counter-clockwise seen from outside once y is flipped to point up (see ``to_world``).
    The volume is padded with an outside layer so every component is closed. Components
    with fewer than ``min_component_faces`` faces are dropped; the remaining vertices keep
    the order marching cubes produced them in.
    """
    from skimage.measure import marching_cubes

    vol = np.pad(np.asarray(F, np.float32), 1, constant_values=1.0)
    vol = np.where(np.abs(vol) < _ISO_EPS, np.float32(_ISO_EPS), vol)
    if not (vol < 0).any():
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    verts, faces, _, _ = marching_cubes(vol, level=0.0, allow_degenerate=False)
    verts = verts - 1.0  # undo the padding
    pts = np.stack([grid.x0 + grid.step * verts[:, 1],
                    grid.y0 + grid.step * verts[:, 0],
                    grid.z0 + grid.step * verts[:, 2]], axis=1)
    faces = faces.astype(np.int64)
    if min_component_faces > 0 and len(faces):
        pts, faces = drop_small_components(pts, faces, min_component_faces)
    return pts, faces


def face_components(faces: np.ndarray, num_vertices: int) -> tuple[int, np.ndarray]:
    """Connected components over shared vertices: (count, (V,) label per vertex)."""
    f = np.asarray(faces)
    rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    adj = sparse.coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(num_vertices, num_vertices))
    return csgraph.connected_components(adj, directed=False)


def drop_small_components(verts: np.ndarray, faces: np.ndarray, min_faces: int) -> tuple[np.ndarray, np.ndarray]:
    n, label = face_components(faces, len(verts))
    face_label = label[faces[:, 0]]
    count = np.bincount(face_label, minlength=n)
    keep_face = count[face_label] >= min_faces
    keep_vert = np.zeros(len(verts), bool)
    keep_vert[faces[keep_face].ravel()] = True
    new_index = np.cumsum(keep_vert) - 1
    return verts[keep_vert], new_index[faces[keep_face]]


def signed_volume(verts: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume of a closed mesh (> 0 when faces are wound CCW seen from outside)."""
    v = np.asarray(verts, np.float64)[faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def orient_outward(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces of one marching-cubes run share one orientation; flip them all if the signed
    volume is negative (the y flip of the image -> world map mirrors the winding)."""
    if len(faces) and signed_volume(verts, faces) < 0:
        return faces[:, ::-1].copy()
    return faces


def edge_manifold_report(faces: np.ndarray) -> dict[str, int]:
    """Counts of boundary edges (used once), non-manifold edges (used > 2 times) and edges
    traversed twice in the same direction (inconsistent winding). All 0 for a closed,
    consistently wound manifold mesh."""
    f = np.asarray(faces, np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    und = np.sort(e, axis=1)
    _, count = np.unique(und, axis=0, return_counts=True)
    _, dcount = np.unique(e, axis=0, return_counts=True)
    return {"boundary_edges": int((count == 1).sum()), "nonmanifold_edges": int((count > 2).sum()),
            "same_direction_edges": int((dcount > 1).sum())}
