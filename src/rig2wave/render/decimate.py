"""The render mesh: a simplified copy of the build mesh for the rasterizer (issue 12).

The build mesh (marching cubes on the drawing's voxel grid) has 25-35k vertices for a 500-px drawing, far
more than a 500-px frame resolves; llvmpipe's cost per frame grows with every triangle. The render mesh
is that mesh simplified by quadric edge collapse (Garland & Heckbert 1997, the ``fast-simplification``
package) to a face budget set by the character's height on screen. The build mesh stays what is saved,
skinned, simulated and exported; the render mesh only draws it:

* its vertices lie on the build surface (quadric-optimal positions of the collapsed groups), so they are
  its own rest positions: the texture rule (front/back texture indexed by the rest position) carries over;
* every other per-vertex quantity is carried from the build vertices that collapsed into a render vertex,
  as their mean: the rest normal (renormalised), ``part`` (the group's rounded mean; groups never mix
  parts in practice, since parts are separate surfaces), the ``attr`` scalar (``sdi_weight``), the skinning
  weights (the dense mean, then the 8 strongest, renormalised) and, per frame, the secondary-dynamics
  displacements (:meth:`RenderMesh.carry`).

Without ``fast-simplification`` installed, or when the mesh is within the budget, the render mesh is the
build mesh itself (``carry`` is the identity), so frames are the unsimplified ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Faces of the render mesh per output pixel of the character's rest height on screen: about 6k faces
#: for a 500x500 frame. Chosen on char1-3 and the example (see
#: benchmarks/bench_animate.py): silhouettes within 0.5 % of their area of the unsimplified render.
FACES_PER_PX = 16.0

#: Influences kept per render vertex (the strongest of its group's mean weights, renormalised). Up to 8, not
#: 4: a render vertex averages build vertices bound to different joints, and cutting that mean at 4 drops a
#: different 5th joint on neighbouring vertices (head on one, hips on the next), which folds the coarse
#: triangles between them in a pose: a short dark crease line on a flat chest (char3, frame 0 of dab.bvh).
MAX_INFLUENCES = 8

#: Never simplify below this many faces.
MIN_FACES = 4000


@dataclass
class RenderMesh:
    """vertices (Vr, 3) float32 rest positions, metres; faces (Tr, 3) int32; normals (Vr, 3) float32
    unit rest normals; part (Vr,) float32; attr (Vr,) float32; skin_joints (Vr, K) int32 and
    skin_weights (Vr, K) float32 (strongest first; K = 4 for the build mesh itself, MAX_INFLUENCES simplified); groups (V,) int64: the render vertex each build
    vertex collapsed into, or None when the render mesh is the build mesh."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    part: np.ndarray
    attr: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray
    groups: np.ndarray | None = None

    @property
    def num_vertices(self) -> int:
        return len(self.vertices)

    @property
    def simplified(self) -> bool:
        return self.groups is not None

    def carry(self, x: np.ndarray) -> np.ndarray:
        """Per-build-vertex data (..., V, C) -> the mean over each render vertex's group (..., Vr, C)
        float32 (the identity when not simplified)."""
        x = np.asarray(x, np.float32)
        if self.groups is None:
            return x
        return _group_mean(x, self.groups, self.num_vertices)


    def carry_subset(self, idx: np.ndarray):
        """A function (n, C) -> (Vr, C) float32 carrying data given only on the build vertices ``idx``
        (n,) (zero on the others, e.g. the few vertices the dynamics move): a sparse product over them."""
        from scipy import sparse

        idx = np.asarray(idx, np.int64)
        if self.groups is None:
            def full(x, V=len(self.vertices)):
                out = np.zeros((V,) + np.shape(x)[1:], np.float32)
                out[idx] = x
                return out
            return full
        count = np.bincount(self.groups, minlength=self.num_vertices).astype(np.float32)
        g = self.groups[idx]
        P = sparse.csr_matrix((1.0 / count[g], (g, np.arange(len(idx)))), shape=(self.num_vertices, len(idx)),
                              dtype=np.float32)
        return lambda x: np.asarray(P @ np.asarray(x, np.float32), np.float32)


def _group_mean(x: np.ndarray, groups: np.ndarray, n: int) -> np.ndarray:
    """(..., V, C) -> (..., n, C): the mean of x over the rows of each group (sparse incidence product)."""
    from scipy import sparse

    V = len(groups)
    count = np.bincount(groups, minlength=n).astype(np.float32)
    P = sparse.csr_matrix((1.0 / count[groups], (groups, np.arange(V))), shape=(n, V), dtype=np.float32)
    lead = x.shape[:-2]
    C = x.shape[-1]
    flat = np.moveaxis(x.reshape((-1, V, C)), 1, 0).reshape(V, -1)  # (V, B*C)
    out = np.asarray(P @ flat, np.float32).reshape(n, -1, C)
    return np.moveaxis(out, 1, 0).reshape(lead + (n, C))


def face_budget(height_px: float) -> int:
    """Render-mesh faces for a character ``height_px`` output pixels tall."""
    return max(MIN_FACES, int(round(FACES_PER_PX * float(height_px))))


def _identity(vertices, faces, normals, part, attr, skin_joints, skin_weights) -> RenderMesh:
    K = skin_joints.shape[1]
    order = np.argsort(-np.asarray(skin_weights), axis=1, kind="stable")[:, :4]
    j = np.zeros((len(vertices), 4), np.int32)
    w = np.zeros((len(vertices), 4), np.float32)
    j[:, :min(K, 4)] = np.take_along_axis(np.asarray(skin_joints, np.int32), order, 1)
    w[:, :min(K, 4)] = np.take_along_axis(np.asarray(skin_weights, np.float32), order, 1)
    return RenderMesh(np.asarray(vertices, np.float32), np.asarray(faces, np.int32), np.asarray(normals, np.float32),
                      np.asarray(part, np.float32), np.asarray(attr, np.float32), j, w)


def simplify(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, part: np.ndarray, attr: np.ndarray,
             skin_joints: np.ndarray, skin_weights: np.ndarray, num_joints: int, max_faces: int) -> RenderMesh:
    """The render mesh of a build mesh (shapes as in :class:`RenderMesh`, V build vertices, K <= 4
    influences) with at most about ``max_faces`` faces; the build mesh itself when it has no more, or
    when fast-simplification is not installed. Deterministic (the collapse order is)."""
    ident = (vertices, faces, normals, part, attr, skin_joints, skin_weights)
    if len(faces) <= max_faces:
        return _identity(*ident)
    try:
        import fast_simplification
    except ImportError:
        return _identity(*ident)
    from rig2wave.render.skinning import weight_matrix

    v32 = np.ascontiguousarray(vertices, np.float32)
    f32 = np.ascontiguousarray(faces, np.int32)
    _, _, collapses = fast_simplification.simplify(v32, f32, target_count=int(max_faces), return_collapses=True)
    pts, tri, groups = fast_simplification.replay_simplification(v32, f32, collapses)
    groups = np.asarray(groups, np.int64)
    n = len(pts)
    lost = groups < 0  # vertices the replay drops (a component collapsed away): the nearest kept vertex's group
    if lost.any():
        from scipy.spatial import cKDTree

        groups[lost] = cKDTree(np.asarray(pts, np.float32)).query(v32[lost])[1]
    rn = _group_mean(np.asarray(normals, np.float32), groups, n)
    rn /= np.maximum(np.linalg.norm(rn, axis=1, keepdims=True), 1e-12)
    scalars = _group_mean(np.stack([np.asarray(part, np.float32), np.asarray(attr, np.float32)], 1), groups, n)
    W = _group_mean(weight_matrix(np.asarray(skin_joints), np.asarray(skin_weights, np.float32), num_joints),
                    groups, n)
    k = min(MAX_INFLUENCES, num_joints)
    j = np.zeros((n, MAX_INFLUENCES), np.int32)
    w = np.zeros((n, MAX_INFLUENCES), np.float32)
    j[:, :k] = np.argsort(-W, axis=1, kind="stable")[:, :k]
    w[:, :k] = np.take_along_axis(W, j[:, :k], 1)
    w /= np.maximum(w.sum(1, keepdims=True), 1e-12)
    return RenderMesh(np.asarray(pts, np.float32), np.asarray(tri, np.int32), rn.astype(np.float32),
                      np.rint(scalars[:, 0]).astype(np.float32), scalars[:, 1].copy(), j, w, groups)


def character_render_mesh(character, max_faces: int | None = None) -> RenderMesh:
    """:func:`simplify` of a domain.Character's mesh (attr = ``sdi_weight``, 0 without); max_faces None:
    the build mesh itself."""
    mesh = character.mesh
    V = mesh.num_vertices
    attr = character.sdi_weight if character.sdi_weight is not None else np.zeros(V, np.float32)
    return simplify(mesh.vertices, mesh.faces, mesh.vertex_normals(), mesh.part, attr, character.skin_joints,
                    character.skin_weights, character.skeleton.num_joints,
                    len(mesh.faces) if max_faces is None else max_faces)
