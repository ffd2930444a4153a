"""Vectorised spring-bone chains: position-based, two-way coupled, continuous-time parameters.

State: particle positions X (C, P = D+1, 3) in world metres; particle 0 of every chain is
kinematic (rigid with its anchor bone).  Each free particle j is pulled towards its rigid
("kinematic") position x^_j(t) = S_anchor(t) x_rest_j by a spring of constant
K_j = stiffness / R_j  (R_j: its rest distance from the root), feels gravity, and the segments
are inextensible.  So ``stiffness`` is an acceleration (m/s^2): a strand deflected rigidly by a
small angle theta is pulled back by stiffness * theta at every particle, like a pendulum in a
field of strength ``stiffness``; a horizontal one-segment chain without shape holding droops by
exactly atan(|g| / stiffness) (tangential balance K L sin(theta) = g cos(theta)).
With ``hold_shape`` the term -R_anchor(t) g cancels gravity in the rest pose, so the drawn shape
is the rest equilibrium exactly.  One internal step of length dt, all chains at once:

    v     = v_root + exp(-drag dt) (x_n - x_{n-1} - v_root)      (drag relative to the root;
                                                                   relative speed clamped)
    y     = x_n + v + dt^2 (K (x^ - x_n) + g - R_anchor g_hold)
    y_0   = root(t + dt)
    project the segment lengths (two-way Gauss-Seidel, root mass infinite, 4 sweeps; with bend_min also
    every other joint's least distance, so a strand under compression bends instead of folding), then push
    the particles out of the body capsules (strain clamped to 10 %, which only acts on teleports).
    The external acceleration includes the lateral links between neighbouring chains: stiff one-sided
    springs that hold their joints' distance within [min, max] x its rest value, so a sheet may
    fold but does not tear.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rig2wave.dynamics.colliders import push_out


@dataclass
class ChainParams:
    """Per-chain constants. K: (C, D) spring constants of particles 1..D (1/s^2); gravity: (C, 3)
    m/s^2; hold: (C, 3) gravity cancelled in the anchor's rest frame (-g or 0); drag: (C,) 1/s;
    length: (C, D) segment lengths (m); collide_radius: (C, K) m, capsule radius plus the chain's
    hit radius (0 disables a capsule for a chain); links: (P, 2) chain pairs tied
    laterally, link_rest: (P, D) rest distances of their joints 1..D (m), link_range: (P, 2) the
    allowed [min, max] ratio to the rest distance; link_k: 1/s^2, the acceleration per metre a link
    outside its range pulls its two joints back with; bend_min: (C, D-1) least distance (m) between
    joints k-1 and k+1 (0: free), so that a strand bends but does not fold into a zigzag (empty: none);
    reach_min: (C, D) least distance (m) of joints 1..D from the root (0: free), so that a strand pushed
    towards its root (the head accelerating downwards) swings away instead of crumpling (empty: none)."""

    K: np.ndarray
    gravity: np.ndarray
    hold: np.ndarray
    drag: np.ndarray
    length: np.ndarray
    collide_radius: np.ndarray
    links: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    link_rest: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    link_range: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    link_k: float = 0.0
    bend_min: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    reach_min: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def _norm(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 1) lengths: np.linalg.norm(v, axis=-1, keepdims=True) bit for bit, without its
    per-call checks (this is the simulation's hot loop, on arrays of a few dozen particles)."""
    return np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))


def _clip(x: np.ndarray, lo, hi) -> np.ndarray:
    """np.clip(x, lo, hi) bit for bit (lo <= hi), without its wrapper's overhead."""
    return np.minimum(np.maximum(x, lo), hi)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(_norm(v), 1e-12)


def link_force(X: np.ndarray, p: ChainParams) -> np.ndarray:
    """(C, D, 3) acceleration of particles 1..D from the lateral links: a link whose length n lies
    outside [min, max] x rest pulls (or pushes) both joints by link_k * (n - clip(n)) along it; inside
    its range it is slack. A force, not a projection: held poses converge with a link at its limit."""
    out = np.zeros_like(X[:, 1:])
    if len(p.links) == 0 or p.link_k <= 0:
        return out
    a, b = p.links[:, 0], p.links[:, 1]
    d = X[b, 1:] - X[a, 1:]  # (P, D, 3)
    n = _norm(d)[..., 0]
    excess = n - _clip(n, p.link_range[:, :1] * p.link_rest, p.link_range[:, 1:] * p.link_rest)
    f = (p.link_k * excess / np.maximum(n, 1e-12))[..., None] * d
    np.add.at(out, a, f)
    np.add.at(out, b, -f)
    return out


def external(X: np.ndarray, xhat: np.ndarray, R: np.ndarray, p: ChainParams) -> np.ndarray:
    """(C, D, 3) acceleration of particles 1..D: spring to x^, gravity, shape holding, lateral links."""
    hold = np.einsum("cab,cb->ca", R, p.hold)
    return p.K[..., None] * (xhat[:, 1:] - X[:, 1:]) + (p.gravity + hold)[:, None, :] + link_force(X, p)


def constrain(Y: np.ndarray, p: ChainParams, cap_a: np.ndarray | None, cap_b: np.ndarray | None,
              iterations: int = 4) -> np.ndarray:
    """Segment lengths (two-way Gauss-Seidel, strain ~1e-2 at dt = 1/120 s), then collisions,
    then the strain clamped to 10 % root to tip; Y in place."""
    C, D = p.length.shape
    L = p.length.T[:, :, None]  # (D, C, 1)
    Z = Y.transpose(1, 0, 2).copy()  # (D+1, C, 3): each joint's row contiguous (same arithmetic as on Y)
    bend = p.bend_min.size > 0 and bool(np.any(p.bend_min > 0))
    tether = p.reach_min.size > 0 and bool(np.any(p.reach_min > 0))
    if bend:
        B = p.bend_min.T[:, :, None]  # (D-1, C, 1)
    if tether:
        T = p.reach_min.T[:, :, None]  # (D, C, 1)
    for _ in range(iterations):
        for k in range(D):
            d = Z[k + 1] - Z[k]
            corr = (1.0 - L[k] / np.maximum(_norm(d), 1e-12)) * d
            if k == 0:
                Z[1] -= corr
            else:
                corr *= 0.5
                Z[k] += corr
                Z[k + 1] -= corr
        if tether:  # joints no nearer the root than reach_min (long-range attachments): no crumpling
            d = Z[1:] - Z[:1]
            Z[1:] -= np.minimum(1.0 - T / np.maximum(_norm(d), 1e-12), 0.0) * d
        for k in range(1, D if bend else 0):  # joints k-1 and k+1 no nearer than bend_min: no kink
            d = Z[k + 1] - Z[k - 1]
            corr = np.minimum(1.0 - B[k - 1] / np.maximum(_norm(d), 1e-12), 0.0) * d
            if k == 1:
                Z[2] -= corr
            else:
                corr *= 0.5
                Z[k - 1] += corr
                Z[k + 1] -= corr
    if cap_a is not None and len(cap_a):
        rad = np.concatenate([p.collide_radius] * D)  # particle (k, c) -> its chain's radii
        Z[1:] = push_out(Z[1:].reshape(-1, 3), cap_a, cap_b, rad).reshape(D, C, 3)
    lo, hi = 0.9 * L, 1.1 * L
    for k in range(D):  # safety net for violent motion (teleports): strain never above 10 %
        d = Z[k + 1] - Z[k]
        n = _norm(d)
        Z[k + 1] = Z[k] + d / np.maximum(n, 1e-12) * _clip(n, lo[k], hi[k])
    Y[:] = Z.transpose(1, 0, 2)
    return Y


def relax(X: np.ndarray, xhat: np.ndarray, R: np.ndarray, p: ChainParams, cap_a, cap_b,
          iterations: int = 300, tol: float = 1e-9) -> np.ndarray:
    """Quasi-static equilibrium for a held pose: projected gradient descent on the spring + gravity
    potential (one step size per chain, 0.5 / max K, so that its fixed point is the dynamic one:
    the external force normal to the constraints); stops once no particle moves by ``tol`` metres."""
    X = X.copy()
    X[:, 0] = xhat[:, 0]
    alpha = 0.5 / np.maximum(np.maximum(p.K.max(axis=1), 2.0 * p.link_k * (len(p.links) > 0)), 1e-9)[:, None, None]
    for _ in range(iterations):
        before = X[:, 1:].copy()
        X[:, 1:] += alpha * external(X, xhat, R, p)
        X = constrain(X, p, cap_a, cap_b)
        if np.abs(X[:, 1:] - before).max() < tol:  # converged
            break
    return X


def step(X: np.ndarray, X_prev: np.ndarray, xhat: np.ndarray, R: np.ndarray,
         cap_a: np.ndarray | None, cap_b: np.ndarray | None, p: ChainParams, dt: float,
         max_speed: float) -> np.ndarray:
    """One internal step to time t + dt; xhat (C, D+1, 3) rigid positions and R (C, 3, 3) anchor
    rotations at t + dt (xhat[:, 0] is the root). Returns the new particles (C, D+1, 3)."""
    damp = np.exp(-p.drag * dt)[:, None, None]
    v_root = (X[:, 0] - X_prev[:, 0])[:, None, :]
    rel = (X[:, 1:] - X_prev[:, 1:] - v_root) * damp
    speed = _norm(rel)
    vmax = max_speed * dt
    rel = np.where(speed > vmax, rel * (vmax / np.maximum(speed, 1e-12)), rel)
    Y = np.empty_like(X)
    Y[:, 0] = xhat[:, 0]
    Y[:, 1:] = X[:, 1:] + v_root + rel + (dt * dt) * external(X, xhat, R, p)
    return constrain(Y, p, cap_a, cap_b)
