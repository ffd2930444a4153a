"""A cloth sheet's coarse lattice: the cloth is solved on a few hundred nodes, its vertices follow.

The cloth regions of a character have thousands of vertices (a dress: 3-6k at 1.35 cm edges) and a clip
hundreds of frames, so constraints iterated on every vertex of every frame cost tens of CPU-seconds. The
cloth's motion is smooth at the scale of a few centimetres (it is driven by a dozen chains and diffused
over the sheet), so it is solved on a lattice instead:

- nodes: sheet vertices at least ``h`` apart with every sheet vertex within ``h`` of one (a greedy
  Poisson-disk sample in a fixed order, so the lattice is deterministic);
- cells: each sheet vertex belongs to its nearest node along the mesh (geodesic Voronoi cells);
- edges: node pairs whose cells touch (a mesh edge crosses between them), and the pairs two such steps
  apart (they bound shear and keep a fold from collapsing through a node), with their rest lengths;
- interpolation: a vertex's displacement is the kernel-weighted mean of its nearby nodes' displacements,
  each node standing for the cells' vertices, the body vertices off the sheet counting as zero (so the
  sheet's border stays put, as the fine smoothing of the sheet did):

      d_v = sum_n k(|v - n|) c_n D_n / (sum_n k(|v - n|) c_n + sum_{u off the sheet} k(|v - u|)),
      k(r) = (1 - r^2 / R^2)^2 for r < R,                                                  (interpolation)

  c_n the number of vertices in node n's cell.

On the lattice, stretch and collision are one loop (position-based, Mueller et al. 2007): a few strain-
limiting sweeps (Provot 1995: every edge longer than ``stretch`` x its rest length pulled back, both ends
halfway, Jacobi-averaged), then every node pushed out of the body capsules, repeated, so the collision is
projected last and the strain limit never pulls cloth back into a leg without the next push seeing it.
The frames still stretched after that get more rounds, alone. The sheet's vertices then follow the nodes as an
embedded deformation (each node's rotation from rest, ``node_rotations``, carries its nearby vertices; the
interpolation weights above blend them, the missing weight near the border going to the skinned vertex).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Lattice:
    """node: (N,) indices of the node vertices into the sheet's vertices; interp: (m, N) sparse csr,
    the interpolation matrix (rows sum to at most 1; less near the sheet's border); edges: (E, 2) node
    pairs; rest: (E,) their rest lengths in metres."""

    node: np.ndarray
    interp: "object"
    edges: np.ndarray
    rest: np.ndarray

    @property
    def num_nodes(self) -> int:
        return len(self.node)


def sample_nodes(P: np.ndarray, h: float) -> np.ndarray:
    """(N,) sorted indices of points P (m, 3) at least ``h`` apart, every point within ``h`` of one: greedy in
    the order of their grid cells of size h (then index), so the result depends on P and h only."""
    if len(P) == 0:
        return np.zeros(0, np.int64)
    cell = np.floor((P - P.min(0)) / h).astype(np.int64)
    order = np.lexsort((np.arange(len(P)), cell[:, 2], cell[:, 1], cell[:, 0]))
    grid: dict[tuple, list[int]] = {}
    h2 = h * h
    offsets = [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)]
    chosen = []
    for v in order.tolist():  # build time only: a few thousand points
        c = tuple(cell[v].tolist())
        p = P[v]
        near = False
        for o in offsets:
            for u in grid.get((c[0] + o[0], c[1] + o[1], c[2] + o[2]), ()):
                q = P[u] - p
                if q @ q < h2:
                    near = True
                    break
            if near:
                break
        if not near:
            grid.setdefault(c, []).append(v)
            chosen.append(v)
    return np.sort(np.array(chosen, np.int64))


def cells(P: np.ndarray, edges: np.ndarray, node: np.ndarray) -> np.ndarray:
    """(m,) the node (index into ``node``) nearest each point along the mesh edges (m points P (m, 3), edges
    (E, 2)); a point no edge path joins to a node takes the nearest node in space."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    m = len(P)
    L = np.linalg.norm(P[edges[:, 0]] - P[edges[:, 1]], axis=1) + 1e-9
    G = sp.coo_matrix((L, (edges[:, 0], edges[:, 1])), shape=(m, m)).tocsr()
    dist, _, source = dijkstra(G, directed=False, indices=node, min_only=True, return_predecessors=True)
    owner = np.full(m, -1, np.int64)
    ok = np.isfinite(dist) & (source >= 0)
    index_of = np.full(m, -1, np.int64)
    index_of[node] = np.arange(len(node))
    owner[ok] = index_of[source[ok]]
    if (~ok).any():
        owner[~ok] = cKDTree(P[node]).query(P[~ok])[1]
    return owner


def lattice_edges(edges: np.ndarray, owner: np.ndarray, num_nodes: int) -> np.ndarray:
    """(E, 2) sorted unique node pairs (a < b) whose cells touch across a mesh edge (edges (Em, 2), owner
    (m,)), and the pairs two such steps apart."""
    import scipy.sparse as sp

    a, b = owner[edges[:, 0]], owner[edges[:, 1]]
    cross = a != b
    one = np.unique(np.sort(np.stack([a[cross], b[cross]], 1), axis=1), axis=0)
    if len(one) == 0:
        return one.reshape(0, 2)
    N = num_nodes
    A = sp.coo_matrix((np.ones(2 * len(one)), (np.r_[one[:, 0], one[:, 1]], np.r_[one[:, 1], one[:, 0]])),
                      shape=(N, N)).tocsr()
    A2 = (A @ A).tocoo()
    two = np.stack([A2.row, A2.col], 1)
    two = two[two[:, 0] < two[:, 1]]
    return np.unique(np.concatenate([one, two]), axis=0)


def interpolation(P: np.ndarray, node: np.ndarray, owner: np.ndarray, outside: np.ndarray, radius: float):
    """(m, N) csr interpolation matrix of the module doc: sheet points P (m, 3), node (N,) indices into P,
    owner (m,) each point's node, outside (u, 3) the body's vertices off the sheet, kernel radius (m).
    Every point has its own node within ``radius`` when the nodes are closer than that."""
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    m, N = len(P), len(node)
    count = np.bincount(owner, minlength=N).astype(np.float64)
    D = cKDTree(P).sparse_distance_matrix(cKDTree(P[node]), radius, output_type="coo_matrix")
    k = (1.0 - (D.data / radius) ** 2) ** 2 * count[D.col]
    total = np.bincount(D.row, weights=k, minlength=m)
    if len(outside):
        O = cKDTree(P).sparse_distance_matrix(cKDTree(outside), radius, output_type="coo_matrix")
        total += np.bincount(O.row, weights=(1.0 - (O.data / radius) ** 2) ** 2, minlength=m)
    W = sp.coo_matrix((k / np.maximum(total[D.row], 1e-300), (D.row, D.col)), shape=(m, N)).tocsr()
    W.sum_duplicates()
    return W


def build_lattice(P: np.ndarray, edges: np.ndarray, outside: np.ndarray, spacing: float, radius: float) -> Lattice:
    """The Lattice of a sheet: P (m, 3) its rest vertices (metres), edges (E, 2) its mesh edges (local
    indices), outside (u, 3) the body's vertices off the sheet, node spacing and interpolation radius (m)."""
    node = sample_nodes(P, spacing)
    owner = cells(P, edges, node)
    e = lattice_edges(edges, owner, len(node))
    Pn = P[node]
    rest = np.linalg.norm(Pn[e[:, 0]] - Pn[e[:, 1]], axis=1) if len(e) else np.zeros(0)
    return Lattice(node, interpolation(P, node, owner, outside, radius), e, rest)


def strain_limit(y: np.ndarray, edges: np.ndarray, rest: np.ndarray, stretch: float, iterations: int,
                 relax: float = 1.0) -> np.ndarray:
    """Strain limiting (Provot 1995): y (F, m, 3) with every edge (E, 2) longer than ``stretch`` x its rest
    length (E,) pulled back, both ends halfway, Jacobi-averaged over a vertex's violated edges,
    ``iterations`` times, each step scaled by ``relax`` (over-relaxation). -> (F, m, 3), a new array.

    Sparse in the violations: each iteration works on the violated (edge, frame) pairs only and
    re-measures only the edges touching a moved vertex, summing a vertex's pulls in edge order as the
    dense incidence product would, so the result is that of the dense iteration, bit for bit."""
    F, m, _ = y.shape
    Y = y.transpose(1, 0, 2).copy()  # (m, F, 3)
    if len(edges) == 0 or F == 0:
        return Y.transpose(1, 0, 2)
    a, b = edges[:, 0], edges[:, 1]
    E = len(a)
    cap = stretch * rest  # (E,)
    ends = np.concatenate([a, b])
    by_vertex = np.argsort(ends, kind="stable") % E  # incident edges of vertex v: by_vertex[first[v]:first[v + 1]]
    first = np.searchsorted(np.sort(ends), np.arange(m + 1))
    v = Y[a] - Y[b]
    L = np.sqrt(np.add.reduce(v * v, -1)).ravel()  # (E F,) np.linalg.norm; pair (e, f) at e F + f
    over = L > np.repeat(cap, F)
    Yf = Y.reshape(m * F, 3)  # (vertex, frame) at vertex F + frame
    for _ in range(iterations):
        p = np.flatnonzero(over)
        if len(p) == 0:
            break
        e, f = p // F, p % F
        Lp = L[p]
        k = (0.5 * (Lp - cap[e]) / np.maximum(Lp, 1e-12))[:, None] * (Yf[a[e] * F + f] - Yf[b[e] * F + f])
        # +k at b, -k at a, summed per (vertex, frame) from 0 in edge order; divided by the count
        key = np.concatenate([b[e], a[e]]) * F + np.concatenate([f, f])
        order = np.argsort(key * E + np.concatenate([e, e]))  # by (vertex, frame), then edge
        key = key[order]
        pulls = np.concatenate([k, -k])[order]
        new = np.concatenate([[True], key[1:] != key[:-1]])  # key is sorted: groups are runs
        starts = np.flatnonzero(new)
        moved, group = key[starts], np.cumsum(new) - 1
        cnt = np.diff(np.append(starts, len(key)))
        # each group's pulls summed from 0 in order (bincount adds in input order, as add.at)
        pull = np.stack([np.bincount(group, weights=pulls[:, c], minlength=len(moved)) for c in range(3)], 1)
        Yf[moved] += pull * (relax / np.maximum(cnt.astype(np.float64), 1.0))[:, None]
        # the edges touching a moved vertex: new lengths
        mv, mf = moved // F, moved % F
        deg = first[mv + 1] - first[mv]
        pos = np.repeat(first[mv] - np.cumsum(deg) + deg, deg) + np.arange(int(deg.sum()))
        pk = np.sort(by_vertex[pos] * F + np.repeat(mf, deg))
        pk = pk[np.concatenate([[True], pk[1:] != pk[:-1]])]
        pe, pf = pk // F, pk % F
        w = Yf[a[pe] * F + pf] - Yf[b[pe] * F + pf]
        L[pk] = np.sqrt(np.add.reduce(w * w, -1))
        over[pk] = L[pk] > cap[pe]
    return Y.transpose(1, 0, 2)


def node_rotations(p: np.ndarray, lattice: Lattice, rest: np.ndarray) -> np.ndarray:
    """(F, N, 3, 3) each node's rotation from rest: the rotation R_n nearest (polar factor, det +1) the
    covariance sum_j (p_j - p_n)(r_j - r_n)^T over its lattice edges (Sorkine & Alexa 2007), nodes p (F, N, 3),
    rest (N, 3) their rest positions; the identity for a node without edges."""
    import scipy.sparse as sp

    F, N, _ = p.shape
    e = lattice.edges
    if len(e) == 0:
        return np.broadcast_to(np.eye(3), (F, N, 3, 3)).copy()
    dp = p[:, e[:, 1]] - p[:, e[:, 0]]  # (F, E, 3)
    dr = rest[e[:, 1]] - rest[e[:, 0]]  # (E, 3)
    outer = dp.transpose(1, 0, 2)[..., :, None] * dr[:, None, None, :]  # (E, F, 3, 3): both ends see it alike
    E = len(e)
    inc = sp.coo_matrix((np.ones(2 * E), (np.r_[e[:, 0], e[:, 1]], np.r_[np.arange(E), np.arange(E)])),
                        shape=(N, E)).tocsr()
    C = (inc @ outer.reshape(E, F * 9)).reshape(N, F, 3, 3).transpose(1, 0, 2, 3)
    U, _, Vt = np.linalg.svd(C)
    d = np.sign(np.linalg.det(U @ Vt))
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def frame_stretch(p: np.ndarray, edges: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(F,) the largest edge length / rest length of each frame of p (F, N, 3) (edges (E, 2), rest (E,)); 1 without edges."""
    if len(edges) == 0:
        return np.ones(len(p))
    v = p[:, edges[:, 0]] - p[:, edges[:, 1]]
    return np.sqrt((np.add.reduce(v * v, -1) / np.maximum(rest, 1e-12) ** 2).max(axis=1))


def strain_limit_dense(y: np.ndarray, edges: np.ndarray, rest: np.ndarray, stretch: float, iterations: int,
                       relax: float = 1.0) -> np.ndarray:
    """``strain_limit`` measuring every edge in every iteration (the pulls summed by an incidence product):
    cheaper than the sparse variant when most (edge, frame) pairs are violated, the same iteration up to the
    order of the sums. y (F, m, 3) -> (F, m, 3), a new array."""
    import scipy.sparse as sp

    F, m, _ = y.shape
    Y = np.ascontiguousarray(y.transpose(1, 0, 2)).reshape(m, F * 3).copy()
    if len(edges) == 0 or F == 0:
        return Y.reshape(m, F, 3).transpose(1, 0, 2)
    a, b = edges[:, 0], edges[:, 1]
    E = len(a)
    col = np.r_[np.arange(E), np.arange(E)]
    D = sp.coo_matrix((np.r_[np.ones(E), -np.ones(E)], (np.r_[b, a], col)), shape=(m, E)).tocsr()  # +k at b, -k at a
    Inc = abs(D)
    cap = (stretch * rest)[:, None]
    for _ in range(iterations):
        Y3 = Y.reshape(m, F, 3)
        v = Y3[a] - Y3[b]  # (E, F, 3)
        L = np.sqrt(np.add.reduce(v * v, -1))
        over = L > cap
        if not over.any():
            break
        k = np.where(over, 0.5 * (L - cap) / np.maximum(L, 1e-12), 0.0)[..., None] * v
        cnt = Inc @ over.astype(np.float64)  # (m, F) violated edges per vertex
        Y += (D @ k.reshape(E, F * 3)) * np.repeat(relax / np.maximum(cnt, 1.0), 3, axis=1)
    return Y.reshape(m, F, 3).transpose(1, 0, 2)


def solve(p: np.ndarray, lattice: Lattice, A: np.ndarray, B: np.ndarray, radius: np.ndarray, stretch: float,
          rounds: int, sweeps: int, relax: float, side: np.ndarray | None = None,
          rot: np.ndarray | None = None, more: int = 0, slack: float = 1.05, gain: float = 0.98) -> np.ndarray:
    """The lattice's nodes p (F, N, 3) (metres) with stretch and collision resolved in one loop (module doc):
    ``rounds`` x (``sweeps`` strain-limiting sweeps, then the push out of the capsules A-B (F, K, 3) of
    radius (N, K)), so the result is collision-free and its edges are within ``stretch`` x rest up to what
    the last push re-stretched; side / rot: as ``colliders.push_out_frames``. The frames whose edges are
    still longer than ``slack`` x ``stretch`` x rest after that (a fast or deep motion: the sheet started far
    from its rest shape) get up to ``more`` rounds further, alone, ``rounds`` at a time, as long as each
    batch brings their largest stretch down to ``gain`` x what it was (a sheet caught between the body's
    capsules stops improving; the others cost nothing). -> (F, N, 3)."""
    p = _rounds(p, lattice, A, B, radius, stretch, rounds, sweeps, relax, side, rot)
    done = 0
    todo = np.arange(len(p))
    worst = frame_stretch(p, lattice.edges, lattice.rest)
    while done < more:
        todo = todo[worst[todo] > slack * stretch]
        if len(todo) == 0:
            break
        n = min(rounds, more - done)
        p[todo] = _rounds(p[todo], lattice, A[todo], B[todo], radius, stretch, n, sweeps, relax, side,
                          None if rot is None else rot[todo], dense=True)
        done += n
        now = frame_stretch(p[todo], lattice.edges, lattice.rest)
        better = now < gain * worst[todo]
        worst[todo] = now
        todo = todo[better]
    return p


def _rounds(p, lattice, A, B, radius, stretch, rounds, sweeps, relax, side, rot, dense: bool = False):
    """``rounds`` rounds of ``solve`` on every frame of p (F, N, 3) (dense: with ``strain_limit_dense``, for frames
    whose edges are mostly violated)."""
    limit = strain_limit_dense if dense else strain_limit
    from rig2wave.dynamics.colliders import push_out_frames

    collide = A.shape[1] > 0 and bool((radius > 0).any())
    for n in range(rounds):
        p = limit(p, lattice.edges, lattice.rest, stretch, sweeps, relax)
        if collide:  # the last push settles points between two capsules (a knee) with more rounds
            p = push_out_frames(p, A, B, radius, rounds=2 if n < rounds - 1 else 6, side=side, rot=rot)
    return p
