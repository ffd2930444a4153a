"""Cloth-aware skinning weights: a skirt, dress or cape follows the trunk, not the thighs.

Bone heat skins a skirt to the bones inside it, i.e. the thighs: its left half to the left leg, its
right half to the right one, with a sharp seam between the legs, so plain skinning tears the sheet
there as soon as the legs part. On the cloth sheet U (body vertices of the cloth mask) the weights
are instead the screened harmonic field

    (K_UU + mu M_U) W_U = -K_UB W_B + mu M_U P_U,          mu = 1 / falloff^2          (cloth weights)

with K the cotangent stiffness (negative cotangents clamped to 0, so the field obeys the maximum
principle: weights stay in [0, 1] and rows still sum to 1), M the lumped vertex areas, W_B the bone-heat
weights of the rigid vertices next to the sheet (Dirichlet: the sheet joins them continuously; the arms'
share of them moved to the chest, so an arm hidden under a cape or resting on a skirt does not drag it) and P
the trunk target: every vertex's heat weights moved onto the nearest trunk ancestor of each joint (a
thigh's weight goes to the hips). So the waist keeps the body's weights, the influence of a border
(legs under a hem, an arm beside the skirt) decays over ``falloff`` metres into the sheet, and the
sheet itself moves with the pelvis: neighbouring vertices never get very different bone sets, and
the legs are left to the dynamics' collision to push the cloth out.

The skirt suggestion (:func:`skirt_mask`, used when no SDI mask is given) lives here too, so the build
and the dynamics (``dynamics.regions``) find the same cloth.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from rig2wave.domain import Skeleton
from rig2wave.rig.geometry import cotan_laplacian
from rig2wave.rig.skeleton import base_name

#: Joints of the trunk: cloth weight of any other joint moves to its nearest ancestor among these.
TRUNK = ("hips", "spine", "chest", "neck", "head")
BODY = 0


def trunk_of(skeleton: Skeleton) -> np.ndarray:
    """(J,) int: each joint's nearest ancestor-or-self whose base name is a trunk joint (the root when
    none is)."""
    out = np.zeros(skeleton.num_joints, np.int64)
    for j in range(skeleton.num_joints):  # a few dozen joints
        k = j
        while base_name(skeleton.names[k]) not in TRUNK and skeleton.parents[k] >= 0:
            k = int(skeleton.parents[k])
        out[j] = k
    return out


def clamped_stiffness(vertices: np.ndarray, faces: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """Cotangent stiffness with its negative cotangent weights clamped to 0 (an M-matrix: discrete
    maximum principle on marching-cubes slivers), and the lumped vertex areas (V,) m²."""
    K, mass = cotan_laplacian(vertices, faces)
    off = K.tocoo()
    keep = (off.row != off.col) & (off.data < 0)  # a positive off-diagonal is a negative cotangent
    A = sp.coo_matrix((-off.data[keep], (off.row[keep], off.col[keep])), shape=K.shape).tocsr()
    A.sum_duplicates()
    return (sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A).tocsr(), mass


def cloth_weights(vertices: np.ndarray, faces: np.ndarray, cloth: np.ndarray, W: np.ndarray,
                  target: np.ndarray, falloff: float, shrink: float = 0.03,
                  border: np.ndarray | None = None, keep: int = 4) -> np.ndarray:
    """The (cloth weights) field: vertices (V, 3) metres, faces (T, 3), cloth (V,) bool (the sheet U),
    W (V, B) dense skinning weights (rows sum to 1), target (V, B) the trunk target P (rows sum to 1),
    falloff metres; border (V, B): the values the sheet joins at its rigid neighbours (default W; the
    build passes W with the arms' weight moved to the chest: an arm under a cape does not drag it). On the sheet every weight is then lowered by ``shrink`` (at 0 dropped) and the row
    renormalised: a continuous cut of the field's faint far tails, so that keeping 4 influences does
    not switch a joint on and off between neighbours. Returns (V, B): W with the sheet's rows
    replaced; other rows untouched."""
    U = np.nonzero(cloth)[0]
    out = W.copy()
    if len(U) == 0:
        return out
    f = np.asarray(faces, np.int64)
    f = f[cloth[f].any(axis=1)]  # only faces touching the sheet couple its rows
    K, mass = clamped_stiffness(vertices, f)
    K = K.tocsr()
    KU = K[U]
    B = np.setdiff1d(np.unique(KU.indices), U)  # rigid neighbours of the sheet (Dirichlet)
    mu = 1.0 / float(falloff) ** 2
    A = (KU[:, U] + sp.diags(mu * mass[U])).tocsc()
    rhs = mu * mass[U, None] * target[U]
    if len(B):
        rhs -= KU[:, B] @ (W if border is None else border)[B]
    lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    WU = np.clip(lu.solve(rhs), 0.0, None)
    WU /= np.maximum(WU.sum(axis=1, keepdims=True), 1e-12)
    cut = np.full(len(U), float(shrink))
    if WU.shape[1] > keep:
        cut = np.maximum(cut, -np.partition(-WU, keep, axis=1)[:, keep])
    WU = np.maximum(WU - cut[:, None], 0.0)
    out[U] = WU / np.maximum(WU.sum(axis=1, keepdims=True), 1e-12)
    return out


def trunk_target(W: np.ndarray, skin_j: np.ndarray, skeleton: Skeleton, keep_legs: bool = False) -> np.ndarray:
    """(V, B) the weights W (V, B) over skinning joints ``skin_j`` (B,), each column's weight moved to
    its joint's trunk ancestor (``trunk_of``); a trunk joint that skins nothing passes it further up.
    keep_legs: the joints hanging from the root (legs) keep their weight, only arms etc. move."""
    col_of = {int(j): k for k, j in enumerate(skin_j)}
    tr = trunk_of(skeleton)
    P = np.zeros_like(W)
    for k, j in enumerate(skin_j):
        t = int(tr[int(j)])
        if keep_legs and skeleton.parents[t] < 0:
            t = int(j)
        while t not in col_of and skeleton.parents[t] >= 0:
            t = int(skeleton.parents[t])
        P[:, col_of.get(t, k)] += W[:, k]
    return P


def cloth_sheet(vertices: np.ndarray, part: np.ndarray, sdi: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """(V,) bool: the cloth that hangs, i.e. body vertices (``part == 0``) with SDI weight ``sdi`` (V,) > 0
    no higher than the spine joint (the waist). SDI on the body above it is the torso behind long hair
    or a bodice: tight on the body, skinned and moved like it."""
    names = list(skeleton.names)
    j = names.index("spine") if "spine" in names else names.index("hips") if "hips" in names else None
    below = np.ones(len(vertices), bool) if j is None else vertices[:, 1] <= skeleton.rest_positions[j, 1]
    return (np.asarray(sdi) > 0) & (np.asarray(part) == BODY) & below


def smoothstep(x: np.ndarray) -> np.ndarray:
    """3x^2 - 2x^3 of x clipped to [0, 1], elementwise: 0 -> 0, 1 -> 1, zero slope at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def skirt_mask(vertices: np.ndarray, part: np.ndarray, skeleton: Skeleton, dominant: np.ndarray) -> np.ndarray | None:
    """Weights (V,) float32 of a suggested skirt: body mesh that fills the gap between the thighs well below
    the hip joints (a plain pair of legs parts there) in a narrow strip midway between them; 0 at the hips, 1 at
    the hem; vertices whose dominant skinning joint (``dominant`` (V,) joint indices) is not a trunk or leg joint
    (arms) are excluded.
    None when the legs part close below the hips (no skirt) or a leg joint is missing."""
    names = list(skeleton.names)
    need = ("hips", "left_up_leg", "right_up_leg", "left_leg", "right_leg")
    if any(n not in names for n in need):
        return None
    idx = {n: names.index(n) for n in need}
    P = skeleton.rest_positions
    body = part == BODY
    v = vertices
    x_mid = 0.5 * (P[idx["left_up_leg"], 0] + P[idx["right_up_leg"], 0])
    half_gap = 0.5 * abs(P[idx["left_up_leg"], 0] - P[idx["right_up_leg"], 0])
    y_hip = float(min(P[idx["left_up_leg"], 1], P[idx["right_up_leg"], 1]))
    y_knee = float(max(P[idx["left_leg"], 1], P[idx["right_leg"], 1]))
    thigh = y_hip - y_knee
    if thigh <= 0 or half_gap <= 0:
        return None
    # a narrow strip: a wider one (0.35 x the hip gap) caught the inner sides of fat thighs (char1: a skirt on a
    # pair of legs) and of shins close together below a knee-length skirt (char2: the shins were cloth)
    centre = body & (np.abs(v[:, 0] - x_mid) < 0.15 * half_gap) & (v[:, 1] < y_hip) & (v[:, 1] > y_knee - thigh)
    if not centre.any():
        return None
    y_hem = float(v[centre, 1].min())
    if y_hem > y_hip - 0.4 * thigh:  # the legs part close below the hips: no skirt
        return None
    leg_or_trunk = [i for i, n in enumerate(names) if n in ("hips", "spine", "left_up_leg", "right_up_leg",
                                                            "left_leg", "right_leg")]
    y_top = float(P[idx["hips"], 1])
    sel = body & (v[:, 1] <= y_top) & (v[:, 1] >= y_hem) & np.isin(dominant, leg_or_trunk)
    w = np.where(sel, smoothstep((y_top - v[:, 1]) / max(y_top - y_hem, 1e-3)), 0.0).astype(np.float32)
    return w if (w > 0).any() else None
