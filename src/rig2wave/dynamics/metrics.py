"""Secondary-motion figures (design notes section 6): the geometric flow of the dynamics.

delta_v(t) = x_dyn,v(t) - x_kin,v(t), the displacement of the dynamic run against plain skinning,
projected to pixels (exact, no optical-flow error).
"""

from __future__ import annotations

import numpy as np


def secondary_motion(dynamic: np.ndarray, kinematic: np.ndarray, mask_weight: np.ndarray,
                     px_per_m: float | None = None, camera=None, threshold: float = 0.5) -> dict:
    """Projected secondary displacement inside the mask.

    dynamic, kinematic: (F, V, 3) metres; mask_weight: (V,) in [0, 1] (the SDI weight or the
    dynamics region weight), "inside" = weight >= threshold; projection: ``camera.project`` per
    frame when a camera (rig2wave.render.camera.Camera) is given, else orthographic front view with
    ``px_per_m`` pixels per metre. Returns mean_px / p95_px / max_px over (frames x inside
    vertices), and leak_max_m, the largest 3D displacement of a vertex with weight 0 (should be 0)."""
    dyn = np.asarray(dynamic, np.float64)
    kin = np.asarray(kinematic, np.float64)
    w = np.asarray(mask_weight, np.float64)
    if dyn.shape != kin.shape or dyn.ndim != 3 or w.shape != (dyn.shape[1],):
        raise ValueError(f"secondary_motion: shapes {dyn.shape}, {kin.shape}, weight {w.shape}")
    inside = w >= threshold
    outside = w == 0
    leak = float(np.abs(dyn[:, outside] - kin[:, outside]).max()) if outside.any() else 0.0
    if not inside.any():
        return {"mean_px": 0.0, "p95_px": 0.0, "max_px": 0.0, "vertices": 0, "leak_max_m": leak}
    if camera is not None:
        pd = np.stack([camera.project(dyn[f, inside], f)[0] for f in range(len(dyn))])
        pk = np.stack([camera.project(kin[f, inside], f)[0] for f in range(len(kin))])
        d = np.linalg.norm(pd.astype(np.float64) - pk, axis=-1)
    else:
        if px_per_m is None:
            raise ValueError("secondary_motion: give px_per_m or a camera")
        d = np.linalg.norm(dyn[:, inside, :2] - kin[:, inside, :2], axis=-1) * px_per_m
    return {"mean_px": float(d.mean()), "p95_px": float(np.percentile(d, 95)), "max_px": float(d.max()),
            "vertices": int(inside.sum()), "leak_max_m": leak}
