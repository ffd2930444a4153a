"""The cloth lattice (rig2wave.dynamics.lattice): node sampling, cells, edges, interpolation and the joint
stretch + collision solve, on tiny grids with exact answers."""

import numpy as np

from rig2wave.dynamics.chains import point_segment_distance
from rig2wave.dynamics.colliders import push_out_frames
from rig2wave.dynamics.lattice import (Lattice, build_lattice, cells, interpolation, lattice_edges, node_rotations,
                                       frame_stretch, sample_nodes, solve, strain_limit,
                                       strain_limit_dense)


def grid(n=10, h=0.01):
    """An n x n grid of points h apart in the z = 0 plane and its edges (right, down)."""
    ij = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    P = np.concatenate([ij * h, np.zeros((len(ij), 1))], 1)
    idx = np.arange(n * n).reshape(n, n)
    e = np.concatenate([np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1), np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1)])
    return P, e


def test_nodes_are_apart_and_cover_every_point_deterministically():
    P, _ = grid()
    node = sample_nodes(P, 0.025)
    d = np.linalg.norm(P[node][:, None] - P[node][None], axis=-1)
    assert d[~np.eye(len(node), dtype=bool)].min() >= 0.025  # at least h apart
    assert np.linalg.norm(P[:, None] - P[node][None], axis=-1).min(1).max() < 0.025  # every point within h
    np.testing.assert_array_equal(sample_nodes(P, 0.025), node)
    assert sample_nodes(P[:1], 0.1).tolist() == [0]


def test_cells_follow_the_mesh_and_edges_join_touching_cells():
    P, e = grid(4)  # 4 x 4, nodes at two opposite corners
    node = np.array([0, 15])
    owner = cells(P, e, node)
    assert owner[0] == 0 and owner[15] == 1 and owner[1] == 0 and owner[14] == 1
    assert (owner == 0).sum() + (owner == 1).sum() == 16
    np.testing.assert_array_equal(lattice_edges(e, owner, 2), [[0, 1]])
    # three cells in a row: 0-1 and 1-2 touch, 0-2 are two steps apart
    owner3 = np.array([0, 0, 1, 1, 1, 2])
    e3 = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])
    np.testing.assert_array_equal(lattice_edges(e3, owner3, 3), [[0, 1], [0, 2], [1, 2]])


def test_interpolation_is_a_partition_of_unity_that_fades_at_the_border():
    P, e = grid()
    node = sample_nodes(P, 0.025)
    owner = cells(P, e, node)
    W = interpolation(P, node, owner, np.zeros((0, 3)), 0.05)
    np.testing.assert_allclose(np.asarray(W.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-12)  # constants kept
    D = np.array([0.0, 0.0, 0.01])
    np.testing.assert_allclose(W @ np.tile(D, (len(node), 1)), np.tile(D, (len(P), 1)), atol=1e-15)
    outside = P[:10] - [0.01, 0.0, 0.0]  # body vertices beyond one border: they count as 0
    Wo = interpolation(P, node, owner, outside, 0.05)
    s = np.asarray(Wo.sum(axis=1)).ravel()
    assert s[:10].max() < 0.9  # the border row fades
    np.testing.assert_allclose(s[-10:], 1.0, rtol=0, atol=1e-12)  # the far row (beyond the kernel) does not


def test_solve_clears_the_capsule_and_keeps_the_sheet_within_its_stretch():
    P, e = grid(12)
    lat = build_lattice(P, e, np.zeros((0, 3)), 0.02, 0.04)
    Pn = P[lat.node][None]  # one frame, the sheet flat at z = 0
    A = np.array([[[0.02, 0.065, -0.005]]])  # a capsule along x under the sheet's middle, 5 mm below,
    B = np.array([[[0.09, 0.065, -0.005]]])  # radius 2.5 cm: 2 cm deep into the sheet
    radius = np.full((lat.num_nodes, 1), 0.025)
    out = solve(Pn, lat, A, B, radius, 1.4, 6, 6, 1.5)
    d, _ = point_segment_distance(out[0], A[0, 0], B[0, 0])
    assert d.min() >= 0.025 - 1e-12  # the push is projected last
    L = np.linalg.norm(out[0][lat.edges[:, 0]] - out[0][lat.edges[:, 1]], axis=1)
    assert (L / lat.rest).max() < 1.5  # 1.4 up to what the last push re-stretched: a bulge, not a tear
    pushed = push_out_frames(Pn, A, B, radius)  # the push alone tears the sheet more
    Lp = np.linalg.norm(pushed[0][lat.edges[:, 0]] - pushed[0][lat.edges[:, 1]], axis=1)
    assert out[0, :, 2].max() > 0.015 and (Lp / lat.rest).max() > (L / lat.rest).max() + 0.1
    no_cap = solve(Pn, lat, A[:, :0], B[:, :0], radius[:, :0], 1.4, 2, 2, 1.5)
    np.testing.assert_array_equal(no_cap, Pn)  # nothing to do: unchanged


def test_lattice_dataclass_counts_nodes():
    assert Lattice(np.arange(3), None, np.zeros((0, 2), np.int64), np.zeros(0)).num_nodes == 3


def test_node_rotations_recover_a_rigid_motion_and_its_handedness():
    P, e = grid(8)
    P = P + np.array([0.0, 0.0, 0.002]) * (np.arange(len(P)) % 3)[:, None]  # not quite flat
    lat = build_lattice(P, e, np.zeros((0, 3)), 0.02, 0.04)
    n0 = P[lat.node]
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    p = np.stack([n0, n0 @ R.T + [0.3, -0.1, 2.0]])  # rest, then rotated and moved
    got = node_rotations(p, lat, n0)
    np.testing.assert_allclose(got[0], np.broadcast_to(np.eye(3), got[0].shape), atol=1e-9)
    np.testing.assert_allclose(got[1], np.broadcast_to(R, got[1].shape), atol=1e-9)
    mirrored = node_rotations(n0[None] * [1, 1, -1], lat, n0)  # a reflection: still a rotation, det +1
    np.testing.assert_allclose(np.linalg.det(mirrored), 1.0, atol=1e-9)


def test_solve_gives_the_frames_still_stretched_more_rounds_and_leaves_the_others():
    P, e = grid(12)
    lat = build_lattice(P, e, np.zeros((0, 3)), 0.02, 0.04)
    n0 = P[lat.node]
    far = n0 * [6.0, 1.0, 1.0]  # frame 1 stretched 6 x along x: two rounds of two sweeps do not undo it
    p = np.stack([n0, far])
    none = np.zeros((2, 0, 3))
    short = solve(p, lat, none, none, np.zeros((lat.num_nodes, 0)), 1.4, 2, 2, 1.5)
    assert (frame_stretch(short, lat.edges, lat.rest) > 1.05 * 1.4).tolist() == [False, True]
    more = solve(p, lat, none, none, np.zeros((lat.num_nodes, 0)), 1.4, 2, 2, 1.5, more=60)
    assert (frame_stretch(more, lat.edges, lat.rest) <= 1.05 * 1.4).all()
    np.testing.assert_array_equal(more[0], short[0])  # the frame within its stretch is left as it was
    alone = solve(p[1:], lat, none, none, np.zeros((lat.num_nodes, 0)), 1.4, 2, 2, 1.5, more=60)
    np.testing.assert_array_equal(alone[0], more[1])  # frames are independent


def test_the_dense_strain_limit_is_the_sparse_iteration():
    P, e = grid(6)
    rng = np.random.default_rng(0)
    y = P[None] + rng.normal(0.0, 0.01, (3, len(P), 3))  # three frames, many edges stretched past 1.2
    rest = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1)
    for it in (1, 5):
        np.testing.assert_allclose(strain_limit_dense(y, e, rest, 1.2, it, 1.5), strain_limit(y, e, rest, 1.2, it, 1.5),
                                   rtol=0, atol=1e-12)
