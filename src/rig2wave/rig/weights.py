"""Skinning weights by bone heat (Baran & Popović 2007, "Pinocchio"), per mesh component.

For every joint j that skins (not a landmark) we solve, on each closed component of the mesh,

    (K + M H) w_j = M H p_j                                                        (bone heat)

with K the cotangent stiffness matrix (= -Δ integrated), M the lumped vertex areas,
H = diag(c / d_v²) (c = ``heat_scale``; Pinocchio uses c = 1) where d_v is the distance from vertex v
to its nearest *visible* bone (H = 0 where no bone is visible), and p_j(v) = 1 when that bone is j. Visibility is tested with the even-odd rule on z-ray crossings
of the component itself (``ZCrossings``): the segment from the vertex to the bone must stay inside.
One sparse LU factorisation serves every bone; its triangular factors are applied to all
right-hand sides at once (:func:`lu_solve_many`; 1.2-2x faster than ``SuperLU.solve`` here).

Then, so that weights never leak across the torso, each vertex keeps only joints on its own side:
a vertex whose nearest visible bone is on the character's right keeps no weight of a left-side
joint and vice versa (torso vertices keep both). Hair components (``part == 1``) see only ``head``
and ``neck`` with plain Euclidean heat (a hair shell contains no bone). An arm drawn over the body, its own
surface in front of the torso (``part`` in ``domain.LIMB_PARTS``), sees only its own arm's joints (shoulder,
arm, forearm, hand of its side): the other arm crossing it is no bone of its own. At last the ``max_influences``
largest weights are kept and renormalised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu, spsolve_triangular

from rig2wave.config import check_range
from rig2wave.domain import LANDMARK_JOINTS, LIMB_PARTS, Mesh, Skeleton
from rig2wave.errors import ConfigError, InputError
from rig2wave.rig.geometry import ZCrossings, connected_components, cotan_laplacian, edge_lengths, point_segment_distance
from rig2wave.rig.skeleton import base_name, joint_side

HAIR_JOINTS = ("head", "neck")


@dataclass
class RigConfig:
    """Skinning-weight parameters.

    max_influences: joints kept per vertex (glTF JOINTS_0 holds 4);
    min_weight: weights below this are dropped before renormalising (removes far, tiny influences);
    heat_scale: c in H = c / d² (Pinocchio: 1); larger keeps weights more local, so an arm drags
    less of the torso or a wide skirt beside it (3: mean arm weight on the example's waist 0.05
    instead of 0.10), at the price of sharper bends;
    candidates: nearest bones tested for visibility per vertex;
    visibility_samples: points tested along each vertex-to-bone segment;
    cloth_falloff: metres over which the bone-heat weights of the rigid parts around a cloth sheet
    (skirt, dress, cape: the SDI mask's body part, or the suggested skirt) fade into the sheet's trunk
    weights (``rig.cloth``); 0 keeps plain bone heat on cloth;
    hand_extension / foot_extension: length of the end bone past the wrist / ankle, as a fraction
    of the forearm / shin length.
    """

    max_influences: int = 4
    min_weight: float = 0.01
    heat_scale: float = 3.0
    candidates: int = 3
    visibility_samples: int = 10
    hand_extension: float = 0.5
    foot_extension: float = 0.3
    cloth_falloff: float = 0.12

    def validate(self) -> None:
        if not 1 <= int(self.max_influences) <= 4:
            raise ConfigError(f"rig.max_influences = {self.max_influences!r} must be 1..4 (glTF JOINTS_0)")
        check_range("rig", "min_weight", self.min_weight, 0.0, 0.2)
        check_range("rig", "heat_scale", self.heat_scale, 0.01, 1000.0)
        check_range("rig", "candidates", self.candidates, 1, 16)
        check_range("rig", "visibility_samples", self.visibility_samples, 2, 64)
        check_range("rig", "hand_extension", self.hand_extension, 0.0, 2.0)
        check_range("rig", "foot_extension", self.foot_extension, 0.0, 2.0)
        check_range("rig", "cloth_falloff", self.cloth_falloff, 0.0, 10.0)


def bone_segments(skeleton: Skeleton, cfg: RigConfig, exclude=()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segments that stand for each skinning joint's bone (``exclude``: joints that skin nothing,
    e.g. the virtual limbs of a drawing without arms).

    A joint's bone runs to each of its skinning children (hips -> spine and both up-legs); the
    head's runs to head_top; an end joint (hand, foot) gets an extension along its parent's
    direction. Returns (a (S, 3), b (S, 3), joint (S,) int) in float64 metres."""
    P = skeleton.rest_positions.astype(np.float64)
    a, b, owner = [], [], []
    for j, name in enumerate(skeleton.names):
        if name in LANDMARK_JOINTS or name in exclude:
            continue
        kids = skeleton.children(j)
        skin_kids = [c for c in kids if skeleton.names[c] not in LANDMARK_JOINTS and skeleton.names[c] not in exclude]
        ends = [P[c] for c in skin_kids]
        if not ends:
            tops = [c for c in kids if skeleton.names[c] == "head_top"]
            if tops:
                ends = [P[tops[0]]]
            elif skeleton.parents[j] >= 0:
                frac = cfg.foot_extension if base_name(name).endswith("foot") else cfg.hand_extension
                tip = P[j] + frac * (P[j] - P[skeleton.parents[j]])
                tip[1] = max(tip[1], min(P[j, 1], 0.0))
                ends = [tip]
            else:
                ends = [P[j]]
        for e in ends:
            a.append(P[j])
            b.append(e)
            owner.append(j)
    return np.array(a), np.array(b), np.array(owner, np.int64)


def lu_solve_many(lu, B: np.ndarray) -> np.ndarray:
    """X with A X = B for a SuperLU factorisation ``lu`` of A (Pr A Pc = L U) and B (n, k).

    Same result as ``lu.solve(B)``, but both triangular solves run over all k columns at once."""
    c = np.empty_like(B)
    c[lu.perm_r] = B
    y = spsolve_triangular(lu.L.tocsr(), c, lower=True, unit_diagonal=True)
    z = spsolve_triangular(lu.U.tocsr(), y, lower=False)
    return z[lu.perm_c]


def _heat_solve(vertices, faces, H, P) -> np.ndarray:
    """Solve (K + M H) W = M H P on one component; vertices (n, 3), H (n,), P (n, B) -> (n, B)."""
    K, mass = cotan_laplacian(vertices, faces)
    MH = mass * H
    A = (K + sp.diags(MH)).tocsc()
    W = np.zeros_like(P)
    cols = np.nonzero(P.any(axis=0))[0]  # bones this component's heat reaches; the rest stay 0
    if len(cols) == 1:
        W[:, cols[0]] = 1.0
    elif len(cols):
        # A is symmetric positive definite: symmetric ordering, no pivoting (much less fill)
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        W[:, cols[:-1]] = lu_solve_many(lu, MH[:, None] * P[:, cols[:-1]])
        # partition of unity: (K + MH) 1 = MH 1 = MH P 1 (K 1 = 0), so the weights sum to 1 and the
        # last bone's column needs no solve
        W[:, cols[-1]] = 1.0 - W[:, cols[:-1]].sum(axis=1)
    return W


def compute_skin_weights(mesh: Mesh, skeleton: Skeleton, cfg: RigConfig | None = None, exclude=(),
                         cloth: np.ndarray | None = None):
    """Bone-heat skinning weights with at most ``cfg.max_influences`` joints per vertex (joints in
    ``exclude``, e.g. virtual limbs, get no weight); on cloth the weights of ``rig.cloth`` (cloth: (V,)
    SDI weight, its body vertices > 0 are the sheet; None or all 0: the suggested skirt, if any).

    Returns (skin_joints (V, 4) int32 joint indices, skin_weights (V, 4) float32): rows sum to 1,
    weights in [0, 1] sorted in decreasing order, unused slots weight 0 and joint 0.
    """
    cfg = cfg or RigConfig()
    cfg.validate()
    V = mesh.num_vertices
    verts = mesh.vertices.astype(np.float64)
    faces = mesh.faces.astype(np.int64)
    seg_a, seg_b, seg_joint = bone_segments(skeleton, cfg, frozenset(exclude))
    skin_j = np.unique(seg_joint)  # skinning joints, column order of the weight matrix
    col_of = {int(j): k for k, j in enumerate(skin_j)}
    seg_col = np.array([col_of[int(j)] for j in seg_joint])
    B = len(skin_j)
    sides = np.array([joint_side(skeleton.names[j]) for j in skin_j])
    hair_cols = [col_of[skeleton.index(n)] for n in HAIR_JOINTS if n in skeleton.names and skeleton.index(n) in col_of]
    if not hair_cols:
        raise InputError("the skeleton has no head/neck joint to carry the hair layer")

    limb_joints = {side: [j for j, n in enumerate(skeleton.names) if base_name(n) in
                          (f"{side}_shoulder", f"{side}_arm", f"{side}_forearm", f"{side}_hand")] for side in LIMB_PARTS}
    W = np.zeros((V, B))
    comp = connected_components(V, faces)
    face_comp = comp[faces[:, 0]]
    order = np.argsort(face_comp, kind="stable")
    bounds = np.searchsorted(face_comp[order], np.arange(comp.max() + 2))
    for c in range(comp.max() + 1):
        cf = faces[order[bounds[c]:bounds[c + 1]]]
        vids = np.unique(cf)
        if len(vids) == 0:  # an isolated vertex: rigid with its nearest bone
            vids = np.nonzero(comp == c)[0]
            d, _ = point_segment_distance(verts[vids], seg_a, seg_b)
            W[vids, seg_col[np.argmin(d, axis=1)]] = 1.0
            continue
        local = np.full(V, -1, np.int64)
        local[vids] = np.arange(len(vids))
        lf = local[cf]
        p = verts[vids]
        is_hair = np.mean(mesh.part[vids] == 1) > 0.5
        limb = next((side for side, p in LIMB_PARTS.items() if np.mean(mesh.part[vids] == p) > 0.5), None)
        if is_hair:
            allowed = np.isin(seg_col, hair_cols)
        elif limb is not None and np.isin(seg_joint, limb_joints[limb]).any():
            allowed = np.isin(seg_joint, limb_joints[limb])
        else:
            allowed = np.ones(len(seg_col), bool)
        d_seg, t_seg = point_segment_distance(p, seg_a[allowed], seg_b[allowed])
        cols = seg_col[allowed]
        d_bone = np.full((len(p), B), np.inf)  # distance to each bone (min over its segments)
        np.minimum.at(d_bone.T, cols, d_seg.T)
        nearest = np.argmin(d_bone, axis=1)
        d_near = d_bone[np.arange(len(p)), nearest]
        if not is_hair:
            vis_col, vis_d = _nearest_visible(p, lf, d_seg, t_seg, seg_a[allowed], seg_b[allowed], cols, cfg)
            if (vis_col >= 0).any():
                nearest, d_near = vis_col, vis_d
        seen = nearest >= 0
        h = cfg.heat_scale / np.maximum(d_near, 1e-4) ** 2
        H = np.where(seen, h, 0.0)
        Pm = np.zeros((len(p), B))
        Pm[np.nonzero(seen)[0], nearest[seen]] = 1.0
        Wc = _heat_solve(p, lf, H, Pm)
        if is_hair:
            keep = np.zeros(B, bool)
            keep[hair_cols] = True
            Wc[:, ~keep] = 0.0
        fallback = np.argmin(d_bone, axis=1)  # Euclidean-nearest allowed bone
        if not is_hair:  # no weight across the torso: drop joints of the opposite side
            own = sides[np.where(seen, nearest, fallback)]
            opposite = np.where(own == "right", "left", np.where(own == "left", "right", "none"))
            Wc[sides[None, :] == opposite[:, None]] = 0.0
        Wc = np.clip(Wc, 0.0, None)
        empty = Wc.sum(axis=1) <= 0.0  # heat reached nothing: rigid with the nearest bone
        Wc[np.nonzero(empty)[0], fallback[empty]] = 1.0
        W[vids] = Wc
    if cfg.cloth_falloff > 0:
        W = _cloth(mesh, skeleton, W, skin_j, cloth, cfg.cloth_falloff, cfg.max_influences)
    return _top_k(W, skin_j, cfg)


def _cloth(mesh: Mesh, skeleton: Skeleton, W: np.ndarray, skin_j: np.ndarray, cloth, falloff: float,
           keep: int) -> np.ndarray:
    """W (V, B) with the cloth sheet's rows replaced by the (cloth weights) field of ``rig.cloth``."""
    from rig2wave.rig.cloth import cloth_sheet, cloth_weights, skirt_mask, trunk_target

    given = cloth is not None and np.any(np.asarray(cloth) > 0)
    if not given:
        cloth = skirt_mask(mesh.vertices, mesh.part, skeleton, skin_j[np.argmax(W, axis=1)])
        if cloth is None:
            return W
    sheet = cloth_sheet(mesh.vertices, mesh.part, cloth, skeleton)
    if not sheet.any():
        return W
    return cloth_weights(mesh.vertices.astype(np.float64), mesh.faces, sheet, W,
                         trunk_target(W, skin_j, skeleton), falloff,
                         border=trunk_target(W, skin_j, skeleton, keep_legs=True), keep=keep)


def _nearest_visible(p, lf, d_seg, t_seg, a, b, cols, cfg):
    """Per vertex: column and distance of the nearest bone whose segment is visible, or -1."""
    n = len(p)
    k = min(cfg.candidates, d_seg.shape[1])
    cand = np.argsort(d_seg, axis=1)[:, :k]  # (n, k) nearest segments
    rows = np.arange(n)[:, None]
    q = a[cand] + t_seg[rows, cand][..., None] * (b[cand] - a[cand])  # closest bone points (n, k, 3)
    cell = float(np.median(edge_lengths(p, lf)))
    zc = ZCrossings.build(p, lf, cell)
    ts = np.linspace(0.15, 0.95, cfg.visibility_samples)
    samples = p[:, None, None, :] + ts[None, None, :, None] * (q - p[:, None, :])[:, :, None, :]
    vis = zc.inside(samples.reshape(-1, 3)).reshape(n, k, len(ts)).all(axis=2)
    first = np.argmax(vis, axis=1)
    any_vis = vis.any(axis=1)
    seg = cand[np.arange(n), first]
    col = np.where(any_vis, cols[seg], -1)
    dist = np.where(any_vis, d_seg[np.arange(n), seg], np.inf)
    return col, dist


def _top_k(W: np.ndarray, skin_j: np.ndarray, cfg: RigConfig):
    """Keep the max_influences largest weights per row, drop those under min_weight, renormalise."""
    V, B = W.shape
    W = np.clip(W, 0.0, None)
    W /= W.sum(axis=1, keepdims=True)
    k = min(cfg.max_influences, B)
    idx = np.argsort(-W, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(W, idx, axis=1)
    w[:, 1:][w[:, 1:] < cfg.min_weight] = 0.0
    w /= w.sum(axis=1, keepdims=True)
    joints = np.zeros((V, 4), np.int32)
    weights = np.zeros((V, 4), np.float64)
    joints[:, :k] = skin_j[idx]
    weights[:, :k] = w
    joints[weights == 0.0] = 0
    weights32 = weights.astype(np.float32)
    # float32 rounding: put the residual on the largest weight so rows sum to 1 within 1e-7
    weights32[:, 0] += (1.0 - weights32.astype(np.float64).sum(axis=1)).astype(np.float32)
    return joints, weights32
