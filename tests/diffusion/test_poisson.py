"""Poisson blending: the keep region is reproduced exactly; the seam is continuous; D's gradients kept."""

from __future__ import annotations

import numpy as np

from rig2wave.diffusion.poisson import poisson_blend, poisson_blend_frames


def _setup(rng, h=24, w=20):
    C = rng.random((h, w, 3))
    D = rng.random((h, w, 3))
    M = np.zeros((h, w), bool)
    M[5:15, 4:12] = True
    M[18:, 15:] = True  # touches the image border
    return C, D, M


def test_keep_region_exact(rng):
    C, D, M = _setup(rng)
    out = poisson_blend(C, D, M)
    assert np.array_equal(out[~M], C[~M])  # bit for bit
    assert not np.allclose(out[M], C[M])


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
    out = poisson_blend(C, D, M, screen=0.0)
    lap = lambda a: 4 * a[1:-1, 1:-1] - a[:-2, 1:-1] - a[2:, 1:-1] - a[1:-1, :-2] - a[1:-1, 2:]  # noqa: E731
    inner = M[1:-1, 1:-1]
    assert np.allclose(lap(out)[inner], lap(D)[inner], atol=1e-9)


def test_frames(rng):
    C, D, M = _setup(rng)
    out = poisson_blend_frames(np.stack([C, D]), np.stack([D, C]), np.stack([M, ~M]))
    assert out.shape == (2,) + C.shape
    assert np.array_equal(out[0][~M], C[~M]) and np.array_equal(out[1][M], D[M])
