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

whose right-hand side lives only on the seam (O pixels with a K neighbour); then C_inpainted = D + delta
on O and C on K. It is solved for all colour channels (optionally several frames) at once by geometric
multigrid (pure numpy, float32): V(2, 2) cycles with red-black Gauss-Seidel on contiguous sub-lattices,
2x2 cell aggregation with half the Galerkin edge sums (the coarse grid's 5-point Laplacian), the summed
screening, a stiffened seam coupling (:func:`_dirichlet_weight`), bilinear cell-centred prolongation and a
dense solve on the coarsest grid (<= 64 cells). One cycle contracts the error by about 4 on character
masks. Cycles stop when the largest change of delta in a cycle falls below ``tol`` (default 1e-3) times
the largest seam value |C - D|, which bounds the remaining error by about tol / 3 of that; float32
rounding, amplified by the weak screening, leaves a floor of ~2e-4 (0.05 grey levels). Measured against
the exact sparse LU solve of the same system (tests/diffusion/test_poisson.py, benchmarks/bench_poisson.py):
max difference 0.05 grey levels at 768x512, 0.14-0.15 CPU-s per frame instead of 2.5 s.

Differences to the released code, which calls ``cv2.seamlessClone(src=C, dst=D, mask=1-M, NORMAL_CLONE)``:
that clones C *into* D over the keep region, so the keep region gets C's gradients on D's boundary values
and is not exactly C. We solve the dual problem so that the keep region is reproduced exactly, which is what
Algorithm 1 ("inpaint coarse frames") asks for and what makes SDI with M = 0 identical to plain sampling.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

#: screening weight of the Poisson problem (relative to the 4-neighbour Laplacian's unit weights)
SCREEN = 1e-4
#: stopping tolerance of the multigrid cycles, relative to the largest seam value |C - D|
TOL = 1e-3
#: frames solved together by :func:`poisson_blend_frames`; one is fastest on a 2-core machine (a frame's
#: working set, ~10 MB at 768x512, stays in cache; 4 frames together cost 1.3x per frame)
BATCH = 1

_MAX_CYCLES = 40
_COARSEST = 64  # cells of the coarsest grid, solved densely
_NU = 2  # Gauss-Seidel sweeps before and after each coarse-grid correction


def _pad_even(a: np.ndarray) -> np.ndarray:
    h, w = a.shape[-2:]
    if h % 2 == 0 and w % 2 == 0:
        return a
    pad = [(0, 0)] * (a.ndim - 2) + [(0, h % 2), (0, w % 2)]
    return np.pad(a, pad)


def _split(a: np.ndarray) -> np.ndarray:
    """(..., h, w) -> (4, ..., ceil(h/2), ceil(w/2)) contiguous sub-lattices, k = 2 (row % 2) + (col % 2)."""
    a = _pad_even(a)
    return np.stack([a[..., 0::2, 0::2], a[..., 0::2, 1::2], a[..., 1::2, 0::2], a[..., 1::2, 1::2]])


def _merge(q: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_split` (without cropping): (4, ..., h2, w2) -> (..., 2 h2, 2 w2)."""
    out = np.empty(q.shape[1:-2] + (2 * q.shape[-2], 2 * q.shape[-1]), q.dtype)
    out[..., 0::2, 0::2], out[..., 0::2, 1::2], out[..., 1::2, 0::2], out[..., 1::2, 1::2] = q
    return out


def _dirichlet_weight(level: int) -> float:
    """Coupling per fine seam edge on grid ``level`` (cell size H = 2**level pixels): min(1, 4 / (H + 1)).

    Geometrically the keep pixel's centre lies (H + 1) / 2 pixels from the coarse cell's centre, i.e. a
    weight of 2 H / (H + 1) per face of H fine edges, 2 / (H + 1) per edge; twice that (a stiffer seam
    on the coarse grids, which damps the coarse-grid correction next to it) measured the fastest cycles
    on character masks (contraction ~0.25 per cycle vs ~0.7 for the geometric value).
    """
    return min(1.0, 4.0 / (2.0**level + 1.0))


@dataclass
class _Level:
    """One grid of the hierarchy: the operator (A x)_p = d_p x_p - sum_q w_pq x_q as a 5-point stencil.

    Full layout (F, 1, h, w), h and w the cells covering the image (``real``): E / S the weights of the
    edge to the east / south neighbour (last column / row zero); dirichlet: number of fine edges from the
    cell's unknown pixels to keep pixels; lam: summed screening; d = sum of the cell's edge weights +
    dirichlet * _dirichlet_weight(level) + lam (0: not an unknown). The smoother works on the four
    sub-lattices (_split, padded to even sizes with inert cells): Eq, Sq, dq, dinvq, uq (unknown as 0/1)
    of shape (4, F, 1, h2, w2), and the unknowns x, right-hand side b, residual r of shape
    (4, F, channels, h2, w2). unit: the finest grid (weights 1 between unknowns, so no multiplications).
    """

    E: np.ndarray
    S: np.ndarray
    dirichlet: np.ndarray
    lam: np.ndarray
    level: int
    channels: int

    def __post_init__(self):
        E, S = self.E, self.S
        d = self.dirichlet * np.float32(_dirichlet_weight(self.level)) + self.lam
        d += E
        d[..., :, 1:] += E[..., :, :-1]
        d += S
        d[..., 1:, :] += S[..., :-1, :]
        self.d = d
        self.real = d.shape[-2:]
        self.unit = self.level == 0
        dinv = np.zeros_like(d)
        np.divide(1.0, d, out=dinv, where=d > 0)
        self.Eq, self.Sq, self.dq, self.dinvq = _split(E), _split(S), _split(d), _split(dinv)
        self.uq = (self.dq > 0).astype(np.float32)
        shape = (4, d.shape[0], self.channels) + self.dq.shape[-2:]
        self.x, self.b, self.r = np.zeros(shape, np.float32), np.zeros(shape, np.float32), np.zeros(shape, np.float32)
        self.out, self.tmp = np.empty(shape[1:], np.float32), np.empty(shape[1:], np.float32)
        self.dense_pinv = None  # (F, n, n) on the coarsest grid

    def coarsen(self) -> "_Level":
        """2x2 cell aggregation; edge weights: half the Galerkin sums (the coarse grid's 5-point Laplacian)."""
        E, S = _pad_even(self.E), _pad_even(self.S)
        Ec = 0.5 * (E[..., 0::2, 1::2] + E[..., 1::2, 1::2])
        Sc = 0.5 * (S[..., 1::2, 0::2] + S[..., 1::2, 1::2])
        return _Level(Ec, Sc, _split(self.dirichlet).sum(0), _split(self.lam).sum(0), self.level + 1, self.channels)

    def dense(self) -> None:
        """Pseudo-inverse of this (coarsest) operator, (F, n, n) with n = h * w (non-unknown rows zero)."""
        F, _, h, w = self.d.shape
        n = h * w
        A = np.zeros((F, n, n))
        idx = np.arange(n).reshape(h, w)
        A[:, idx.ravel(), idx.ravel()] = self.d.reshape(F, n)
        for Wt, p, q in ((self.E[:, 0, :, :-1], idx[:, :-1], idx[:, 1:]), (self.S[:, 0, :-1, :], idx[:-1, :], idx[1:, :])):
            A[:, p.ravel(), q.ravel()] = -Wt.reshape(F, -1)
            A[:, q.ravel(), p.ravel()] = -Wt.reshape(F, -1)
        self.dense_pinv = np.linalg.pinv(A).astype(np.float32)

    def neighbours(self, k: int) -> np.ndarray:
        """sum_q w_pq x_q on sub-lattice k = 2a + c (into self.out; x is zero off the unknowns)."""
        a, c = divmod(k, 2)
        h, v = 2 * a + 1 - c, 2 * (1 - a) + c  # the horizontal and vertical partner sub-lattices
        x, out, tmp = self.x, self.out, self.tmp
        if self.unit:
            np.copyto(out, x[h])
            if c == 0:  # west partner x_h[i, j - 1]
                out[..., 1:] += x[h][..., :-1]
            else:  # east partner x_h[i, j + 1]
                out[..., :-1] += x[h][..., 1:]
            out += x[v]
            if a == 0:  # north partner x_v[i - 1, j]
                out[..., 1:, :] += x[v][..., :-1, :]
            else:  # south partner x_v[i + 1, j]
                out[..., :-1, :] += x[v][..., 1:, :]
            return out
        E, S = self.Eq, self.Sq
        if c == 0:  # east partner x_h[i, j] (weight E_k), west partner x_h[i, j - 1] (weight E_h)
            np.multiply(E[k], x[h], out=out)
            np.multiply(E[h][..., :-1], x[h][..., :-1], out=tmp[..., 1:])
            out[..., 1:] += tmp[..., 1:]
        else:  # west partner x_h[i, j] (weight E_h), east partner x_h[i, j + 1] (weight E_k)
            np.multiply(E[h], x[h], out=out)
            np.multiply(E[k][..., :-1], x[h][..., 1:], out=tmp[..., :-1])
            out[..., :-1] += tmp[..., :-1]
        if a == 0:  # south partner x_v[i, j] (weight S_k), north partner x_v[i - 1, j] (weight S_v)
            np.multiply(S[k], x[v], out=tmp)
            out += tmp
            np.multiply(S[v][..., :-1, :], x[v][..., :-1, :], out=tmp[..., 1:, :])
            out[..., 1:, :] += tmp[..., 1:, :]
        else:  # north partner x_v[i, j] (weight S_v), south partner x_v[i + 1, j] (weight S_k)
            np.multiply(S[v], x[v], out=tmp)
            out += tmp
            np.multiply(S[k][..., :-1, :], x[v][..., 1:, :], out=tmp[..., :-1, :])
            out[..., :-1, :] += tmp[..., :-1, :]
        return out

    def smooth(self, sweeps: int, colours) -> None:
        """Red-black Gauss-Seidel: x_k = (b_k + sum_q w_pq x_q) / d_k, one sub-lattice at a time."""
        for _ in range(sweeps):
            for colour in colours:
                for k in colour:
                    out = self.neighbours(k)
                    out += self.b[k]
                    np.multiply(out, self.dinvq[k], out=self.x[k])

    def residual(self) -> np.ndarray:
        """r = b - A x on the unknowns (4, F, channels, h2, w2)."""
        for k in range(4):
            out = self.neighbours(k)
            out += self.b[k]
            np.multiply(self.dq[k], self.x[k], out=self.tmp)
            out -= self.tmp
            np.multiply(out, self.uq[k], out=self.r[k])
        return self.r


_RED, _BLACK = (0, 3), (1, 2)


def _hierarchy(unknown: np.ndarray, screen: float, channels: int) -> list[_Level]:
    """unknown: (F, H, W) bool -> grids from fine to coarse."""
    F, H, W = unknown.shape
    deg = np.zeros((F, 1, H, W), np.float32)
    deg[..., 1:, :] += 1.0
    deg[..., :-1, :] += 1.0
    deg[..., :, 1:] += 1.0
    deg[..., :, :-1] += 1.0
    u = unknown[:, None]
    E = np.zeros(u.shape, np.float32)
    S = np.zeros(u.shape, np.float32)
    E[..., :, :-1] = u[..., :, :-1] & u[..., :, 1:]
    S[..., :-1, :] = u[..., :-1, :] & u[..., 1:, :]
    neighbours = E.copy()
    neighbours[..., :, 1:] += E[..., :, :-1]
    neighbours += S
    neighbours[..., 1:, :] += S[..., :-1, :]
    dirichlet = np.where(u, deg - neighbours, np.float32(0.0))
    lam = np.where(u, np.float32(screen), np.float32(0.0))
    levels = [_Level(E, S, dirichlet, lam, 0, channels)]
    while np.prod(levels[-1].real) > _COARSEST and min(levels[-1].real) > 2:
        levels.append(levels[-1].coarsen())
    levels[-1].dense()
    return levels


def _prolong(xc: np.ndarray, out: np.ndarray, k: int) -> np.ndarray:
    """Bilinear cell-centred interpolation of the coarse grid xc (F, Ch, h2, w2) onto fine sub-lattice k:
    fine pixel (2i + a, 2j + c) takes 3/4, 1/4 per axis from coarse (i, j) and its neighbour towards the
    pixel (edge-replicated at the border = Neumann). Writes (F, Ch, h2, w2) into ``out``."""
    a, c = divmod(k, 2)
    rows = 0.75 * xc
    if a == 0:
        rows[..., 1:, :] += 0.25 * xc[..., :-1, :]
        rows[..., :1, :] += 0.25 * xc[..., :1, :]
    else:
        rows[..., :-1, :] += 0.25 * xc[..., 1:, :]
        rows[..., -1:, :] += 0.25 * xc[..., -1:, :]
    np.multiply(rows, 0.75, out=out)
    if c == 0:
        out[..., 1:] += 0.25 * rows[..., :-1]
        out[..., :1] += 0.25 * rows[..., :1]
    else:
        out[..., :-1] += 0.25 * rows[..., 1:]
        out[..., -1:] += 0.25 * rows[..., -1:]
    return out


def _vcycle(levels: list[_Level], n: int = 0) -> None:
    L = levels[n]
    if L.dense_pinv is not None:
        b = _merge(L.b)[..., : L.real[0], : L.real[1]]
        F, Ch, h, w = b.shape
        x = (L.dense_pinv @ b.reshape(F, Ch, h * w).transpose(0, 2, 1)).transpose(0, 2, 1).reshape(b.shape)
        L.x[...] = _split(x)
        return
    L.smooth(_NU, (_RED, _BLACK))
    Lc = levels[n + 1]
    Lc.b[...] = _split(L.residual().sum(0)[..., : Lc.real[0], : Lc.real[1]])  # restriction: sum of 2x2
    Lc.x[...] = 0.0
    _vcycle(levels, n + 1)
    xc = _merge(Lc.x)[..., : Lc.real[0], : Lc.real[1]]
    xc = np.pad(xc, [(0, 0), (0, 0), (0, L.x.shape[-2] - xc.shape[-2]), (0, L.x.shape[-1] - xc.shape[-1])], mode="edge")
    for k in range(4):
        e = _prolong(xc, L.out, k)
        e *= L.uq[k]
        L.x[k] += e
    L.smooth(_NU, (_BLACK, _RED))


def _solve_correction(g: np.ndarray, regenerate: np.ndarray, screen: float, tol: float) -> np.ndarray:
    """delta on the regenerate cells for seam values g = C - D.

    g: (F, Ch, H, W) float; regenerate: (F, H, W) bool. Returns (F, Ch, H, W) float32, zero off O.
    """
    F, Ch, H, W = g.shape
    O = regenerate[:, None]
    gK = np.where(O, 0.0, g).astype(np.float32)  # Dirichlet values on K
    # b = sum of the K neighbours' values on the O cells next to the seam
    b = np.zeros_like(gK)
    b[..., :, :-1] += gK[..., :, 1:]
    b[..., :, 1:] += gK[..., :, :-1]
    b[..., :-1, :] += gK[..., 1:, :]
    b[..., 1:, :] += gK[..., :-1, :]
    b *= O
    seam = np.zeros(O.shape, bool)  # K cells next to O
    seam[..., :, :-1] |= O[..., :, 1:]
    seam[..., :, 1:] |= O[..., :, :-1]
    seam[..., :-1, :] |= O[..., 1:, :]
    seam[..., 1:, :] |= O[..., :-1, :]
    scale = float(np.abs(gK * (seam & ~O)).max())  # their largest |C - D|
    if scale == 0.0:
        return np.zeros((F, Ch, H, W), np.float32)
    levels = _hierarchy(regenerate, screen, Ch)
    fine = levels[0]
    fine.b[...] = _split(b)
    previous = np.empty_like(fine.x)
    for _ in range(_MAX_CYCLES):
        previous[...] = fine.x
        _vcycle(levels)
        previous -= fine.x
        change = float(np.abs(previous).max())
        if change <= tol * scale:
            break
    else:
        warnings.warn(f"poisson_blend: {_MAX_CYCLES} multigrid cycles left a change of {change:.3g} "
                      f"(> tol {tol:g} x seam value {scale:.3g}); the blend may be inexact", RuntimeWarning)
    return _merge(fine.x)[..., :H, :W]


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
