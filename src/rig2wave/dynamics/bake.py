"""Baking the simulated spring chains into skin bones, so that a plain glTF skin (LBS, 4 influences)
plays the secondary motion the frames show.

The dynamics move a region vertex with fade f and segment weights w_s (``simulate.drive_vertices``) to

    y = (1 - f) x + f sum_s w_s T_s x,        T_s = [R_s | h_s - R_s h^_s]

(R_s the swing of segment s from its rigid direction to the simulated one, h_s / h^_s its simulated /
rigid head), and the skinned position is x = sum_k a_k S_k p (p the rest position, S_k the skinning
transforms, a_k the skin weights). So, exactly for LBS,

    y = sum_k (1 - f) a_k S_k p + sum_{s,k} f w_s a_k (T_s S_k) p,

a linear blend of the skeleton's bones and of "spring bones" B_{s,k} = T_s S_k (segment s carried by
joint k). Each vertex keeps its 4 largest coefficients (renormalised); every spring bone that one of
them uses brings its whole chain (segments 0..D-1 of chain c carried by joint k), a bone chain hanging
from joint k whose rest frames are the segments' rest heads (identity rotation) and whose world
transforms are G_{c,d,k}(t) = T_{c,d}(t) S_k(t) [I | h_rest_{c,d}]. Body collisions of the region
vertices (a per-vertex push-out) and the cloth's sheet smoothing and strain limit
(``simulate.Sheet``) are not representable by bones and are left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig2wave.domain import Character, skinning_transforms


@dataclass
class SpringBones:
    """Spring bones for a skin. names: B bone names; parent: (B,) parent index in the combined joint
    list (skeleton joints 0..J-1, then these bones J..J+B-1); rest_head: (B, 3) float64 metres (rest
    frames have identity rotation); skin_joints: (V, 4) int32 combined indices and skin_weights:
    (V, 4) float32 (rows sum to 1) for every vertex of the mesh (unchanged outside the regions);
    chain, segment, joint: (B,) the baked chain, its segment and the carrying joint of each bone;
    sim_joints / kin_joints: (F, C, D+1, 3) simulated and rigid chain joints; skeleton_world: (F, J, 4, 4)
    the skeleton's world transforms (references, not copies: arrays, or FrameSpool / ClipTransforms read by
    frame slices; :meth:`world` computes frame chunks)."""

    names: list[str]
    parent: np.ndarray
    rest_head: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray
    chain: np.ndarray
    segment: np.ndarray
    joint: np.ndarray
    sim_joints: np.ndarray
    kin_joints: np.ndarray
    skeleton_world: np.ndarray
    skeleton: object

    @property
    def num_bones(self) -> int:
        return len(self.names)

    def skinning(self, frames: slice) -> np.ndarray:
        """(f, J + B, 4, 4) float64 skinning transforms of the combined joints: S_k, then G_b [I | -h_rest_b]."""
        G = self.world(frames)
        G[..., :3, 3] -= np.einsum("fbij,bj->fbi", G[..., :3, :3], self.rest_head)
        S = skinning_transforms(self.skeleton, self.skeleton_world[frames]).astype(np.float64)
        return np.concatenate([S, G], axis=1)

    def world(self, frames: slice) -> np.ndarray:
        """(f, B, 4, 4) float64 world transforms G = T_s S_k [I | h_rest] of the frames in ``frames``."""
        D = self.sim_joints.shape[2] - 1
        T = segment_transforms(self.sim_joints[frames], self.kin_joints[frames])[:, self.chain * D + self.segment]
        Sk = skinning_transforms(self.skeleton, self.skeleton_world[frames])[:, self.joint].astype(np.float64)
        G = T @ Sk
        G[..., :3, 3] += np.einsum("fbij,bj->fbi", G[..., :3, :3], self.rest_head)
        return G


def segment_transforms(joints: np.ndarray, kin: np.ndarray) -> np.ndarray:
    """(F, C*D, 4, 4) float64 rigid T_s = [R_s | h_s - R_s h^_s] of every chain segment from the simulated
    and rigid chain joints (F, C, D+1, 3) (``DynamicsResult.joints`` / ``kin_joints``)."""
    from rig2wave.dynamics.simulate import _unit, swing_matrices

    F, C, D1 = joints.shape[:3]
    n = C * (D1 - 1)
    R = swing_matrices(_unit(np.diff(kin, axis=2)).reshape(F, n, 3), _unit(np.diff(joints, axis=2)).reshape(F, n, 3))
    T = np.zeros((F, n, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = joints[:, :, :-1].reshape(F, n, 3) - np.einsum("fsab,fsb->fsa", R, kin[:, :, :-1].reshape(F, n, 3))
    T[..., 3, 3] = 1.0
    return T


def bake_spring_bones(character: Character, world: np.ndarray, rig, joints: np.ndarray, kin: np.ndarray,
                      influences: int = 4, carriers: int = 2) -> SpringBones | None:
    """Spring bones of a simulation (``rig``: simulate.Rig; joints / kin: (F, C, D+1, 3)) for the
    character moved by ``world`` (F, J, 4, 4); None when no vertex is driven by the chains.
    influences: bones kept per vertex (4 for glTF; 4 + k * carriers reproduces the LBS dynamics
    exactly, k the binding's segments per vertex); carriers: how many of a vertex's strongest skin joints
    carry its spring bones."""
    b = rig.binding
    if len(b.vertex) == 0 or rig.chains.num_chains == 0:
        return None
    skel = character.skeleton
    J = skel.num_joints
    D = joints.shape[2] - 1
    a = character.skin_weights[b.vertex].astype(np.float64)  # (n, 4)
    aj = character.skin_joints[b.vertex].astype(np.int64)
    f = b.fade.astype(np.float64)[:, None]
    # candidates: the skeleton joints with (1 - f) a_k, the products (s, k) with f w_s a_k
    # the products carry the segment by the vertex's ``carriers`` strongest skin joints (renormalised)
    top = np.argsort(-a, axis=1, kind="stable")[:, :carriers]
    ac = np.take_along_axis(a, top, 1)
    ac = ac / np.maximum(ac.sum(1, keepdims=True), 1e-12)
    acj = np.take_along_axis(aj, top, 1)
    prod_c = (f * b.w)[:, :, None] * ac[:, None, :]  # (n, k, carriers)
    prod_id = J + b.seg[:, :, None] * J + acj[:, None, :]  # unique id per (segment, joint)
    coef = np.concatenate([(1.0 - f) * a, prod_c.reshape(len(a), -1)], axis=1)
    ids = np.concatenate([aj, prod_id.reshape(len(a), -1)], axis=1)
    keep = np.argsort(-coef, axis=1, kind="stable")[:, :influences]
    coef = np.take_along_axis(coef, keep, 1)
    ids = np.take_along_axis(ids, keep, 1)
    coef /= np.maximum(coef.sum(1, keepdims=True), 1e-12)
    used = np.unique(ids[(ids >= J) & (coef > 0)]) - J
    seg_used, joint_used = used // J, used % J
    pairs = np.unique(np.stack([seg_used // D, joint_used], 1), axis=0)  # (P, 2) chains x carrying joints
    if len(pairs) == 0:
        return None
    chain = np.repeat(pairs[:, 0], D)
    joint = np.repeat(pairs[:, 1], D)
    segment = np.tile(np.arange(D), len(pairs))
    B = len(chain)
    key = (chain * D + segment) * J + joint  # the product id (minus J) of each bone, sorted by construction
    parent = np.where(segment == 0, joint, J + np.arange(B) - 1)
    rest_head = rig.chains.rest[chain, segment].astype(np.float64)
    kinds = [rig.regions[int(r)].kind for r in rig.chains.region[chain]]
    names = [f"spring_{kind}_c{int(c):02d}_{skel.names[int(k)]}_{int(s)}"
             for kind, c, s, k in zip(kinds, chain, segment, joint)]
    # the region vertices' new skin; combined indices (spring bone i -> J + i)
    order = np.argsort(key)
    spring = ids >= J
    pos = order[np.minimum(np.searchsorted(key[order], np.where(spring, ids - J, 0)), B - 1)]
    new_ids = np.where(coef > 0, np.where(spring, J + pos, ids), 0)
    V, W = character.mesh.num_vertices, max(4, influences)
    sj = np.zeros((V, W), np.int32)
    sw = np.zeros((V, W), np.float32)
    sj[:, :4], sw[:, :4] = character.skin_joints, character.skin_weights
    m = ids.shape[1]  # at most 4 + k * carriers candidates
    sj[b.vertex], sw[b.vertex] = 0, 0.0
    sj[b.vertex, :m] = new_ids.astype(np.int32)
    sw[b.vertex, :m] = coef.astype(np.float32)
    return SpringBones(names, parent.astype(np.int64), rest_head, sj, sw, chain, segment, joint, joints, kin,
                       world, skel)
