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

Hair strands (``StrandParams``, ``strand_step``; DynamicsConfig.hair_model = "strands") instead feel full
gravity, carried along the strand by its tension: each joint is a bending spring towards its rest angle in
the parent segment's current frame (stiffness falling off towards the tip), so a motion runs down the strand;
a bias from the strand's natural curvature, solved once (``rest_bias``, inverse statics), makes the drawn shape
the equilibrium under gravity; the segments are kept by follow-the-leader with DFTL's velocity correction
(Mueller, Kim & Chentanez 2012, "Fast Simulation of Inextensible Hair and Fur").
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
    towards its root (the head accelerating downwards) swings away instead of crumpling (empty: none);
    hang: (C, D) the share of particle j's ``hold`` applied in the world frame instead of the anchor's
    (``hang_share``; empty: all in the anchor's frame)."""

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
    hang: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def hang_share(K: np.ndarray, reach: np.ndarray, gravity: np.ndarray) -> np.ndarray:
    """(C, D) world-frame share w_j = 1 - min(1, s_j / |g|) of the gravity cancelled at particles 1..D, where
    s_j = K_j R_j (K (C, D) 1/s^2, reach R (C, D) m) is the restoring acceleration of particle j's spring
    (m/s^2) and gravity (C, 3) m/s^2. The anchor-frame share 1 - w_j = s_j / |g| is as much as the spring
    can hold: with the anchor turned by R about the root, a particle at rest distance R_j from the root feels
    its spring K_j (x^_j - x_j) and the uncancelled (s_j / |g|)(g - R g), whose equilibrium moves it by
    R_j (g - R g) / |g|: a strand drawn hanging straight down hangs straight down again, exactly, and never
    swings past it (the springs' anchor-frame cancelling pushes hair softer than |g| past vertical).
    w = 0 (s_j >= |g|) is the anchor-frame cancelling of ``hold_shape``."""
    s = K * reach
    gn = np.linalg.norm(gravity, axis=-1, keepdims=True)
    return 1.0 - np.minimum(s / np.maximum(gn, 1e-12), 1.0)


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
    """(C, D, 3) acceleration of particles 1..D: spring to x^, gravity, shape holding (in the anchor's frame,
    or the ``hang`` share of it in the world frame), lateral links."""
    hold = np.einsum("cab,cb->ca", R, p.hold)
    free = (p.gravity + hold)[:, None, :]
    if p.hang.size:  # g + (1 - w) R hold + w hold
        free = free + p.hang[..., None] * (p.hold - hold)[:, None, :]
    return p.K[..., None] * (xhat[:, 1:] - X[:, 1:]) + free + link_force(X, p)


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


def _velocity(X: np.ndarray, X_prev: np.ndarray, drag: np.ndarray, dt: float, max_speed: float):
    """The root's step (C, 1, 3) and the particles' step relative to it (C, D, 3), damped by exp(-drag dt)
    (drag (C,) 1/s) and clamped to max_speed (m/s), metres per step."""
    damp = np.exp(-drag * dt)[:, None, None]
    v_root = (X[:, 0] - X_prev[:, 0])[:, None, :]
    rel = (X[:, 1:] - X_prev[:, 1:] - v_root) * damp
    speed = _norm(rel)
    vmax = max_speed * dt
    return v_root, np.where(speed > vmax, rel * (vmax / np.maximum(speed, 1e-12)), rel)


def step(X: np.ndarray, X_prev: np.ndarray, xhat: np.ndarray, R: np.ndarray,
         cap_a: np.ndarray | None, cap_b: np.ndarray | None, p: ChainParams, dt: float,
         max_speed: float) -> np.ndarray:
    """One internal step to time t + dt; xhat (C, D+1, 3) rigid positions and R (C, 3, 3) anchor
    rotations at t + dt (xhat[:, 0] is the root). Returns the new particles (C, D+1, 3)."""
    v_root, rel = _velocity(X, X_prev, p.drag, dt, max_speed)
    Y = np.empty_like(X)
    Y[:, 0] = xhat[:, 0]
    Y[:, 1:] = X[:, 1:] + v_root + rel + (dt * dt) * external(X, xhat, R, p)
    return constrain(Y, p, cap_a, cap_b)


# --------------------------------------------------------------------------------------------------
# Hair strands: full gravity (tension along the strand), bending springs in the parent segment's frame,
# follow-the-leader inextensibility with its velocity correction (Mueller, Kim & Chentanez 2012, DFTL).


@dataclass
class StrandParams:
    """Per-strand constants (C strands, D segments). rest_dir: (C, D, 3) unit rest directions of the
    segments (anchor's rest frame); kappa: (C, D) bending constants (1/s^2): particle k+1 is pulled towards
    x_k + L_k t_k, t_k the rest direction of segment k carried by its parent's current frame, by kappa_k
    per metre, so a joint bent by a small angle a is pulled back by kappa_k L_k a (an acceleration);
    bias: (C, D, 3) rest-frame accelerations of particles 1..D from the strand's natural curvature, solved
    (``rest_bias``) so that the drawn shape is the equilibrium under gravity: they hold the shape
    perpendicular to each segment, the tension along the strand carries gravity's own share; gravity:
    (C, 3) m/s^2; drag: (C,) 1/s relative to the root; length: (C, D) m; collide_radius: (C, K) m;
    ftl_damp: DFTL velocity correction (0: none, 1: the full correction of the next particle's move);
    tension: (C, D, 3) the rest load along each particle's upper segment (``rest_bias``; ``rest_correction``);
    bend_min (C, D-1) / reach_min (C, D): as in ``ChainParams`` (empty: none), kept by the follow-the-leader pass;
    links / link_rest / link_range / link_k: the lateral links of ``ChainParams``."""

    rest_dir: np.ndarray
    kappa: np.ndarray
    bias: np.ndarray
    gravity: np.ndarray
    drag: np.ndarray
    length: np.ndarray
    collide_radius: np.ndarray
    ftl_damp: float = 0.9
    tension: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    bend_min: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    reach_min: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    links: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    link_rest: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    link_range: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    link_k: float = 0.0


def rest_bias(rest: np.ndarray, gravity: np.ndarray, transmit: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Accelerations that make the rest strands rest (C, D+1, 3) (root first, metres) a static equilibrium
    under ``gravity`` (C, 3) with follow-the-leader segments: from the tip up, particle j feels gravity plus
    ``transmit`` x the tension of the segment below it (DFTL's velocity correction passes that share up the
    strand); the part along its upper segment is that segment's tension, the bias cancels the rest,
    perpendicular to it. A strand hanging straight down needs none.
    Returns bias (C, D, 3) and tension (C, D, 3), the along-segment part of particle j's load (m/s^2)."""
    C, P, _ = rest.shape
    D = P - 1
    u = np.diff(rest, axis=1)
    u = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-12)
    bias = np.zeros((C, D, 3))
    tension = np.zeros((C, D, 3))
    below = np.zeros((C, 3))
    for j in range(D, 0, -1):
        net = gravity + transmit * below
        along = np.sum(net * u[:, j - 1], -1, keepdims=True) * u[:, j - 1]
        bias[:, j - 1] = along - net
        tension[:, j - 1] = below = along
    return bias, tension


def rest_correction(p: "StrandParams", R: np.ndarray, dt: float) -> np.ndarray:
    """(C, D+1, 3) DFTL velocity correction of strands at rest (turned by the anchor rotations R (C, 3, 3)):
    the state ``strand_step`` keeps the drawn shape with, exactly (particle i carries ftl_damp x the
    follow-the-leader move dt^2 x tension of particle i+1)."""
    C, D = p.length.shape
    out = np.zeros((C, D + 1, 3))
    if p.ftl_damp > 0 and D > 1:
        out[:, 1:-1] = p.ftl_damp * dt * dt * np.matmul(p.tension[:, 1:], R.transpose(0, 2, 1))
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., [1, 2, 0]] * b[..., [2, 0, 1]] - a[..., [2, 0, 1]] * b[..., [1, 2, 0]]


def _swing(a: np.ndarray, b: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The minimal rotation taking unit a to unit b (..., 3) applied to v (n, ..., 3):
    c v + w x v + w (w.v) / (1 + c), w = a x b, c = a.b."""
    w = _cross(a, b)
    c = np.add.reduce(a * b, -1)[..., None]
    return c * v + _cross(w, v) + w * (np.add.reduce(w * v, -1)[..., None] / np.maximum(1.0 + c, 1e-6))


def strand_external(X: np.ndarray, R: np.ndarray, p: StrandParams) -> np.ndarray:
    """(C, D, 3) acceleration of particles 1..D: gravity, the natural-curvature bias and the bending
    springs, both carried by the parent segment's current frame (the anchor's for segment 0), the links."""
    KB = np.matmul(np.concatenate([p.rest_dir, p.bias], 1), R.transpose(0, 2, 1))  # (C, 2D, 3) anchor-rigid
    D = p.length.shape[1]
    k, b = KB[:, :D], KB[:, D:]
    u = np.diff(X, axis=1)
    u = u / np.maximum(_norm(u), 1e-12)
    tb = np.empty((2,) + k.shape)
    tb[0, :, :1], tb[1, :, :1] = k[:, :1], b[:, :1]
    if D > 1:  # the parent's swing away from its rigid direction carries the child's target and bias
        tb[:, :, 1:] = _swing(k[:, :-1], u[:, :-1], np.stack([k[:, 1:], b[:, 1:]]))
    bend = p.kappa[..., None] * (X[:, :-1] + p.length[..., None] * tb[0] - X[:, 1:])
    acc = bend + tb[1] + p.gravity[:, None, :] + link_force(X, p)
    acc[:, :-1] -= bend[:, 1:]  # and pushes its parent back (momentum kept): no cascade of one-way drives
    return acc


def _follow(Z: np.ndarray, L: np.ndarray, B: np.ndarray | None = None, T: np.ndarray | None = None) -> np.ndarray:
    """Follow-the-leader: Z (D+1, C, 3) joint rows in place, from the root down each particle first kept at
    least B[k-1] (D-1, C, 1) from the joint before its parent (no fold) and T[k] (D, C, 1) from the root (no
    crumpling towards it), then set at its segment's length L (D, C, 1) from its parent; returns the moves
    (D, C, 3) of particles 1..D."""
    moved = np.empty_like(Z[1:])
    for k in range(len(L)):
        old = Z[k + 1].copy()
        if T is not None:
            d = Z[k + 1] - Z[0]
            Z[k + 1] -= np.minimum(1.0 - T[k] / np.maximum(_norm(d), 1e-12), 0.0) * d
        if B is not None and k >= 1:
            d = Z[k + 1] - Z[k - 1]
            Z[k + 1] -= np.minimum(1.0 - B[k - 1] / np.maximum(_norm(d), 1e-12), 0.0) * d
        d = Z[k + 1] - Z[k]
        Z[k + 1] = Z[k] + d * (L[k] / np.maximum(_norm(d), 1e-12))
        moved[k] = Z[k + 1] - old
    return moved


def _limits(p: StrandParams):
    """(B, T): bend_min (D-1, C, 1) and reach_min (D, C, 1) as joint rows, None where absent."""
    B = p.bend_min.T[:, :, None] if p.bend_min.size and np.any(p.bend_min > 0) else None
    T = p.reach_min.T[:, :, None] if p.reach_min.size and np.any(p.reach_min > 0) else None
    return B, T


def strand_step(X: np.ndarray, X_prev: np.ndarray, corr: np.ndarray, root: np.ndarray, R: np.ndarray,
                cap_a: np.ndarray | None, cap_b: np.ndarray | None, p: StrandParams, dt: float,
                max_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """One internal step of the strands to t + dt (root (C, 3) and anchor rotations R (C, 3, 3) at t + dt);
    corr (C, D+1, 3): DFTL's velocity correction from the step before (metres per step, zeros to start).

        v   = v_root + exp(-drag dt) (x_n - x_{n-1} - v_root) + corr     (relative speed clamped)
        y   = x_n + v + dt^2 a(x_n)                                       (strand_external)
        follow-the-leader from the root (bend_min, reach_min, lengths), push out of the capsules
        corr_i = -ftl_damp d_{i+1}  (d: the follow-the-leader move of the particle below; Mueller et al. 2012)

    Returns the new particles (C, D+1, 3) and the next step's corr."""
    v_root, rel = _velocity(X, X_prev, p.drag, dt, max_speed)
    Z = np.empty((X.shape[1],) + X.shape[:1] + (3,))
    Z[0] = root
    Z[1:] = (X[:, 1:] + v_root + rel + corr[:, 1:] + (dt * dt) * strand_external(X, R, p)).transpose(1, 0, 2)
    L = p.length.T[:, :, None]
    moved = _follow(Z, L, *_limits(p))
    if cap_a is not None and len(cap_a):
        C, D = p.length.shape
        rad = np.concatenate([p.collide_radius] * D)
        Z[1:] = push_out(Z[1:].reshape(-1, 3), cap_a, cap_b, rad).reshape(D, C, 3)
        lo, hi = 0.9 * L, 1.1 * L
        for k in range(D):  # the push-out may stretch a segment: never beyond 10 %
            d = Z[k + 1] - Z[k]
            n = _norm(d)
            Z[k + 1] = Z[k] + d / np.maximum(n, 1e-12) * _clip(n, lo[k], hi[k])
    nxt = np.zeros_like(corr)
    if p.ftl_damp > 0 and X.shape[1] > 2:
        nxt[:, 1:-1] = -p.ftl_damp * moved[1:].transpose(1, 0, 2)
    return Z.transpose(1, 0, 2).copy(), nxt


def strand_relax(X: np.ndarray, root: np.ndarray, R: np.ndarray, p: StrandParams, cap_a, cap_b,
                 iterations: int = 300, tol: float = 1e-9) -> np.ndarray:
    """Quasi-static equilibrium of the strands in a held pose: ``strand_step`` with no velocity and a virtual
    step h^2 = 0.5 / max kappa per strand (x += h^2 a(x) + corr, follow-the-leader, the colliders, corr from
    the moves), so that its fixed point is the dynamic one; stops once no particle moves by ``tol`` metres."""
    X = X.copy()
    X[:, 0] = root
    C, D = p.length.shape
    h2 = 0.5 / np.maximum(np.maximum(p.kappa.max(axis=1), 2.0 * p.link_k * (len(p.links) > 0)), 1e-9)[:, None, None]
    corr = np.zeros_like(X)
    if p.ftl_damp > 0 and D > 1:
        corr[:, 1:-1] = p.ftl_damp * h2 * np.matmul(p.tension[:, 1:], R.transpose(0, 2, 1))
    L = p.length.T[:, :, None]
    for _ in range(iterations):
        Z = (X + corr + np.concatenate([np.zeros_like(X[:, :1]), h2 * strand_external(X, R, p)], 1)).transpose(1, 0, 2)
        moved = _follow(Z, L, *_limits(p))
        if cap_a is not None and len(cap_a):
            Z[1:] = push_out(Z[1:].reshape(-1, 3), cap_a, cap_b,
                             np.concatenate([p.collide_radius] * D)).reshape(D, C, 3)
        Y = Z.transpose(1, 0, 2).copy()
        if p.ftl_damp > 0 and D > 1:
            corr[:, 1:-1] = -p.ftl_damp * moved[1:].transpose(1, 0, 2)
        done = np.abs(Y[:, 1:] - X[:, 1:]).max() < tol
        X = Y
        if done:
            break
    return X
