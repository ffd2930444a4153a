"""lattice.strain_limit (cloth strain limiting) works on the violated edges only: the same result, bit for bit, as
the dense Jacobi iteration over every edge and frame (the reference below)."""

import numpy as np
import pytest
import scipy.sparse as sp

from rig2wave.dynamics.lattice import strain_limit


def dense_limit(edges, rest, y, stretch, iterations, relax):
    """Every edge of every frame, each iteration: incidence products (the first implementation)."""
    a, b = edges[:, 0], edges[:, 1]
    F, m, _ = y.shape
    E = len(a)
    inc = sp.csr_matrix((np.concatenate([np.ones(E), -np.ones(E)]), (np.concatenate([b, a]), np.tile(np.arange(E), 2))),
                        shape=(m, E))
    ends = abs(inc)
    Y = np.ascontiguousarray(y.transpose(1, 0, 2)).reshape(m, F * 3).copy()
    cap = stretch * rest[:, None]
    for _ in range(iterations):
        v = (Y[a] - Y[b]).reshape(E, F, 3)
        L = np.linalg.norm(v, axis=-1)
        over = L > cap
        if not over.any():
            break
        k = np.where(over, 0.5 * (L - cap) / np.maximum(L, 1e-12), 0.0)[..., None] * v
        cnt = ends @ over.astype(np.float64)
        Y += ((inc @ k.reshape(E, F * 3)).reshape(m, F, 3) * (relax / np.maximum(cnt, 1.0))[..., None]).reshape(m, F * 3)
    return Y.reshape(m, F, 3).transpose(1, 0, 2)


def grid(n=12):
    """An n x n grid of vertices 1 cm apart, its edges and diagonals, their rest lengths."""
    ij = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    P = np.concatenate([ij * 0.01, np.zeros((len(ij), 1))], 1)
    idx = np.arange(n * n).reshape(n, n)
    e = np.concatenate([np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1), np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
                        np.stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()], 1)])
    return P, e, np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1)


@pytest.mark.parametrize("seed,iterations", [(0, 40), (1, 10), (2, 3)])
def test_limit_equals_dense_iteration(seed, iterations):
    P, e, rest = grid()
    rng = np.random.default_rng(seed)
    F = 7
    y = P[None] + rng.normal(0.0, 0.004, (F, len(P), 3))
    y[2] = P  # a frame without any violation
    y[4, :30] += 0.05  # a torn patch
    ref = dense_limit(e, rest, y, 1.5, iterations, 1.8)
    got = strain_limit(y, e, rest, 1.5, iterations, 1.8)
    assert np.abs(ref - y).max() > 0.005  # the limit really moves vertices
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(got[2], P)
    assert not np.shares_memory(got, y)
