"""Vectorised spring-bone chains (VRM SpringBone style, continuous-time parameters).

State: joint positions X (C, D+1, 3) in world metres; joint 0 of every chain is kinematic (rigid
with its anchor bone).  One internal step of length dt, root to tip, for segment k (head k,
tail k+1), with all C chains at once:

    target   tau_k = swing(d_kin_{k-1} -> d_{k-1}) R_anchor u_k      (tau_0 = R_anchor u_0)
    accel    a_k   = tau_k + g
    verlet   x'    = x_n + exp(-drag dt) (x_n - x_{n-1}) + dt^2 a_k   (speed clamped)
    length   x'    = head + L (x' - head) / |x' - head|
    collide  x'    = out of every capsule (radius + hit radius), then the length again

where u_k = stiffness r_k (- gravity, with hold_shape) is the segment's target in the anchor's
rest frame and swing(a -> b) the minimal rotation taking a to b.  A segment is at rest exactly
when it points along a_k, which gives the closed-form equilibrium ``equilibrium``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig2wave.dynamics.colliders import push_out


@dataclass
class ChainParams:
    """Per-chain constants. u: (C, D, 3) targets in the anchor's rest frame (m/s^2);
    gravity: (C, 3) m/s^2; drag: (C,) 1/s; length: (C, D) m; collide_radius: (C, K) m, the
    capsule radius plus the chain's hit radius (0 disables a capsule for a chain)."""

    u: np.ndarray
    gravity: np.ndarray
    drag: np.ndarray
    length: np.ndarray
    collide_radius: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def swing(a: np.ndarray, b: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Apply the minimal rotation taking unit a to unit b (..., 3) to vectors v (..., 3) (Rodrigues)."""
    c = np.sum(a * b, -1, keepdims=True)
    axis = np.cross(a, b)
    return v * c + np.cross(axis, v) + axis * (np.sum(axis * v, -1, keepdims=True) / np.maximum(1.0 + c, 1e-6))


def _rotate(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(C, 3, 3) @ (C, 3) -> (C, 3)."""
    return np.einsum("cab,cb->ca", R, v)


def equilibrium(root: np.ndarray, R: np.ndarray, d_kin: np.ndarray, p: ChainParams) -> np.ndarray:
    """Static equilibrium joints (C, D+1, 3): each segment along its a_k, root to tip (no collisions).

    root: (C, 3) kinematic root joints; R: (C, 3, 3) anchor rotations; d_kin: (C, D, 3) kinematic
    (rigid) unit directions of the segments."""
    C, D = p.length.shape
    X = np.empty((C, D + 1, 3))
    X[:, 0] = root
    d_prev = None
    for k in range(D):
        tau = _rotate(R, p.u[:, k])
        if k > 0:
            tau = swing(d_kin[:, k - 1], d_prev, tau)
        a = tau + p.gravity
        ok = np.linalg.norm(a, axis=-1, keepdims=True) > 1e-9
        d = np.where(ok, _unit(a), d_kin[:, k])
        X[:, k + 1] = X[:, k] + d * p.length[:, k, None]
        d_prev = d
    return X


def step(X: np.ndarray, X_prev: np.ndarray, root: np.ndarray, R: np.ndarray, d_kin: np.ndarray,
         cap_a: np.ndarray | None, cap_b: np.ndarray | None, p: ChainParams, dt: float,
         max_speed: float) -> np.ndarray:
    """One internal step; returns the new joints (C, D+1, 3). cap_a/cap_b: (K, 3) capsule ends
    (None: no collisions)."""
    C, D = p.length.shape
    damp = np.exp(-p.drag * dt)[:, None]
    vmax = max_speed * dt
    Xn = np.empty_like(X)
    Xn[:, 0] = root
    d_prev = None
    for k in range(D):
        head = Xn[:, k]
        tau = _rotate(R, p.u[:, k])
        if k > 0:
            tau = swing(d_kin[:, k - 1], d_prev, tau)
        vel = (X[:, k + 1] - X_prev[:, k + 1]) * damp
        speed = np.linalg.norm(vel, axis=-1, keepdims=True)
        vel = np.where(speed > vmax, vel * (vmax / np.maximum(speed, 1e-12)), vel)
        nxt = X[:, k + 1] + vel + (dt * dt) * (tau + p.gravity)
        L = p.length[:, k, None]
        nxt = head + _unit(nxt - head) * L
        if cap_a is not None and len(cap_a):
            nxt = push_out(nxt, cap_a, cap_b, p.collide_radius)
            nxt = head + _unit(nxt - head) * L
        Xn[:, k + 1] = nxt
        d_prev = _unit(nxt - head)
    return Xn
