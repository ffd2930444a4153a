"""Analytic two-bone IK (hip-knee-ankle), vectorised over frames."""

from __future__ import annotations

import numpy as np


def two_bone_ik(H: np.ndarray, K: np.ndarray, A: np.ndarray, T: np.ndarray, pole: np.ndarray,
                eps: float = 1e-4, pole_weight: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """New knee and ankle positions placing the ankle at target T (or as close as the leg reaches).

    H, K, A, T, pole: (N, 3) hip, knee, ankle, target and a fallback bend direction (used when
    the current leg is straight). Bone lengths a = |K - H|, b = |A - K| are kept; the hip-target
    distance d is clamped to [|a - b| + eps, a + b - eps]; the knee angle follows the law of
    cosines, cos(alpha) = (a^2 + d^2 - b^2) / (2 a d), in the bend plane of the current knee.
    Returns (K_new, A_new), each (N, 3).
    """
    a = np.linalg.norm(K - H, axis=-1)
    b = np.linalg.norm(A - K, axis=-1)
    v = T - H
    dist = np.linalg.norm(v, axis=-1)
    u = v / np.maximum(dist, 1e-12)[:, None]
    d = np.clip(dist, np.abs(a - b) + eps, a + b - eps)
    cos_alpha = np.clip((a * a + d * d - b * b) / (2 * a * d), -1.0, 1.0)
    sin_alpha = np.sqrt(1 - cos_alpha ** 2)
    w = K - H
    w = w - np.sum(w * u, axis=-1, keepdims=True) * u
    p = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    # the current bend plane, stabilised by the pole when the leg is (nearly) straight
    w = w + pole_weight * a[:, None] * p / np.maximum(np.linalg.norm(p, axis=-1, keepdims=True), 1e-12)
    w = w / np.maximum(np.linalg.norm(w, axis=-1, keepdims=True), 1e-12)
    K_new = H + a[:, None] * (cos_alpha[:, None] * u + sin_alpha[:, None] * w)
    A_new = H + d[:, None] * u
    return K_new, A_new
