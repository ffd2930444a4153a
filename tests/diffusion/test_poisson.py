"""Poisson blending: the keep region is reproduced exactly; the seam is continuous; D's gradients kept.

The multigrid solver is checked against ``_reference_blend``, a slow exact sparse LU solve of the same
screened Poisson system (the module's equation), on masks with thin parts, holes and image-border contact.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rig2wave.diffusion.poisson import SCREEN, poisson_blend, poisson_blend_frames

#: agreement of the multigrid solver with the exact solve, in image units ([0, 1]; 1e-3 = 0.26 grey levels)
ATOL = 1e-3


def _reference_blend(C: np.ndarray, D: np.ndarray, O: np.ndarray, screen: float = SCREEN) -> np.ndarray:
    """Exact solve: (deg_p + screen) f_p - sum_{q in N(p) & O} f_q = sum_q (D_p - D_q) + screen D_p
    + sum_{q in N(p) & K} C_q for p in O; f = C on K. (H, W, Ch) float64."""
    H, W = O.shape
    out = C.astype(np.float64).copy()
    n = int(O.sum())
    index = np.full((H, W), -1)
    index[O] = np.arange(n)
    ys, xs = np.nonzero(O)
    rows, cols, vals = [np.arange(n)], [np.arange(n)], []
    degree = np.zeros(n)
    rhs = screen * D[ys, xs]
    for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        qy, qx = ys + dy, xs + dx
        inside = (qy >= 0) & (qy < H) & (qx >= 0) & (qx < W)
        p, qy, qx = np.nonzero(inside)[0], qy[inside], qx[inside]
        degree[p] += 1.0
        rhs[p] += D[ys[p], xs[p]] - D[qy, qx]
        q = index[qy, qx]
        rows.append(p[q >= 0])
        cols.append(q[q >= 0])
        rhs[p[q < 0]] += C[qy[q < 0], qx[q < 0]]
    vals = [degree + screen] + [np.full(len(r), -1.0) for r in rows[1:]]
    A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    out[ys, xs] = spla.splu(A).solve(rhs)
    return out


def _lap(a):
    return 4 * a[1:-1, 1:-1] - a[:-2, 1:-1] - a[2:, 1:-1] - a[1:-1, :-2] - a[1:-1, 2:]


def _setup(rng, h=24, w=20):
    C = rng.random((h, w, 3))
    D = rng.random((h, w, 3))
    M = np.zeros((h, w), bool)
    M[5:15, 4:12] = True
    M[18:, 15:] = True  # touches the image border
    return C, D, M


def _character(rng, h=70, w=53):
    """Keep region = a 'body' (blob + thin limbs + a hole); everything else (background) regenerates."""
    yy, xx = np.mgrid[0:h, 0:w]
    body = ((yy - 0.45 * h) / (0.3 * h)) ** 2 + ((xx - 0.5 * w) / (0.22 * w)) ** 2 < 1
    body |= (np.abs(xx - 0.25 * w) < 1) & (yy > 0.5 * h)  # one-pixel-wide limb
    body |= (np.abs(yy - 0.2 * h) < 2) & (xx > 0.1 * w)
    body &= ~(((yy - 0.45 * h) ** 2 + (xx - 0.5 * w) ** 2) < 16)  # a hole that regenerates
    C = rng.random((h, w, 3)) * 0.3 + 0.5 * body[..., None]
    D = np.clip(C + 0.2 * np.sin(yy / 5.0)[..., None] + 0.05 * rng.standard_normal((h, w, 3)), 0, 1)
    return C, D, ~body


def _block(rng, h=128, w=64):
    """The refine tests' mask: a keep block standing on the bottom border under a large background (plain
    V-cycles contract by only ~0.9 per cycle here; the conjugate-gradient wrapper needs ~6 iterations)."""
    M = np.ones((h, w), bool)
    M[h // 3:, w // 4 + 1: 3 * w // 4] = False  # odd-aligned: coarse cells straddle the seam
    yy, xx = np.mgrid[0:h, 0:w] / h
    C = rng.random((h, w, 3))
    D = 0.4 + 0.1 * np.stack([np.sin(3 * yy), np.cos(5 * xx), yy * xx], -1)
    return C, D, M


def test_keep_region_exact(rng):
    C, D, M = _setup(rng)
    out = poisson_blend(C, D, M)
    assert np.array_equal(out[~M], C[~M])  # bit for bit
    assert not np.allclose(out[M], C[M])


def test_matches_exact_solve(rng):
    for C, D, M in (_setup(rng), _character(rng), _character(rng, 41, 64), _block(rng)):
        ref = _reference_blend(C, D, M)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # converged within the cycle limit
            out = poisson_blend(C, D, M)
        assert np.array_equal(out[~M], C[~M])
        assert np.abs(out - ref).max() < ATOL
        # a looser tolerance is not met for free: the seam correction is far from zero
        assert np.abs(D - ref)[M].max() > 100 * ATOL


def test_tolerance_controls_accuracy(rng):
    C, D, M = _character(rng)
    ref = _reference_blend(C, D, M)
    err = [np.abs(poisson_blend(C, D, M, tol=tol) - ref).max() for tol in (1e-1, 1e-5)]
    assert err[1] < err[0] and err[1] < 1e-4


def test_empty_and_full_masks(rng):
    C, D, _ = _setup(rng)
    assert np.array_equal(poisson_blend(C, D, np.zeros(C.shape[:2], bool)), C)
    # no keep pixel at all: the screened problem gives the estimate itself
    assert np.allclose(poisson_blend(C, D, np.ones(C.shape[:2], bool)), D, atol=1e-8)


def test_constant_offset_is_removed_at_the_seam():
    """D = C + 0.3 inside a hole: D's gradients equal C's, so the blend restores C exactly (up to screening)."""
    yy, xx = np.mgrid[0:16, 0:16]
    C = np.stack([yy / 15.0, xx / 15.0, (yy + xx) / 30.0], -1)
    D = C + 0.3
    M = np.zeros((16, 16), bool)
    M[4:11, 5:12] = True
    out = poisson_blend(C, D, M)
    assert np.abs(out - C).max() < 1e-3
    # naive pasting would leave the 0.3 step at the seam
    naive = np.where(M[..., None], D, C)
    assert np.abs(naive - C).max() > 0.29


def test_gradients_of_estimate_inside():
    """A gradient-rich estimate keeps its interior Laplacian (the Poisson equation holds)."""
    rng = np.random.default_rng(3)
    C = np.zeros((20, 20, 1))
    D = rng.random((20, 20, 1))
    M = np.zeros((20, 20), bool)
    M[3:17, 3:17] = True
    inner = M[1:-1, 1:-1]
    ref = _reference_blend(C, D, M, screen=0.0)
    assert np.allclose(_lap(ref)[inner], _lap(D)[inner], atol=1e-9)
    out = poisson_blend(C, D, M, screen=0.0)
    assert np.abs(_lap(out) - _lap(D))[inner].max() < 4 * ATOL


def test_frames_batched_like_single(rng):
    """Frames with different masks (and odd sizes) solved together equal the one-frame solves."""
    frames = [_character(rng, 33, 27), _setup(rng, 33, 27), _character(rng, 33, 27)]
    C, D, M = (np.stack(a) for a in zip(*frames))
    M[1] = ~M[1]
    out = poisson_blend_frames(C, D, M, batch=2)
    assert out.shape == C.shape and out.dtype == np.float64
    for f in range(3):
        assert np.array_equal(out[f][~M[f]], C[f][~M[f]])
        assert np.abs(out[f] - _reference_blend(C[f], D[f], M[f])).max() < ATOL


def test_bad_input(rng):
    C, D, M = _setup(rng)
    with pytest.raises(ValueError, match="shapes differ"):
        poisson_blend(C, D[:-1], M)
    with pytest.raises(ValueError, match="screen"):
        poisson_blend(C, D, M, screen=-1.0)
    with pytest.raises(ValueError, match="tol"):
        poisson_blend(C, D, M, tol=0.0)


def test_restriction_is_the_prolongations_transpose(rng):
    """R = P^T and a symmetric V-cycle: what makes the conjugate-gradient wrapper valid."""
    from rig2wave.diffusion.poisson import _hierarchy, _merge, _prolong, _restrict, _split, _vcycle

    M = _character(rng, 37, 30)[2]
    levels = _hierarchy(M[None], SCREEN, 2)
    L = levels[0]
    xc = rng.standard_normal((1, 2) + L.x.shape[-2:]).astype(np.float32)
    y = rng.standard_normal(L.x.shape).astype(np.float32) * L.uq
    L.x[...] = 0.0
    _prolong(L, xc)
    L.r[...] = y
    assert np.isclose(np.vdot(L.x, y), np.vdot(xc, _restrict(L)), rtol=1e-5)

    def V(b):
        L.b[...] = _split(b)
        _vcycle(levels)
        return _merge(L.x)[..., :37, :30].copy()

    u, v = (rng.standard_normal((1, 2, 37, 30)) * M for _ in range(2))
    assert np.isclose(np.vdot(V(u), v), np.vdot(u, V(v)), rtol=1e-4)
    assert np.vdot(V(u), u) > 0


def test_seamless_clone_is_the_released_direction():
    """cv2.seamlessClone(src=C, dst=D, mask=1-M): the keep region takes C's *gradients* on D's boundary
    values, the rest stays D. With a flat C and a flat D the keep region therefore becomes D's colour
    (our keep-coarse solve would keep C exactly)."""
    from rig2wave.diffusion.poisson import seamless_clone_frames

    H = W = 48
    C = np.zeros((1, H, W, 3))
    C[..., 0] = 0.8  # flat red-ish coarse render
    D = np.full((1, H, W, 3), 0.3)  # flat grey estimate
    regen = np.ones((1, H, W), bool)
    regen[0, 12:36, 10:30] = False  # keep block (the rigid body)
    out = seamless_clone_frames(C, D, regen)
    d8 = np.floor(0.3 * 255) / 255
    assert np.allclose(out[0][regen[0]], d8, atol=1.5 / 255)  # regenerate region: D (uint8-truncated)
    assert np.abs(out[0][~regen[0]] - d8).max() <= 2 / 255  # keep region: C's (zero) gradients on D's values
    assert np.abs(out[0][~regen[0]] - C[0][~regen[0]]).max() > 0.4  # not C: the released direction
    # a textured C: its gradients are carried over inside the keep region
    yy, xx = np.mgrid[0:H, 0:W]
    C2 = np.repeat(((xx % 6) / 10.0)[None, ..., None], 3, axis=3)
    out2 = seamless_clone_frames(C2, D, regen)
    inner = (slice(14, 34), slice(12, 28))
    g_out = np.diff(out2[0][inner][..., 0], axis=1).ravel()
    g_c = np.diff(C2[0][inner][..., 0], axis=1).ravel()
    assert np.corrcoef(g_out, g_c)[0, 1] > 0.9  # C's texture (cv2's solve attenuates its amplitude)


def test_seamless_clone_degenerate_keep_masks_fall_back_to_the_hard_composite():
    from rig2wave.diffusion.poisson import seamless_clone_frames

    rng = np.random.default_rng(0)
    C, D = rng.random((2, 1, 16, 16, 3))
    everything = np.ones((1, 16, 16), bool)  # nothing to keep (cv2 refuses an empty mask)
    assert np.array_equal(seamless_clone_frames(C, D, everything), D)
    one = everything.copy()
    one[0, 8, 8] = False  # a single keep pixel (cv2 stops with an error there)
    out = seamless_clone_frames(C, D, one)
    assert np.array_equal(out[0, 8, 8], C[0, 8, 8]) and np.array_equal(out[one], D[one])
    with pytest.raises(ValueError):
        seamless_clone_frames(C, D[..., :2], everything)
