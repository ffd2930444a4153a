"""``simulate``: secondary dynamics on top of skinning, pure numpy.

Per call: find the regions (SDI masks or suggestions), build chains through them, bind the
region vertices to the chains, fit the body capsules, then run the spring-bone chains at the
fixed internal rate against the body motion (interpolated between frames), and move each region
vertex by  fade(v) * (chain-driven position - skinned position).  Vertices outside every region
are returned bit-for-bit as skinned. Cloth ("skirt" regions) is driven, collided and strain-limited on a
coarse lattice of its sheet (``dynamics.lattice``), its vertices following by interpolation.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from rig2wave.domain import Character, skinning_transforms
from rig2wave.dynamics.chains import (Binding, Chains, bind_vertices, build_chains, lateral_links,
                                      point_segment_distance, smooth_binding)
from rig2wave.dynamics.colliders import Capsules, body_capsules, fit_radii, push_out_frames, rest_sides
from rig2wave.dynamics.lattice import Lattice, build_lattice, node_rotations, solve, strain_limit
from rig2wave.dynamics.config import BEND_MIN, LINK_RANGE, REACH_MIN, LINK_STIFFNESS, DynamicsConfig
from rig2wave.dynamics.regions import Region, find_regions
from rig2wave.dynamics.springbone import (ChainParams, StrandParams, hang_share, relax, rest_bias, rest_correction,
                                          step, strand_relax, strand_step)
from rig2wave.errors import ConfigError, InputError
from rig2wave.io.spool import FrameSpool
from rig2wave import runtime


@dataclass
class DynamicsResult:
    """vertices: (F, V, 3) float32 metres; weight: (V,) float32 region weight (0 = rigid);
    joints / kin_joints: (F, C, D+1, 3) simulated and rigid chain joints; report: JSON-able
    summary (regions, whether they were suggested, notes, chain counts, seconds); rig: the regions,
    chains and vertex binding simulated (None when nothing was; ``dynamics.bake`` reads it)."""

    vertices: np.ndarray
    weight: np.ndarray
    joints: np.ndarray
    kin_joints: np.ndarray
    report: dict = field(default_factory=dict)
    rig: "Rig | None" = None


@dataclass
class Rig:
    """Everything built once per character: regions, chains, binding, capsules, parameters."""

    regions: list[Region]
    notes: list[str]
    chains: Chains
    binding: Binding
    capsules: Capsules
    params: ChainParams
    vertex_radius: np.ndarray  # (R, K) capsule radii for region vertices, per region (the floor)
    point_radius: np.ndarray  # (n, K) per bound vertex: never nearer a bone than at rest, nor than the body
    sheet: "Sheet | None" = None  # the cloth vertices' lattice (None: no cloth region)
    strand: np.ndarray | None = None  # (C,) bool: chains simulated as hair strands (``strands``), not springs
    strands: StrandParams | None = None  # the strands' constants (chains ``strand``, in order)
    point_side: "np.ndarray | None" = None  # (n, K, 3) float32 per bound vertex: its rest side of each bone


@dataclass
class Sheet:
    """The bound vertices of the cloth ("skirt") regions as one sheet: index (m,) into the binding's order;
    lattice: its coarse lattice (``dynamics.lattice``): the cloth's displacement is taken at the lattice's
    nodes, stretch and collision are solved there, and the sheet's vertices follow by interpolation."""

    index: np.ndarray
    lattice: Lattice
    edges: np.ndarray  # (E, 2) local indices of the mesh edges inside the sheet
    rest: np.ndarray  # (E,) their rest lengths (m), slivers floored at a quarter of the median edge
    rest_pos: np.ndarray  # (m, 3) the sheet's rest vertices (m)

    @property
    def node(self) -> np.ndarray:
        """(N,) the nodes' positions in the binding's order."""
        return self.index[self.lattice.node]

    def follow(self, Pn: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The sheet's vertices (F, m, 3) following its nodes Pn (F, N, 3) as an embedded deformation
        (Sumner et al. 2007): vertex v goes to sum_n W_vn (P_n + R_n (v0 - n0)) + (1 - sum_n W_vn) x_v, with W
        the interpolation weights (lattice.interp), R_n each node's rotation from rest (lattice.node_rotations),
        v0 / n0 rest positions and x (F, m, 3) the skinned vertices (the border, where the weights sum to less
        than 1, blends into them). Inside, the sheet takes the lattice's shape, not the skinning's (whose weights
        change between the legs: seams where the legs part)."""
        F, N, _ = Pn.shape
        m = len(self.index)
        W = self.lattice.interp
        n0 = self.rest_pos[self.lattice.node]
        R = node_rotations(Pn, self.lattice, n0)  # (F, N, 3, 3)
        t = Pn - np.einsum("fnab,nb->fna", R, n0)  # P_n - R_n n0
        X = np.concatenate([R.reshape(F, N, 9), t], -1).transpose(1, 0, 2).reshape(N, F * 12)
        Q = (W @ X).reshape(m, F, 12).transpose(1, 0, 2)  # (F, m, 12): sum_n W_vn [R_n | t_n]
        v0 = self.rest_pos
        s = np.asarray(W.sum(axis=1)).ravel()
        y = np.einsum("fmab,mb->fma", Q[..., :9].reshape(F, m, 3, 3), v0) + Q[..., 9:]
        return y + (1.0 - s)[None, :, None] * x


def _sheet(regions: list[Region], binding: Binding, vertices: np.ndarray, faces: np.ndarray, part: np.ndarray,
           radius_m: float) -> Sheet | None:
    """The Sheet of the bound vertices of every "skirt" region (None when there are none or radius_m is 0):
    lattice nodes SHEET_NODE_SPACING x radius_m apart, interpolated over radius_m."""
    kinds = np.array([r.kind == "skirt" for r in regions] + [False])
    idx = np.nonzero(kinds[binding.region])[0]
    if len(idx) == 0 or radius_m <= 0:
        return None
    V = len(vertices)
    local = np.full(V, -1)
    local[binding.vertex[idx]] = np.arange(len(idx))
    P = vertices[binding.vertex[idx]]
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    e = np.unique(np.sort(local[e], axis=1), axis=0)
    e = e[e[:, 0] >= 0]
    outside = vertices[(part == 0) & (local < 0)]
    L0 = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1)
    L0 = np.maximum(L0, 0.25 * float(np.median(L0))) if len(L0) else L0
    return Sheet(idx, build_lattice(P, e, outside, SHEET_NODE_SPACING * radius_m, radius_m), e, L0, P)


def _check_inputs(character: Character, world: np.ndarray, skinned: np.ndarray | None, fps: float) -> None:
    """world (F, J, 4, 4), skinned (F, V, 3) (None: not given) and fps checked, one-line errors."""
    J, V = character.skeleton.num_joints, character.mesh.num_vertices
    if world.ndim != 4 or world.shape[1:] != (J, 4, 4):
        raise InputError(f"dynamics: world transforms must be (F, {J}, 4, 4), got {world.shape}")
    if skinned is not None and skinned.shape != (world.shape[0], V, 3):
        raise InputError(f"dynamics: skinned vertices must be ({world.shape[0]}, {V}, 3), got {skinned.shape}")
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"dynamics: fps must be a positive number, got {fps!r}")
    finite = all(np.isfinite(world[f0:f0 + 256]).all() for f0 in range(0, world.shape[0], 256))  # chunks: world
    if not (finite and (skinned is None or np.isfinite(skinned).all())):  # may be computed per frame chunk
        raise InputError("dynamics: the motion holds NaN/inf values; check the motion file")


def _start(character: Character, cfg: DynamicsConfig, rig: Rig | None) -> tuple[Rig | None, np.ndarray, dict]:
    """The rig (None with mode "off" or when no chain was found), the (V,) region weight and the report;
    prints the region notes; mode "on" without a region is a ConfigError."""
    V = character.mesh.num_vertices
    if cfg.mode == "off":
        return None, np.zeros(V, np.float32), {"mode": "off", "regions": [], "suggested": False,
                                                "notes": ["dynamics: off"]}
    rig = rig or build_rig(character, cfg)
    report = {"mode": cfg.mode, "preset": cfg.preset, "regions": [r.describe() for r in rig.regions],
              "suggested": any(r.source == "suggested" for r in rig.regions), "notes": list(rig.notes),
              "chains": rig.chains.num_chains, "segments": cfg.segments, "time_step_s": cfg.time_step}
    weight = np.zeros(V, np.float32)
    weight[rig.binding.vertex] = rig.binding.fade
    if rig.chains.num_chains == 0 and cfg.mode == "on":
        raise ConfigError("dynamics mode 'on' but no dynamic region was found: give SDI masks "
                          "(--sdi-front/--sdi-back), draw a hair layer, or use --dynamics auto")
    for note in rig.notes:
        runtime.info(note)
    return (rig if rig.chains.num_chains else None), weight, report


def _rest_radius(points: np.ndarray, A: np.ndarray, B: np.ndarray, body: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """(n, K) collision radii of ``points`` (n, 3) against rest capsules A-B (K, 3): each point keeps
    at least its rest distance from a bone, up to the body radius (K,), and never less than ``floor``
    ((n, K) or (K,)); 0 stays 0 (a disabled capsule)."""
    d, _ = point_segment_distance(points[:, None, :].astype(np.float64), A[None], B[None])
    return np.where(floor > 0, np.maximum(floor, np.minimum(body[None], d)), 0.0)


def spring_constants(reach: np.ndarray, stiffness: float, taper: float = 1.0) -> np.ndarray:
    """(c, D) spring constants K_j (1/s^2) of chain particles at rest distances ``reach`` (c, D) metres from
    their root: K_j = s(u_j) / R_j with the restoring acceleration s(u) = stiffness (1 - (1 - taper) u)
    falling linearly from ``stiffness`` (m/s^2) at the root to taper x stiffness at the tip (u_j = R_j / max_j R_j),
    so a rigidly deflected strand is pulled back less towards its tip (springbone.py)."""
    R = np.maximum(reach, 1e-3)
    u = R / R.max(axis=1, keepdims=True)
    return stiffness * (1.0 - (1.0 - taper) * u) / R


def build_rig(character: Character, cfg: DynamicsConfig) -> Rig:
    mesh, sk = character.mesh, character.skeleton
    regions, notes = find_regions(character, cfg.regions, cfg.fade_m)
    chains = build_chains(regions, mesh.vertices, sk.rest_positions,
                          {"hair": cfg.chains_hair, "skirt": cfg.chains_skirt}, cfg.segments,
                          {"hair": cfg.spacing_hair_m, "skirt": cfg.spacing_m})
    binding = bind_vertices(regions, chains, mesh.vertices)
    binding = smooth_binding(binding, mesh.faces, chains.num_chains * cfg.segments, cfg.smooth_binding)
    capsules = body_capsules(character)
    rest_joints = sk.rest_positions.astype(np.float64)
    A0, B0 = capsules.endpoints(rest_joints)
    C, D = chains.num_chains, cfg.segments
    K = np.zeros((C, D))
    grav = np.zeros((C, 3))
    hold = np.zeros((C, 3))
    drag = np.zeros(C)
    collide = np.zeros((C, len(capsules.radius)))
    vertex_radius = np.zeros((len(regions), len(capsules.radius)))
    point_radius = np.zeros((len(binding.vertex), len(capsules.radius)))
    reach = np.linalg.norm(chains.rest[:, 1:] - chains.rest[:, :1], axis=-1)  # (C, D) rest distance to root
    cloth_caps = np.array([sk.names[a] in CLOTH_BONES for a in capsules.joints[:, 0]], bool)
    for i, r in enumerate(regions):
        ci = chains.region == i
        if not ci.any():
            continue
        prm = cfg.params(r.kind)
        g = np.array(prm.gravity)
        K[ci] = spring_constants(reach[ci], prm.stiffness, prm.taper)
        grav[ci], drag[ci] = g, prm.drag
        hold[ci] = -g if prm.hold_shape else 0.0
        bi = binding.region == i
        pts = np.concatenate([mesh.vertices[binding.vertex[bi]], chains.rest[ci, 1:].reshape(-1, 3)])
        rad = fit_radii(capsules, rest_joints, pts, margin=prm.radius) if cfg.collide else np.zeros_like(capsules.radius)
        vertex_radius[i] = rad
        # cloth keeps its rest distance from every limb, even one its region's fit had to disable for
        # the chains (a vertex at the leg's junction): floor > 0 keeps the capsule
        floor = np.where(capsules.radius > 0, np.maximum(rad, 1e-9), 0.0) if r.kind == "skirt" else rad
        if r.kind == "skirt":  # cloth collides with the trunk and the legs only (CLOTH_BONES)
            floor = np.where(cloth_caps, floor, 0.0)
        point_radius[bi] = _rest_radius(mesh.vertices[binding.vertex[bi]], A0, B0, capsules.radius, floor)
        # chain particles keep the region's radii: per-particle rest radii made the chains 3x more
        # sensitive to the frame rate (the body is interpolated between frames inside the steps)
        collide[ci] = np.where(rad > 0, rad + prm.radius, 0.0)[None]
    strand = np.array([cfg.hair_model == "strands" and regions[int(i)].kind == "hair" for i in chains.region], bool)
    if C and K[~strand].max(initial=0.0) * cfg.time_step ** 2 > 0.5:
        raise ConfigError(f"dynamics: stiffness too high for time_step {cfg.time_step:.5f} s (spring constant "
                          f"{K.max():.0f}/s^2 on a {reach.min():.3f} m chain); lower the stiffness or the time_step")
    links, link_rest = lateral_links(chains) if cfg.links else (np.zeros((0, 2), np.int64), np.zeros((0, D)))
    kinds = [regions[int(chains.region[a])].kind for a in links[:, 0]]
    link_range = np.array([LINK_RANGE[k] for k in kinds], np.float64).reshape(-1, 2)
    skip = np.linalg.norm(chains.rest[:, 2:] - chains.rest[:, :-2], axis=-1)  # (C, D-1) joints k-1 .. k+1
    bend_frac = np.array([BEND_MIN[regions[int(i)].kind] for i in chains.region], np.float64).reshape(-1, 1)
    reach_frac = np.array([REACH_MIN[regions[int(i)].kind] for i in chains.region], np.float64).reshape(-1, 1)
    hang = np.zeros((0, 0))
    if cfg.hair_model == "hang":  # hair holds its shape against gravity by its springs' share only
        hair = np.array([regions[int(i)].kind == "hair" for i in chains.region], bool).reshape(-1, 1)
        hang = np.where(hair, hang_share(K, np.maximum(reach, 1e-3), grav), 0.0)
    params = ChainParams(K, grav, hold, drag, chains.lengths, collide, links, link_rest, link_range,
                         LINK_STIFFNESS / cfg.time_step ** 2, bend_frac * skip, reach_frac * reach, hang)
    sheet = _sheet(regions, binding, mesh.vertices.astype(np.float64), mesh.faces, mesh.part, cfg.cloth_smooth_m)
    strands = _strand_params(chains, strand, params, cfg) if strand.any() else None
    side = rest_sides(mesh.vertices[binding.vertex].astype(np.float64), A0, B0,
                      np.where(capsules.radius > 0, SIDE_REACH, 0.0) * np.maximum(capsules.radius, 1e-12))
    return Rig(regions, notes, chains, binding, capsules, params, vertex_radius, point_radius, sheet, strand, strands,
               side)


def _strand_params(chains: Chains, strand: np.ndarray, params: ChainParams, cfg: DynamicsConfig) -> StrandParams:
    """The StrandParams of the chains ``strand`` (C,) bool: bending constants kappa_k = s(u_k) / L_k, the
    restoring acceleration s falling from the region's stiffness at the root to taper x it at the tip
    (u_k: the joint's rest distance along the strand over the strand's length), so that a joint bent by a
    small angle a is pulled back by s(u_k) a; the natural-curvature bias from ``rest_bias``; the links
    between two strands (remapped)."""
    idx = np.nonzero(strand)[0]
    rest = chains.rest[idx]
    L = chains.lengths[idx]
    arc = np.concatenate([np.zeros((len(idx), 1)), np.cumsum(L, axis=1)[:, :-1]], axis=1)  # joint k's arc from root
    u = arc / np.maximum(L.sum(axis=1, keepdims=True), 1e-9)
    prm = cfg.params("hair")  # strands are hair chains
    kappa = np.minimum(prm.stiffness * (1.0 - (1.0 - prm.taper) * u) / np.maximum(L, 1e-3),
                       STRAND_KAPPA_DT2 / cfg.time_step ** 2)
    d = np.diff(rest, axis=1)
    rest_dir = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    g = params.gravity[idx]
    local = np.full(len(strand), -1)
    local[idx] = np.arange(len(idx))
    keep = strand[params.links[:, 0]] & strand[params.links[:, 1]] if len(params.links) else np.zeros(0, bool)
    bias, tension = rest_bias(rest, g, STRAND_FTL_DAMP)
    return StrandParams(rest_dir, kappa, bias, g, params.drag[idx], L, params.collide_radius[idx],
                        STRAND_FTL_DAMP, tension, params.bend_min[idx] if params.bend_min.size else params.bend_min,
                        params.reach_min[idx] if params.reach_min.size else params.reach_min,
                        local[params.links[keep]].reshape(-1, 2), params.link_rest[keep], params.link_range[keep],
                        params.link_k)


#: the bending constants' ceiling times the squared time step (explicit springs: stable well below 1; a very
#: short segment is as stiff as the time step allows)
STRAND_KAPPA_DT2 = 0.25
#: DFTL's velocity correction (Mueller et al. 2012 use 0.9..1)
STRAND_FTL_DAMP = 0.9


def _chain_drivers(rig: Rig, S: np.ndarray, joint_pos: np.ndarray):
    """Per-frame driver arrays: roots (F, C, 3), anchor rotations (F, C, 3, 3), rigid chain joints
    (F, C, D+1, 3), capsule ends (F, K, 3) x 2."""
    Sa = S[:, rig.chains.anchor]  # (F, C, 4, 4)
    kin = np.einsum("fcab,cdb->fcda", Sa[..., :3, :3], rig.chains.rest) + Sa[:, :, None, :3, 3]
    A, B = rig.capsules.endpoints(joint_pos)
    return kin[:, :, 0], Sa[..., :3, :3], kin, A, B


#: the pre-roll goes on past preroll_s until no chain particle moves more than this per step (metres)
PREROLL_STILL_M = 1e-8
#: the pre-roll may go on for this many time constants 1 / sqrt(K) of the softest chain spring (near-critically
#: damped: its slowest mode has decayed by e^-16), when that is longer than 4 x preroll_s
PREROLL_SETTLE = 16.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _take(p: ChainParams, idx: np.ndarray) -> ChainParams:
    """The ChainParams of chains ``idx`` (links between two of them kept, remapped)."""
    local = np.full(len(p.K), -1)
    local[idx] = np.arange(len(idx))
    keep = (local[p.links[:, 0]] >= 0) & (local[p.links[:, 1]] >= 0) if len(p.links) else np.zeros(0, bool)
    return dataclasses.replace(p, K=p.K[idx], gravity=p.gravity[idx], hold=p.hold[idx], drag=p.drag[idx],
                               length=p.length[idx], collide_radius=p.collide_radius[idx],
                               links=local[p.links[keep]].reshape(-1, 2), link_rest=p.link_rest[keep],
                               link_range=p.link_range[keep],
                               bend_min=p.bend_min[idx] if p.bend_min.size else p.bend_min,
                               reach_min=p.reach_min[idx] if p.reach_min.size else p.reach_min,
                               hang=p.hang[idx] if p.hang.size else p.hang)


#: frames of body drivers (and of chain outputs) the chain simulation holds at a time
CHAIN_CHUNK = 256


def chain_frames(rig: Rig, drivers, F: int, fps: float, cfg: DynamicsConfig, chunk: int | None = None):
    """The chain simulation of ``run_chains``, in frame order and ``chunk`` frames at a time: yields (start,
    joints, kin), the simulated and rigid chain joints (f, C, D+1, 3) of frames start .. start + f.
    ``drivers(frames)`` -> ``_chain_drivers`` of a slice of the F frames. Only a window of about ``chunk``
    frames of drivers is held (the steps move forward in time); the state carried between chunks (the
    particles at the last two internal steps, the step count) is the whole-clip loop's, so the frames are
    the same bit for bit whatever ``chunk`` (None: CHAIN_CHUNK; memory flat in clip length). Spring chains
    (``springbone.step``) and hair strands (``springbone.strand_step``, chains ``rig.strand``) step side
    by side against the same drivers."""
    chunk = int(chunk or CHAIN_CHUNK)
    dt = cfg.time_step
    collide = cfg.collide and len(rig.capsules.joints) > 0
    C = rig.chains.rest.shape[0]
    strand = rig.strand if rig.strand is not None and rig.strands is not None else np.zeros(C, bool)
    si, ci = np.nonzero(strand)[0], np.nonzero(~strand)[0]
    p = _take(rig.params, ci) if len(si) else rig.params
    ps = rig.strands

    def window(sl: slice):  # springs' rigid joints and anchors, strands' roots and anchors, capsule ends
        _, Rs, kin, A, B = drivers(sl)
        kin_c, R_c = (kin[:, ci], Rs[:, ci]) if len(si) else (kin, Rs)
        return kin_c, R_c, kin[:, si, 0], Rs[:, si], A, B

    win = {"lo": 0, "hi": 0, "d": None}  # window(frames lo .. hi)

    def driver(t: float):
        u = min(max(t * fps, 0.0), F - 1.0)
        f0 = min(int(math.floor(u)), max(F - 2, 0))
        a = u - f0 if F > 1 else 0.0
        f1 = min(f0 + 1, F - 1)
        if f0 < win["lo"] or f1 >= win["hi"]:  # the steps only move forward: the next window starts at f0
            win["lo"], win["hi"] = f0, min(F, f0 + chunk + 1)
            win["d"] = window(slice(win["lo"], win["hi"]))
        kin_c, R_c, root_s, R_s, A, B = win["d"]
        i0, i1 = f0 - win["lo"], f1 - win["lo"]
        lerp = lambda x: x[i0] * (1.0 - a) + x[i1] * a  # noqa: E731
        caps = (lerp(A), lerp(B)) if collide else (None, None)
        springs = (lerp(kin_c), lerp(R_c)) + caps if len(ci) else None
        strands = (lerp(root_s), lerp(R_s)) + caps if len(si) else None
        return springs, strands

    def advance(state, drv, pc, pss, still: bool = False):
        (X, X_prev), (Xs, Xs_prev, corr) = state
        moved = 0.0
        if drv[0] is not None:
            X, X_prev = step(X, X_prev, *drv[0], pc, dt, cfg.max_speed), X
            moved = np.abs(X - X_prev).max() if still else 0.0
        if drv[1] is not None:
            Y, corr = strand_step(Xs, Xs_prev, corr, *drv[1], pss, dt, cfg.max_speed)
            moved = max(moved, np.abs(Y - Xs).max()) if still else 0.0
            Xs, Xs_prev = Y, Xs
        return ((X, X_prev), (Xs, Xs_prev, corr)), moved

    d0 = driver(0.0)
    kin0 = drivers(slice(0, 1))[2][0]
    X = relax(d0[0][0], d0[0][0], d0[0][1], p, d0[0][2], d0[0][3]) if len(ci) else np.zeros((0,) + kin0.shape[1:])
    Xs = strand_relax(kin0[si], d0[1][0], d0[1][1], ps, d0[1][2], d0[1][3]) if len(si) else X[:0]
    state = ((X, X.copy()), (Xs, Xs.copy(), rest_correction(ps, d0[1][1], dt) if len(si) else np.zeros_like(Xs)))
    # pre-roll holding the first pose, near-critically damped so that it settles quickly
    p_pre = dataclasses.replace(p, drag=np.maximum(p.drag, 2.0 * np.sqrt(p.K.min(axis=1, initial=np.inf))))
    ps_pre = (dataclasses.replace(ps, drag=np.maximum(ps.drag, 2.0 * np.sqrt(ps.kappa.min(axis=1, initial=np.inf))))
              if len(si) else None)
    n_min = int(round(cfg.preroll_s / dt))
    # at most 4x preroll_s, or PREROLL_SETTLE time constants 1 / sqrt(K) of the softest spring when longer (soft hair)
    k_min = min(p.K.min(initial=np.inf), ps.kappa.min(initial=np.inf) if len(si) else np.inf)
    n_cap = max(4 * n_min, int(math.ceil(PREROLL_SETTLE / math.sqrt(k_min) / dt)) if np.isfinite(k_min) and k_min > 0 else 0)
    for n_pre in range(n_cap):  # at least preroll_s; then on until still (slow modes), at most n_cap
        state, moved = advance(state, d0, p_pre, ps_pre, still=n_pre >= n_min)
        if n_pre >= n_min and moved < PREROLL_STILL_M:
            break
    (X, _), (Xs, _, corr) = state
    state = ((X, X.copy()), (Xs, Xs.copy(), corr))  # the pre-roll holds the first pose: start at rest
    n = 0
    frames = iter(runtime.progress(range(F), "dynamics", total=F))
    for start in range(0, F, chunk):
        kin_out = drivers(slice(start, min(F, start + chunk)))[2]
        out = np.empty_like(kin_out)
        for f in range(start, start + len(out)):
            next(frames)
            t_f = f / fps
            while n * dt < t_f - 1e-9:
                n += 1
                state, _ = advance(state, driver(n * dt), p, ps)
            ((X, X_prev), (Xs, Xs_prev, _)) = state
            if n == 0:
                out[f - start, ci], out[f - start, si] = X, Xs
            else:
                alpha = (t_f - (n - 1) * dt) / dt
                out[f - start, ci] = X_prev + (X - X_prev) * alpha
                out[f - start, si] = Xs_prev + (Xs - Xs_prev) * alpha
        yield start, out, kin_out
    next(frames, None)  # closes the progress bar


def run_chains(rig: Rig, S: np.ndarray, joint_pos: np.ndarray, fps: float, cfg: DynamicsConfig) -> tuple[np.ndarray, np.ndarray]:
    """Simulated and rigid chain joints (F, C, D+1, 3) at the frame times f / fps, for skinning transforms
    S (F, J, 4, 4) and joint positions (F, J, 3) (float64).

    The body drivers are interpolated linearly between frames at the internal steps n * dt;
    the outputs are interpolated between the two steps around each frame time (``chain_frames``)."""
    F = S.shape[0]
    C, D1 = rig.chains.rest.shape[:2]
    out, kin = np.empty((F, C, D1, 3)), np.empty((F, C, D1, 3))
    for start, x, k in chain_frames(rig, lambda sl: _chain_drivers(rig, S[sl], joint_pos[sl]), F, fps, cfg):
        out[start:start + len(x)], kin[start:start + len(x)] = x, k
    return out, kin


def swing_matrices(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3, 3) minimal rotations taking unit vectors a to b (..., 3): c I + [a x b]_x + (a x b)(a x b)^T / (1 + c)."""
    c = np.sum(a * b, -1)[..., None, None]
    k = np.cross(a, b)
    K = np.zeros(k.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    return c * np.eye(3) + K + k[..., :, None] * k[..., None, :] / np.maximum(1.0 + c, 1e-6)


def drive_vertices(rig: Rig, skinned: np.ndarray, joints: np.ndarray, kin: np.ndarray,
                   joint_pos: np.ndarray, collide: bool, chunk: int = 16,
                   joint_rot: np.ndarray | None = None) -> np.ndarray:
    """Region vertices moved by fade * (chain-driven - skinned), pushed out of the capsules.

    A vertex bound to segment s with weight w_s goes to  sum_s w_s (h_s + R_s (x - h_kin_s)),  x its
    skinned position, h / h_kin the simulated / rigid segment head and R_s the swing taking the rigid
    segment direction to the simulated one; the displacement is linear in x, so it is blended like
    LBS: disp = (sum_s w_s (R_s - I)) x + sum_s w_s (h_s - h_kin_s - (R_s - I) h_kin_s)."""
    b = rig.binding
    out = skinned.copy()
    if len(b.vertex) == 0:
        return out
    y = drive_region(rig, skinned[:, b.vertex], joints, kin, joint_pos, collide, chunk, joint_rot)
    out[:, b.vertex] = y.astype(out.dtype)
    return out


def _blend(T: np.ndarray, seg: np.ndarray, w: np.ndarray, x: np.ndarray, chunk: int) -> np.ndarray:
    """Chain displacements of vertices at x (F, r, 3) bound to segments seg (r, k) with weights w (r, k):
    disp = (sum_s w_s M_s) x + sum_s w_s t_s, T (F, S, 12) the segments' [M (9) | t (3)] -> (F, r, 3) float32."""
    F = x.shape[0]
    w = w.astype(np.float32)
    disp = np.empty((F, len(seg), 3), np.float32)
    for f0 in range(0, F, chunk):  # (r, f, 12) row gathers in float32 chunks: memory-bound, keep it small
        Tc = np.ascontiguousarray(T[f0:f0 + chunk].transpose(1, 0, 2))
        blend = Tc[seg[:, 0]] * w[:, 0, None, None]
        for j in range(1, seg.shape[1]):
            blend += Tc[seg[:, j]] * w[:, j, None, None]
        xc = x[f0:f0 + chunk].transpose(1, 0, 2).astype(np.float32)
        Mb = blend[..., :9].reshape(blend.shape[:2] + (3, 3))
        dc = Mb[..., 0] * xc[..., :1] + Mb[..., 1] * xc[..., 1:2] + Mb[..., 2] * xc[..., 2:] + blend[..., 9:]
        disp[f0:f0 + chunk] = dc.transpose(1, 0, 2)
    return disp


def drive_region(rig: Rig, x: np.ndarray, joints: np.ndarray, kin: np.ndarray, joint_pos: np.ndarray,
                 collide: bool, chunk: int = 16, joint_rot: np.ndarray | None = None) -> np.ndarray:
    """``drive_vertices`` for the bound vertices only (``rig.binding.vertex`` order): x (F, n, 3) their
    skinned positions -> (F, n, 3) float64; frames are independent, so any frame chunk can be driven alone.

    Hair vertices move by fade x their chain displacement. The cloth sheet (``rig.sheet``) is driven at its
    lattice's nodes only: node positions = skinned + fade x chain displacement, stretch and collision
    resolved on the lattice in one loop (``lattice.solve``; the cloth collides with CLOTH_BONES), and the
    sheet's vertices follow the nodes (``Sheet.follow``: the lattice's shape, blended into the skinning at the
    sheet's border). Then every hair vertex is pushed out of the
    capsules on its own, and the sheet's vertices FINE_ROUNDS times by at most about FINE_REACH (what the
    interpolation between nodes left inside) with the dents that left strain-limited. joint_rot (F, J, 3, 3),
    the joints' world rotations from rest, keeps the lattice's nodes on their rest side of each bone
    (``colliders.push_out_frames``); None: pushed out along the nearest direction."""
    b = rig.binding
    F = x.shape[0]
    C, D1 = joints.shape[1:3]
    n_seg = C * (D1 - 1)
    h_dyn = joints[:, :, :-1].reshape(F, n_seg, 3)
    h_kin = kin[:, :, :-1].reshape(F, n_seg, 3)
    M = swing_matrices(_unit(np.diff(kin, axis=2)).reshape(F, n_seg, 3),
                       _unit(np.diff(joints, axis=2)).reshape(F, n_seg, 3)) - np.eye(3)
    t = h_dyn - h_kin - np.einsum("fsab,fsb->fsa", M, h_kin)
    T = np.concatenate([M.reshape(F, n_seg, 9), t], -1).astype(np.float32)  # (F, S, 12)
    sh = rig.sheet
    y = x.astype(np.float64)
    free = np.ones(len(b.vertex), bool)
    if sh is not None:
        free[sh.index] = False
    rows = np.nonzero(free & (b.fade > 0))[0]  # hair: driven one by one
    if len(rows):
        y[:, rows] += b.fade[None, rows, None] * _blend(T, b.seg[rows], b.w[rows], x[:, rows], chunk).astype(np.float64)
    do_collide = collide and len(rig.capsules.radius) > 0
    if do_collide:
        A_all, B_all = rig.capsules.endpoints(joint_pos)
        rot = None if joint_rot is None or rig.point_side is None else \
            joint_rot[:, rig.capsules.joints[:, 0]].astype(np.float64)  # (F, K, 3, 3)
        side = rig.point_side
    if sh is not None:  # cloth: solved on the lattice, one sheet that clears the limbs
        nd = sh.node
        Xn = y[:, nd]
        Pn = Xn + b.fade[None, nd, None] * _blend(T, b.seg[nd], b.w[nd], x[:, nd], chunk).astype(np.float64)
        A, B = (A_all, B_all) if do_collide else (np.zeros((F, 0, 3)),) * 2
        Pn = solve(Pn, sh.lattice, A, B, rig.point_radius[nd][:, :A.shape[1]], SHEET_STRETCH, SHEET_ROUNDS,
                   SHEET_SWEEPS, SHEET_RELAX, side[nd] if do_collide and rot is not None else None,
                   rot if do_collide else None, more=SHEET_MORE)
        y[:, sh.index] = sh.follow(Pn, y[:, sh.index])
    if do_collide:
        # every region vertex, moved by the dynamics or by skinning alone (a knee bending into a skirt),
        # is kept as far from each bone as at rest, up to the body radius (rig.point_radius)
        live = np.nonzero(free & (b.fade > 0))[0]  # hair, pushed all the way out
        rad = rig.point_radius[live]
        for f0 in range(0, F, chunk):
            sl = slice(f0, f0 + chunk)
            y[sl, live] = push_out_frames(y[sl, live], A_all[sl], B_all[sl], rad)
    if sh is not None:  # the sheet's own vertices: what the interpolation between nodes left inside, pushed out
        ys = y[:, sh.index]  # by at most about FINE_REACH, and the dents that left strain-limited; twice
        for _ in range(FINE_ROUNDS):
            if do_collide:
                ys = push_out_frames(ys, A_all, B_all, rig.point_radius[sh.index], rounds=1, reach=FINE_REACH)
            ys = strain_limit(ys, sh.edges, sh.rest, FINE_STRETCH, FINE_ITER, SHEET_RELAX)
        y[:, sh.index] = ys
    return y


#: the bones (first joint) whose capsules the cloth's vertices collide with: the trunk and the legs. Arms drawn
#: over a skirt or under a cape (crossed, hidden) are now sized from their own mesh part (colliders.body_capsules), but
#: colliding with them still tore capes: short_cape_crossed in the built-in bow 1.50 -> 2.96 x stretch (the arms
#: hanging through the cape), against arm-through-cloth 36-48 mm without (bench_quality --motions all)
CLOTH_BONES = ("hips", "spine", "chest", "right_up_leg", "right_leg", "left_up_leg", "left_leg")
#: a region vertex has a side of a bone (colliders.rest_sides) when it lies within this many body radii of it at rest:
#: every distance (a skirt's hem far from the thigh at rest is still in front of it; with 2 radii the lattice's nodes
#: around a running thigh had no side, were pushed out either way and the thigh came 36 mm through between them)
SIDE_REACH = np.inf
#: the cloth lattice: node spacing (x DynamicsConfig.cloth_smooth_m, the interpolation radius), strain limit
#: of its edges (x rest length), rounds of (strain-limiting sweeps, push-out) and over-relaxation of the sweeps
SHEET_NODE_SPACING = 0.5
#: after the lattice, on the sheet's own vertices, FINE_ROUNDS x: each vertex pushed out by its depth up to
#: FINE_REACH metres (tapering to 0 at twice that: what the interpolation between nodes left inside, not a leg
#: the lattice lost), then the sheet's edges limited to FINE_STRETCH x rest in up to FINE_ITER sweeps (the dents
#: those pushes left; sparse: only violated edges)
FINE_ROUNDS, FINE_REACH, FINE_STRETCH, FINE_ITER = 2, 0.015, 1.5, 20
SHEET_STRETCH, SHEET_ROUNDS, SHEET_SWEEPS, SHEET_RELAX = 1.4, 6, 6, 1.5
#: the frames whose lattice is still stretched past 1.05 x SHEET_STRETCH after SHEET_ROUNDS get up to this many
#: rounds more, alone (lattice.solve): a crouch or a run starts the sheet far from its rest shape (6-7 x stretched
#: on long_cape_hidden in the jump), which six rounds of Jacobi sweeps did not undo
SHEET_MORE = 30


def simulate_detailed(character: Character, world: np.ndarray, skinned: np.ndarray, fps: float,
                      cfg: DynamicsConfig, rig: Rig | None = None) -> DynamicsResult:
    """Secondary dynamics: world (F, J, 4, 4) joint transforms, skinned (F, V, 3) vertices in
    metres at ``fps`` -> DynamicsResult with (F, V, 3) vertices (see module doc)."""
    t0 = time.perf_counter()
    cfg.validate()
    world = np.asarray(world)
    skinned = np.asarray(skinned)
    _check_inputs(character, world, skinned, fps)
    empty = np.zeros((world.shape[0], 0, cfg.segments + 1, 3))
    rig, weight, report = _start(character, cfg, rig)
    if rig is None:
        return DynamicsResult(skinned, weight, empty, empty, report)
    S = skinning_transforms(character.skeleton, world).astype(np.float64)
    joint_pos = world[..., :3, 3].astype(np.float64)
    joints, kin = run_chains(rig, S, joint_pos, float(fps), cfg)
    verts = drive_vertices(rig, skinned, joints, kin, joint_pos, cfg.collide, joint_rot=world[..., :3, :3])
    report["seconds"] = round(time.perf_counter() - t0, 4)
    return DynamicsResult(verts, weight, joints, kin, report, rig)


class StreamedDynamics:
    """The secondary dynamics of a clip computed lazily, frame chunk by frame chunk (memory flat in clip
    length: no (F, V, 3) array). vertex: (n,) sorted indices of the vertices the chains drive; weight: (V,)
    region weight; joints / kin_joints: (F, C, D+1, 3) simulated and rigid chain joints (FrameSpools, read
    by frame slices, or arrays); rig; report.
    ``displacement(frames)`` -> (f, n, 3) float32 metres, the driven minus the plainly skinned positions
    of ``vertex`` (``drive_region``, the same math as ``drive_vertices``: frames are independent, so
    the result does not depend on the chunking)."""

    def __init__(self, rig: Rig | None, weight: np.ndarray, joints: np.ndarray, kin: np.ndarray, report: dict,
                 world: np.ndarray, skin, collide: bool) -> None:
        self.rig, self.weight, self.joints, self.kin_joints, self.report = rig, weight, joints, kin, report
        self._world, self._skin, self._collide = world, skin, collide
        if rig is None or len(rig.binding.vertex) == 0:
            self.vertex, self._order = np.zeros(0, np.int64), np.zeros(0, np.int64)
        else:
            self._order = np.argsort(rig.binding.vertex, kind="stable")
            self.vertex = rig.binding.vertex[self._order]

    @property
    def num_frames(self) -> int:
        return len(self._world)

    def displacement(self, frames: slice) -> np.ndarray:
        world = self._world[frames]
        if len(self.vertex) == 0:
            return np.zeros((len(world), 0, 3), np.float32)
        b = self.rig.binding
        x = self._skin(b.vertex, world)  # (f, n, 3) plain skinning of the driven vertices, binding order
        joint_pos = world[..., :3, 3].astype(np.float64)
        y = drive_region(self.rig, x, self.joints[frames], self.kin_joints[frames], joint_pos, self._collide,
                         joint_rot=world[..., :3, :3])
        return (y.astype(np.float32) - x.astype(np.float32))[:, self._order]


class Offsets:
    """The displacements (F, n, 3) float32 of a StreamedDynamics, read frame by frame (``offsets[f]``) and
    computed ``chunk`` frames at a time (one chunk cached): what a renderer consumes in frame order.
    ``on_chunk(start, d)``, when given, sees every chunk computed (a figure gathered while rendering)."""

    def __init__(self, dyn: StreamedDynamics, chunk: int = 64, on_chunk=None) -> None:
        self.dyn, self.chunk, self.on_chunk = dyn, int(chunk), on_chunk
        self._start, self._data = -1, None

    def compute_chunk(self, start: int) -> np.ndarray:
        """The displacements of frames start .. start + chunk (on_chunk sees them)."""
        d = self.dyn.displacement(slice(start, start + self.chunk))
        if self.on_chunk is not None:
            self.on_chunk(start, d)
        return d

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.dyn.num_frames, len(self.dyn.vertex), 3)

    def __len__(self) -> int:
        return self.dyn.num_frames

    def __getitem__(self, f: int) -> np.ndarray:
        f = int(f)
        if not 0 <= f < len(self):
            raise IndexError(f)
        start = f - f % self.chunk
        if start != self._start:
            self._data = None  # the chunk before is not held while the next one is computed
            self._data, self._start = self.compute_chunk(start), start
        return self._data[f - start]

    def chunks(self):
        """(first frame, (f, n, 3) displacements) over the clip."""
        for start in range(0, len(self), self.chunk):
            yield start, self.compute_chunk(start)

    def __array__(self, dtype=None, copy=None):
        out = np.empty(self.shape, np.float32)
        for start, d in self.chunks():
            out[start:start + len(d)] = d
        return out if dtype is None else out.astype(dtype)


def simulate_streamed(character: Character, world: np.ndarray, fps: float, cfg: DynamicsConfig, skin,
                      rig: Rig | None = None, spool_dir=None) -> StreamedDynamics:
    """The chains of ``simulate_detailed`` for world (F, J, 4, 4) at ``fps``; the vertices are driven later,
    per frame chunk (StreamedDynamics). ``skin(idx, world_chunk) -> (f, n, 3)`` skins vertices ``idx``.
    The chain joints are kept in FrameSpools (``spool_chains``; ``spool_dir``: where their unnamed files go);
    ``world`` may be any (F, J, 4, 4) object read by frame slices (``world[a:b]``), it is never read whole."""
    t0 = time.perf_counter()
    cfg.validate()
    world = world if hasattr(world, "shape") else np.asarray(world)  # or per frame chunk (animate.ClipTransforms)
    _check_inputs(character, world, None, fps)
    empty = np.zeros((world.shape[0], 0, cfg.segments + 1, 3))
    rig, weight, report = _start(character, cfg, rig)
    if rig is None:
        return StreamedDynamics(None, weight, empty, empty, report, world, skin, False)
    joints, kin = spool_chains(character, rig, world, float(fps), cfg, spool_dir)
    report["seconds"] = round(time.perf_counter() - t0, 4)
    return StreamedDynamics(rig, weight, joints, kin, report, world, skin, cfg.collide)


def spool_chains(character: Character, rig: Rig, world: np.ndarray, fps: float, cfg: DynamicsConfig,
                 spool_dir=None) -> tuple[FrameSpool, FrameSpool]:
    """``run_chains`` for world (F, J, 4, 4), its drivers computed from ``world`` per frame chunk and its
    outputs written to two FrameSpools (unnamed temporary files in ``spool_dir``, None: the system's): the
    same (F, C, D+1, 3) float64 values, memory flat in clip length."""
    C, D1 = rig.chains.rest.shape[:2]
    joints, kin = FrameSpool((C, D1, 3), np.float64, spool_dir), FrameSpool((C, D1, 3), np.float64, spool_dir)

    def drivers(sl: slice):
        w = world[sl]
        return _chain_drivers(rig, skinning_transforms(character.skeleton, w).astype(np.float64),
                              w[..., :3, 3].astype(np.float64))

    for _, x, k in chain_frames(rig, drivers, len(world), fps, cfg):
        joints.append(x)
        kin.append(k)
    return joints, kin


def simulate(character: Character, world: np.ndarray, skinned: np.ndarray, fps: float,
             cfg: DynamicsConfig, report: dict | None = None) -> np.ndarray:
    """(F, V, 3) vertices with secondary dynamics (see ``simulate_detailed``); ``report``, when
    given, is filled with the JSON-able summary (regions, suggested or not, notes, seconds)."""
    res = simulate_detailed(character, world, skinned, fps, cfg)
    if report is not None:
        report.update(res.report)
    return res.vertices


from rig2wave import _entry  # noqa: E402  (last: the module is complete)

# ``rig2wave.dynamics.simulate`` is this module (``import rig2wave.dynamics.simulate`` gives a module), and
# calling it calls ``simulate`` (the package's public function; rig2wave._entry)
_entry.install(__name__, simulate)
