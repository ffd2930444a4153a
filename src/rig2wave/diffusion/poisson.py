"""Poisson (gradient-domain) blending of the decoded SDI estimate into the coarse render.

SDI inpaints the coarse frames with the decoded blended estimate at tau_1 (paper, Sec. "Reference
Switching", Fig. "Poisson"; Perez et al. 2003):

    C_inpainted = C                     on the keep region  K = {M == 0}   (exactly, bit for bit)
    C_inpainted = f                     on the regenerate region  O = {M == 1}

where f solves, per colour channel, the screened Poisson problem on O

    sum_{q in N(p)} (f_p - f_q) + lam f_p = sum_{q in N(p)} (D_p - D_q) + lam D_p     for p in O,
    f_q = C_q for q in K                                                              (Dirichlet seam)

with N(p) the 4-neighbours inside the image (Neumann at the image border) and D the decoded estimate:
f keeps D's gradients and meets C continuously at the seam. The tiny screening term ``lam`` makes the
system well posed for regions that touch no keep pixel (there f = D exactly).

Differences to the released code, which calls ``cv2.seamlessClone(src=C, dst=D, mask=1-M, NORMAL_CLONE)``:
that clones C *into* D over the keep region, so the keep region gets C's gradients on D's boundary values
and is not exactly C. We solve the dual problem so that the keep region is reproduced exactly, which is what
Algorithm 1 ("inpaint coarse frames") asks for and what makes SDI with M = 0 identical to plain sampling.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: screening weight of the Poisson problem (relative to the 4-neighbour Laplacian's unit weights)
SCREEN = 1e-4


def poisson_blend(coarse: np.ndarray, estimate: np.ndarray, regenerate: np.ndarray, screen: float = SCREEN) -> np.ndarray:
    """Blend ``estimate`` into ``coarse`` over ``regenerate``.

    coarse, estimate: (H, W, C) float (any range, typically [0, 1]); regenerate: (H, W) bool, M == 1.
    Returns (H, W, C) float64, equal to ``coarse`` where ``regenerate`` is False, not clipped.
    """
    C = np.asarray(coarse, dtype=np.float64)
    D = np.asarray(estimate, dtype=np.float64)
    O = np.asarray(regenerate, dtype=bool)
    if C.shape != D.shape or C.shape[:2] != O.shape:
        raise ValueError(f"shapes differ: coarse {C.shape}, estimate {D.shape}, mask {O.shape}")
    out = C.copy()
    n = int(O.sum())
    if n == 0:
        return out
    H, W = O.shape
    index = np.full((H, W), -1, dtype=np.int64)
    index[O] = np.arange(n)
    ys, xs = np.nonzero(O)

    rows, cols, vals = [], [], []
    degree = np.zeros(n)
    rhs = screen * D[ys, xs]  # (n, C)
    for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        qy, qx = ys + dy, xs + dx
        inside = (qy >= 0) & (qy < H) & (qx >= 0) & (qx < W)
        p = np.nonzero(inside)[0]
        qy, qx = qy[inside], qx[inside]
        degree[p] += 1.0
        rhs[p] += D[ys[p], xs[p]] - D[qy, qx]  # guidance: the estimate's gradient
        q = index[qy, qx]
        unknown = q >= 0
        rows.append(p[unknown])
        cols.append(q[unknown])
        vals.append(np.full(int(unknown.sum()), -1.0))
        known = ~unknown
        rhs[p[known]] += C[qy[known], qx[known]]  # Dirichlet seam: the coarse render's values
    rows.append(np.arange(n))
    cols.append(np.arange(n))
    vals.append(degree + screen)
    A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    f = spla.splu(A).solve(rhs)
    out[ys, xs] = f
    return out


def poisson_blend_frames(coarse: np.ndarray, estimate: np.ndarray, regenerate: np.ndarray) -> np.ndarray:
    """Frame-wise :func:`poisson_blend`: (F, H, W, C), (F, H, W, C), (F, H, W) -> (F, H, W, C) float64."""
    return np.stack([poisson_blend(c, d, m) for c, d, m in zip(coarse, estimate, regenerate)])
