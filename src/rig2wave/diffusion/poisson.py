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
on O and C on K. It is solved for all colour channels (optionally several frames) at once by conjugate
gradients preconditioned with one geometric multigrid V(2, 2) cycle (pure numpy, float32): red-black
Gauss-Seidel on contiguous sub-lattices, 2x2 cell aggregation with half the Galerkin edge sums (the coarse
grid's 5-point Laplacian), the summed screening, a stiffened seam coupling (:func:`_dirichlet_weight`),
bilinear cell-centred prolongation P, restriction P^T, and a dense solve on the coarsest grid (<= 64 cells).
The cycle is symmetric positive definite, so the iteration converges on any mask; plain V-cycles with this
coarse operator contract well on character masks (~4x per cycle) but only ~0.9 per cycle on some (a keep
block standing on the image border), which the Krylov wrapper absorbs (5-8 iterations on both). Iterations
stop when the largest change of delta in one falls below ``tol`` (default 1e-3) times the largest seam
value |C - D|; float32 rounding, amplified by the weak screening, leaves a floor of ~2e-4 (0.05 grey
levels). Measured against the exact sparse LU solve of the same system (tests/diffusion/test_poisson.py,
benchmarks/bench_poisson.py): max difference 0.06 grey levels at 768x512, ~0.14 CPU-s per frame instead of
2.5 s on a loaded 2-core machine.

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
#: stopping tolerance of the iterations: largest change of delta in one, relative to the largest seam |C - D|
TOL = 1e-3
#: frames solved together by :func:`poisson_blend_frames`; one is fastest on a 2-core machine (a frame's
#: working set, ~30 MB at 768x512, stays in the cache; 4 frames together cost ~1.1x per frame)
BATCH = 1

_MAX_ITERATIONS = 40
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
    weight of 2 H / (H + 1) per face of H fine edges, 2 / (H + 1) per edge; twice that (a stiffer seam on
    the coarse grids, which damps the coarse-grid correction next to it) measured the fastest plain cycles
    on character masks (contraction ~0.25 per cycle vs ~0.7); inside conjugate gradients either value
    takes 6-8 iterations.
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
        edges = ((self.E[:, 0, :, :-1], idx[:, :-1], idx[:, 1:]), (self.S[:, 0, :-1, :], idx[:-1, :], idx[1:, :]))
        for Wt, p, q in edges:
            A[:, p.ravel(), q.ravel()] = -Wt.reshape(F, -1)
            A[:, q.ravel(), p.ravel()] = -Wt.reshape(F, -1)
        self.dense_pinv = np.linalg.pinv(A).astype(np.float32)

    def neighbours(self, k: int, x: np.ndarray | None = None) -> np.ndarray:
        """sum_q w_pq x_q on sub-lattice k = 2a + c (into self.out; x, default self.x, is zero off the unknowns)."""
        a, c = divmod(k, 2)
        h, v = 2 * a + 1 - c, 2 * (1 - a) + c  # the horizontal and vertical partner sub-lattices
        x = self.x if x is None else x
        out, tmp = self.out, self.tmp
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

    def smooth(self, sweeps: int, colours, zero: bool = False) -> None:
        """Red-black Gauss-Seidel: x_k = (b_k + sum_q w_pq x_q) / d_k, one sub-lattice at a time.
        zero: start from x = 0 (the first colour reads no neighbours; x's old values are never read)."""
        for sweep in range(sweeps):
            for i, colour in enumerate(colours):
                for k in colour:
                    if zero and sweep == 0 and i == 0:
                        np.multiply(self.b[k], self.dinvq[k], out=self.x[k])
                        continue
                    out = self.neighbours(k)
                    out += self.b[k]
                    np.multiply(out, self.dinvq[k], out=self.x[k])

    def residual(self, ks=range(4)) -> np.ndarray:
        """r = b - A x on the unknowns of sub-lattices ks (into self.r, (4, F, channels, h2, w2))."""
        for k in ks:
            out = self.neighbours(k)
            out += self.b[k]
            np.multiply(self.dq[k], self.x[k], out=self.tmp)
            out -= self.tmp
            np.multiply(out, self.uq[k], out=self.r[k])
        return self.r

    def apply(self, p: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out = A p for p (4, F, channels, h2, w2) zero off the unknowns."""
        for k in range(4):
            nb = self.neighbours(k, p)
            np.multiply(self.dq[k], p[k], out=out[k])
            out[k] -= nb
            out[k] *= self.uq[k]
        return out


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


def _axis_weights(y: np.ndarray, axis: int, towards: int, transpose: bool) -> np.ndarray:
    """The 1-D cell-centred interpolation y_i = 3/4 x_i + 1/4 x_(i + towards) (index clamped at the ends,
    i.e. Neumann) along ``axis`` (-2 or -1), or its transpose; towards = -1 or +1."""
    out = 0.75 * y
    n = y.shape[axis]
    src = [slice(None)] * y.ndim
    dst = [slice(None)] * y.ndim
    end = [slice(None)] * y.ndim
    if (towards == -1) != transpose:  # out_i += 1/4 y_(i-1)
        dst[axis], src[axis] = slice(1, n), slice(0, n - 1)
    else:  # out_i += 1/4 y_(i+1)
        dst[axis], src[axis] = slice(0, n - 1), slice(1, n)
    end[axis] = slice(0, 1) if towards == -1 else slice(n - 1, n)  # the clamped index, itself its transpose
    out[tuple(dst)] += 0.25 * y[tuple(src)]
    out[tuple(end)] += 0.25 * y[tuple(end)]
    return out


def _prolong(L: _Level, xc: np.ndarray) -> None:
    """L.x += P xc: bilinear cell-centred interpolation of the coarse grid xc (F, Ch, h2, w2), fine pixel
    (2i + a, 2j + c) taking 3/4, 1/4 per axis from coarse (i, j) and its neighbour towards the pixel,
    masked to the fine unknowns."""
    for a in (0, 1):
        rows = _axis_weights(xc, -2, 2 * a - 1, False)
        for c in (0, 1):
            e = _axis_weights(rows, -1, 2 * c - 1, False)
            e *= L.uq[2 * a + c]
            L.x[2 * a + c] += e


def _restrict(L: _Level, ks=range(4)) -> np.ndarray:
    """P^T r for the fine residual r = L.r (masked) on sub-lattices ks: (F, Ch, h2, w2) on the coarse grid."""
    rc = 0.0
    for k in ks:
        a, c = divmod(k, 2)
        rc = rc + _axis_weights(_axis_weights(L.r[k], -1, 2 * c - 1, True), -2, 2 * a - 1, True)
    return rc


def _vcycle(levels: list[_Level], n: int = 0) -> None:
    """L.x = V-cycle applied to L.b from x = 0 (symmetric: R = P^T, post-smoother = the pre-smoother's adjoint)."""
    L = levels[n]
    if L.dense_pinv is not None:
        b = _merge(L.b)[..., : L.real[0], : L.real[1]]
        F, Ch, h, w = b.shape
        x = (L.dense_pinv @ b.reshape(F, Ch, h * w).transpose(0, 2, 1)).transpose(0, 2, 1).reshape(b.shape)
        L.x[...] = _split(x)
        return
    L.smooth(_NU, (_RED, _BLACK), zero=True)
    L.residual(_RED)  # the black residual is zero: the last half-sweep just solved those equations
    Lc = levels[n + 1]
    Lc.b[...] = _split(_restrict(L, _RED))
    _vcycle(levels, n + 1)
    _prolong(L, _merge(Lc.x)[..., : Lc.real[0], : Lc.real[1]])
    L.smooth(_NU, (_BLACK, _RED))


def _solve_correction(g: np.ndarray, regenerate: np.ndarray, screen: float, tol: float) -> np.ndarray:
    """delta on the regenerate cells for seam values g = C - D.

    g: (F, Ch, H, W) float; regenerate: (F, H, W) bool. Returns (F, Ch, H, W) float32, zero off O.
    """
    F, Ch, H, W = g.shape
    O = regenerate[:, None]
    gK = np.where(O, np.float32(0.0), g.astype(np.float32, copy=False))  # Dirichlet values on K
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
    # preconditioned conjugate gradients (one V-cycle per iteration), per frame and channel
    x = np.zeros_like(fine.x)
    r = fine.b = _split(b)  # the V-cycle reads its right-hand side from fine.b
    p, q = np.zeros_like(r), np.empty_like(r)
    rz_old = None
    n = r[0, 0, 0].size

    def dot(u, v):  # per frame and channel: (1, F, Ch, 1, 1)
        return np.vecdot(u.reshape(4, F, Ch, n), v.reshape(4, F, Ch, n)).sum(0)[None, :, :, None, None]

    ratio = lambda u, v: np.divide(u, v, out=np.zeros_like(u), where=v > 0)  # noqa: E731
    for _ in range(_MAX_ITERATIONS):
        _vcycle(levels)  # z = V r (in fine.x)
        rz = dot(r, fine.x)
        if rz_old is not None:
            p *= ratio(rz, rz_old)
        p += fine.x
        rz_old = rz
        fine.apply(p, q)
        alpha = ratio(rz, dot(p, q))
        np.multiply(p, alpha, out=fine.r)  # the step
        x += fine.r
        q *= alpha
        r -= q
        change = float(np.abs(fine.r, out=fine.r).max())
        if change <= tol * scale:
            break
    else:
        warnings.warn(f"poisson_blend: {_MAX_ITERATIONS} iterations left a change of {change:.3g} "
                      f"(> tol {tol:g} x seam value {scale:.3g}); the blend may be inexact", RuntimeWarning)
    return _merge(x)[..., :H, :W]


def _check(C: np.ndarray, D: np.ndarray, O: np.ndarray, screen: float, tol: float, batch: int) -> None:
    if C.shape != D.shape or C.shape[:-1] != O.shape:
        raise ValueError(f"shapes differ: coarse {C.shape}, estimate {D.shape}, mask {O.shape}")
    if not screen >= 0.0:
        raise ValueError(f"screen must be >= 0, got {screen}")
    if not tol > 0.0:
        raise ValueError(f"tol must be > 0, got {tol}")
    if batch < 1:
        raise ValueError(f"batch must be >= 1 frame, got {batch}")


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
    _check(C, D, O, screen, tol, batch)
    out = C.copy()
    for i in range(0, len(C), batch):
        sl = slice(i, i + batch)
        if not O[sl].any():
            continue
        g = np.ascontiguousarray((C[sl] - D[sl]).transpose(0, 3, 1, 2), dtype=np.float32)  # (F, Ch, H, W)
        delta = _solve_correction(g, O[sl], screen, tol).transpose(0, 2, 3, 1)
        np.copyto(out[sl], D[sl] + delta, where=O[sl][..., None])
    return out


#: Poisson blending modes of SDI at tau_1: our keep-the-coarse-render solve, or the released cv2.seamlessClone
POISSON_MODES = ("keep-coarse", "seamless-clone")


def seamless_clone_frames(coarse: np.ndarray, estimate: np.ndarray, regenerate: np.ndarray) -> np.ndarray:
    """The released code's Poisson step, frame by frame: ``cv2.seamlessClone(src=C, dst=D, mask=1-M,
    center, NORMAL_CLONE)`` — the coarse render C is cloned *into* the decoded estimate D over the keep
    region K = {M == 0}: K gets C's gradients on D's boundary values (so it is not exactly C), the
    regenerate region stays D.

    coarse, estimate: (F, H, W, 3) float in [0, 1]; regenerate: (F, H, W) bool (M == 1).
    Returns (F, H, W, 3) float64 in [0, 1]. As released: both images go to uint8 by truncation
    (``(x * 255).astype(uint8)``), ``center`` is the centre of the keep mask's bounding box (which places
    the clone exactly where it was), the result is divided by 255. A frame whose keep mask cv2 cannot use
    (empty, or too small: the released code stops with an OpenCV error there) gets the hard composite
    ``(1 - M) C + M D`` instead.
    """
    import cv2

    C = np.asarray(coarse, dtype=np.float64)
    D = np.asarray(estimate, dtype=np.float64)
    O = np.asarray(regenerate, dtype=bool)
    if C.shape != D.shape or C.ndim != 4 or C.shape[-1] != 3 or O.shape != C.shape[:3]:
        raise ValueError(f"seamless_clone_frames: coarse {C.shape}, estimate {D.shape}, regenerate {O.shape}; "
                         "expected (F, H, W, 3), (F, H, W, 3), (F, H, W)")
    src = (np.clip(C, 0.0, 1.0) * 255).astype(np.uint8)
    dst = (np.clip(D, 0.0, 1.0) * 255).astype(np.uint8)
    keep = np.where(O, 0, 255).astype(np.uint8)
    out = np.empty_like(C)
    for f in range(len(C)):
        x, y, w, h = cv2.boundingRect(keep[f])
        try:
            if w == 0 or h == 0:
                raise cv2.error("empty keep mask")
            out[f] = cv2.seamlessClone(src[f], dst[f], keep[f], (x + w // 2, y + h // 2), cv2.NORMAL_CLONE) / 255.0
        except cv2.error:
            out[f] = np.where(O[f][..., None], D[f], C[f])
    return out
