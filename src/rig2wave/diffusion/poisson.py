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

Solver. Writing f = D + delta turns this into the homogeneous problem for the correction field

    sum_{q in N(p)} (delta_p - delta_q) + lam delta_p = 0   for p in O,     delta_q = C_q - D_q for q in K,

whose right-hand side lives only on the seam (O pixels with a K neighbour). It is solved for all colour
channels (and several frames) at once by geometric multigrid: V(2, 2) cycles with red-black Gauss-Seidel,
2x2 cell aggregation, coarse operators by Galerkin projection with piecewise-constant aggregation halved
(which is the coarse-grid rediscretisation of the 5-point Laplacian), bilinear cell-centred prolongation,
and a dense solve on the coarsest grid. Cycles stop when the largest change of delta in one cycle falls
below ``tol`` times the largest seam value |C - D|; with a cycle contraction of about 0.1 this leaves an
error of about a tenth of that (float32 arithmetic; measured against the exact sparse LU solve in
tests/diffusion/test_poisson.py and benchmarks/bench_poisson.py).

Differences to the released code, which calls ``cv2.seamlessClone(src=C, dst=D, mask=1-M, NORMAL_CLONE)``:
that clones C *into* D over the keep region, so the keep region gets C's gradients on D's boundary values
and is not exactly C. We solve the dual problem so that the keep region is reproduced exactly, which is what
Algorithm 1 ("inpaint coarse frames") asks for and what makes SDI with M = 0 identical to plain sampling.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: screening weight of the Poisson problem (relative to the 4-neighbour Laplacian's unit weights)
SCREEN = 1e-4
#: stopping tolerance of the multigrid cycles, relative to the largest seam value |C - D|
TOL = 1e-4
#: frames solved together by :func:`poisson_blend_frames` (bounds the working memory)
BATCH = 4

_MAX_CYCLES = 40
_COARSEST = 64  # cells of the coarsest grid, solved densely
_NU = 2  # Gauss-Seidel sweeps before and after each coarse-grid correction


@dataclass
class _Level:
    """One grid of the hierarchy: the operator (A x)_p = d_p x_p - sum_q w_pq x_q as a 5-point stencil.

    E / S: (F, 1, h, w) weights of the edge to the east / south neighbour (last column / row zero);
    dirichlet: number of fine edges from the cell's unknown pixels to keep pixels; lam: summed screening;
    d = sum of the cell's edge weights + dirichlet * _dirichlet_weight(level) + lam; unit: the finest grid,
    where all edge weights are 1 between unknowns; dinv: 1 / d on unknown cells, 0 elsewhere; red / black:
    (1, 1, h, w) checkerboards; x, b, r: (F, channels, h, w) buffers (unknowns, right-hand side, scratch).
    """

    E: np.ndarray
    S: np.ndarray
    dirichlet: np.ndarray
    lam: np.ndarray
    d: np.ndarray
    unit: bool
    dinv: np.ndarray
    red: np.ndarray
    black: np.ndarray
    unknown: np.ndarray
    x: np.ndarray
    b: np.ndarray
    r: np.ndarray
    dense_pinv: np.ndarray | None = None  # (F, n, n) on the coarsest grid


def _pad_even(a: np.ndarray) -> np.ndarray:
    h, w = a.shape[-2:]
    if h % 2 == 0 and w % 2 == 0:
        return a
    pad = [(0, 0)] * (a.ndim - 2) + [(0, h % 2), (0, w % 2)]
    return np.pad(a, pad)


def _sum2x2(a: np.ndarray) -> np.ndarray:
    a = _pad_even(a)
    return a[..., 0::2, 0::2] + a[..., 1::2, 0::2] + a[..., 0::2, 1::2] + a[..., 1::2, 1::2]


def _dirichlet_weight(level: int) -> float:
    """Coupling per fine seam edge on grid ``level`` (cell size H = 2**level pixels): min(1, 4 / (H + 1)).

    Geometrically the keep pixel's centre lies (H + 1) / 2 pixels from the coarse cell's centre, i.e. a
    weight of 2 H / (H + 1) per face of H fine edges, 2 / (H + 1) per edge; twice that (a stiffer seam
    on the coarse grids, which damps the coarse-grid correction next to it) measured the fastest cycles
    on character masks (contraction ~0.25 per cycle vs ~0.7), see benchmarks/bench_poisson.py.
    """
    return min(1.0, 4.0 / (2.0**level + 1.0))


def _make_level(E, S, dirichlet, lam, level: int, channels: int) -> _Level:
    F, _, h, w = E.shape
    d = dirichlet * np.float32(_dirichlet_weight(level)) + lam
    d += E
    d[..., :, 1:] += E[..., :, :-1]
    d += S
    d[..., 1:, :] += S[..., :-1, :]
    unknown = d > 0
    dinv = np.zeros_like(d)
    np.divide(1.0, d, out=dinv, where=unknown)
    parity = (np.add.outer(np.arange(h), np.arange(w)) % 2 == 0)[None, None]
    buf = lambda: np.zeros((F, channels, h, w), np.float32)  # noqa: E731
    return _Level(E, S, dirichlet, lam, d, level == 0, dinv, parity, ~parity, unknown, buf(), buf(), buf())


def _coarsen(L: _Level, level: int, channels: int) -> _Level:
    """2x2 cell aggregation; edge weights: half the Galerkin sums (the coarse grid's 5-point Laplacian)."""
    E, S = _pad_even(L.E), _pad_even(L.S)
    Ec = 0.5 * (E[..., 0::2, 1::2] + E[..., 1::2, 1::2])
    Sc = 0.5 * (S[..., 1::2, 0::2] + S[..., 1::2, 1::2])
    return _make_level(Ec, Sc, _sum2x2(L.dirichlet), _sum2x2(L.lam), level, channels)


def _dense(L: _Level) -> np.ndarray:
    """Pseudo-inverse of the coarsest operator, (F, n, n) with n = h * w (rows of non-unknowns are zero)."""
    F, _, h, w = L.d.shape
    n = h * w
    A = np.zeros((F, n, n))
    idx = np.arange(n).reshape(h, w)
    A[:, idx.ravel(), idx.ravel()] = L.d.reshape(F, n)
    for Wt, p, q in ((L.E, idx[:, :-1], idx[:, 1:]), (L.S, idx[:-1, :], idx[1:, :])):
        wt = (Wt[:, 0, : p.shape[0], : p.shape[1]]).reshape(F, -1)
        A[:, p.ravel(), q.ravel()] = -wt
        A[:, q.ravel(), p.ravel()] = -wt
    return np.linalg.pinv(A).astype(np.float32)


def _hierarchy(unknown: np.ndarray, screen: float, channels: int) -> list[_Level]:
    """unknown: (F, H, W) bool -> grids from fine to coarse."""
    F, H, W = unknown.shape
    deg = np.zeros((F, H, W), np.float32)
    deg[:, 1:, :] += 1.0
    deg[:, :-1, :] += 1.0
    deg[:, :, 1:] += 1.0
    deg[:, :, :-1] += 1.0
    u = unknown[:, None]
    E = np.zeros(u.shape, np.float32)
    S = np.zeros(u.shape, np.float32)
    E[..., :, :-1] = u[..., :, :-1] & u[..., :, 1:]
    S[..., :-1, :] = u[..., :-1, :] & u[..., 1:, :]
    neighbours = E.copy()
    neighbours[..., :, 1:] += E[..., :, :-1]
    neighbours += S
    neighbours[..., 1:, :] += S[..., :-1, :]
    dirichlet = np.where(u, deg[:, None] - neighbours, np.float32(0.0))
    lam = np.where(u, np.float32(screen), np.float32(0.0))
    levels = [_make_level(E, S, dirichlet, lam, 0, channels)]
    while levels[-1].d.shape[-1] * levels[-1].d.shape[-2] > _COARSEST and min(levels[-1].d.shape[-2:]) > 2:
        levels.append(_coarsen(levels[-1], len(levels), channels))
    levels[-1].dense_pinv = _dense(levels[-1])
    return levels


def _neighbours(L: _Level, x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out = sum_q w_pq x_q (x is zero off the unknown cells)."""
    if L.unit:
        out[..., :, :-1] = x[..., :, 1:]
        out[..., :, -1] = 0.0
        out[..., :, 1:] += x[..., :, :-1]
        out[..., :-1, :] += x[..., 1:, :]
        out[..., 1:, :] += x[..., :-1, :]
        return out
    E, S = L.E[..., :, :-1], L.S[..., :-1, :]
    np.multiply(E, x[..., :, 1:], out=out[..., :, :-1])
    out[..., :, -1] = 0.0
    out[..., :, 1:] += E * x[..., :, :-1]
    out[..., :-1, :] += S * x[..., 1:, :]
    out[..., 1:, :] += S * x[..., :-1, :]
    return out


def _smooth(L: _Level, sweeps: int, colours) -> None:
    """Red-black Gauss-Seidel on L.x for L.b (uses L.r as scratch)."""
    for _ in range(sweeps):
        for colour in colours:
            nb = _neighbours(L, L.x, L.r)
            nb += L.b
            nb *= L.dinv
            np.copyto(L.x, nb, where=colour)


def _residual(L: _Level) -> np.ndarray:
    r = _neighbours(L, L.x, L.r)
    r += L.b
    r -= L.d * L.x
    r *= L.unknown
    return r


def _prolong(xc: np.ndarray, h: int, w: int) -> np.ndarray:
    """Bilinear cell-centred interpolation (weights 3/4, 1/4 per axis; edge-replicated = Neumann)."""
    p = np.concatenate([xc[..., :1, :], xc, xc[..., -1:, :]], axis=-2)
    rows = np.empty(xc.shape[:-2] + (2 * xc.shape[-2], xc.shape[-1]), xc.dtype)
    rows[..., 0::2, :] = 0.75 * xc + 0.25 * p[..., :-2, :]
    rows[..., 1::2, :] = 0.75 * xc + 0.25 * p[..., 2:, :]
    p = np.concatenate([rows[..., :1], rows, rows[..., -1:]], axis=-1)
    out = np.empty(rows.shape[:-1] + (2 * rows.shape[-1],), xc.dtype)
    out[..., 0::2] = 0.75 * rows + 0.25 * p[..., :-2]
    out[..., 1::2] = 0.75 * rows + 0.25 * p[..., 2:]
    return out[..., :h, :w]


def _vcycle(levels: list[_Level], k: int = 0) -> None:
    L = levels[k]
    if L.dense_pinv is not None:
        F, Ch, h, w = L.b.shape
        L.x[...] = (L.dense_pinv @ L.b.reshape(F, Ch, h * w).transpose(0, 2, 1)).transpose(0, 2, 1).reshape(L.b.shape)
        return
    _smooth(L, _NU, (L.red, L.black))
    Lc = levels[k + 1]
    Lc.b[...] = _sum2x2(_residual(L))
    Lc.x[...] = 0.0
    _vcycle(levels, k + 1)
    L.x += _prolong(Lc.x, *L.x.shape[-2:]) * L.unknown
    _smooth(L, _NU, (L.black, L.red))


def _solve_correction(g: np.ndarray, regenerate: np.ndarray, screen: float, tol: float) -> np.ndarray:
    """delta on the regenerate cells for seam values g = C - D.

    g: (F, Ch, H, W) float; regenerate: (F, H, W) bool. Returns (F, Ch, H, W) float32, zero off O.
    """
    F, Ch, H, W = g.shape
    O = regenerate[:, None]
    gK = np.where(O, 0.0, g).astype(np.float32)  # Dirichlet values on K
    levels = _hierarchy(regenerate, screen, Ch)
    fine = levels[0]
    b = _neighbours(fine, gK, fine.b)  # sum of the K neighbours' values ...
    b *= O  # ... on the O cells next to the seam
    scale = float(np.abs(b).max()) if b.size else 0.0
    if scale == 0.0:
        return np.zeros_like(fine.x)
    previous = np.zeros_like(fine.x)
    for _ in range(_MAX_CYCLES):
        previous[...] = fine.x
        _vcycle(levels)
        previous -= fine.x
        if np.abs(previous).max() <= tol * scale:
            break
    return fine.x


def _check(C: np.ndarray, D: np.ndarray, O: np.ndarray, screen: float) -> None:
    if C.shape != D.shape or C.shape[:-1] != O.shape:
        raise ValueError(f"shapes differ: coarse {C.shape}, estimate {D.shape}, mask {O.shape}")
    if not screen >= 0.0:
        raise ValueError(f"screen must be >= 0, got {screen}")


def poisson_blend(coarse: np.ndarray, estimate: np.ndarray, regenerate: np.ndarray, screen: float = SCREEN,
                  tol: float = TOL) -> np.ndarray:
    """Blend ``estimate`` into ``coarse`` over ``regenerate``.

    coarse, estimate: (H, W, C) float (any range, typically [0, 1]); regenerate: (H, W) bool, M == 1.
    Returns (H, W, C) float64, equal to ``coarse`` where ``regenerate`` is False, not clipped.
    """
    return poisson_blend_frames(np.asarray(coarse)[None], np.asarray(estimate)[None], np.asarray(regenerate)[None],
                                screen, tol)[0]


def poisson_blend_frames(coarse: np.ndarray, estimate: np.ndarray, regenerate: np.ndarray, screen: float = SCREEN,
                         tol: float = TOL, batch: int = BATCH) -> np.ndarray:
    """Frame-wise :func:`poisson_blend`: (F, H, W, C), (F, H, W, C), (F, H, W) -> (F, H, W, C) float64."""
    C = np.asarray(coarse, dtype=np.float64)
    D = np.asarray(estimate, dtype=np.float64)
    O = np.asarray(regenerate, dtype=bool)
    _check(C, D, O, screen)
    out = C.copy()
    for i in range(0, len(C), batch):
        sl = slice(i, i + batch)
        if not O[sl].any():
            continue
        g = (C[sl] - D[sl]).transpose(0, 3, 1, 2)  # (F, Ch, H, W)
        delta = _solve_correction(g, O[sl], screen, tol).transpose(0, 2, 3, 1)
        np.copyto(out[sl], D[sl] + delta, where=O[sl][..., None])
    return out
