"""Spring-bone chains through a region, and the binding of the region's vertices to them.

Chains hang from the region's top: the region's vertices are split into angular strips around
the anchor joint's vertical axis (equal vertex counts, the cut placed in the widest angular gap),
which gives strands for hair and radial chains for a skirt; each strip becomes one chain of
``segments`` segments whose joints are the strip's centroids at evenly spaced heights. The number of
strips follows the region's width (about one per ``spacing`` metres of arc, at most the configured
count), so a narrow pigtail gets one or two strands instead of a dozen slivers.

Neighbouring chains of a region are tied by lateral links (:func:`lateral_links`): the distance
between their joints at the same level may not grow beyond a bounded stretch of its rest value, so a
skirt or a hair sheet stays one connected sheet. The vertex binding is smoothed along the mesh
(:func:`smooth_binding`), so neighbouring vertices bound to different chains blend instead of tearing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig2wave.dynamics.regions import Region


@dataclass
class Chains:
    """All chains of all regions, stacked (C chains, D segments each).

    rest: (C, D+1, 3) float64 rest joint positions (joint 0 is rigid with the anchor), metres;
    anchor: (C,) int joint index; region: (C,) int region index.
    """

    rest: np.ndarray
    anchor: np.ndarray
    region: np.ndarray

    @property
    def num_chains(self) -> int:
        return int(self.rest.shape[0])

    @property
    def lengths(self) -> np.ndarray:
        """(C, D) segment lengths in metres."""
        return np.linalg.norm(np.diff(self.rest, axis=1), axis=-1)


def _strip_labels(theta: np.ndarray, k: int) -> np.ndarray:
    """Split angles (n,) into k strips of equal count, cutting at the widest angular gap."""
    order = np.argsort(theta)
    ts = theta[order]
    gaps = np.diff(np.concatenate([ts, ts[:1] + 2 * np.pi]))
    start = (int(np.argmax(gaps)) + 1) % len(ts)
    unwrapped = np.where(theta >= ts[start], theta, theta + 2 * np.pi)
    ranks = np.argsort(np.argsort(unwrapped, kind="stable"), kind="stable")
    return np.minimum(ranks * k // len(theta), k - 1)


def strip_count(theta: np.ndarray, radius: np.ndarray, num_chains: int, spacing: float) -> int:
    """Strips for points at angles theta (n,) and horizontal distances radius (n,) from the anchor's
    axis: the arc the points cover (2 pi minus the widest gap, times the median radius) over
    ``spacing``, between 1 and min(num_chains, n // 3)."""
    ts = np.sort(theta)
    gaps = np.diff(np.concatenate([ts, ts[:1] + 2 * np.pi]))
    arc = (2 * np.pi - gaps.max()) * float(np.median(radius))
    k = int(round(arc / spacing)) if spacing > 0 else num_chains
    return int(np.clip(k, 1, max(min(num_chains, len(theta) // 3), 1)))


def region_chains(region: Region, vertices: np.ndarray, anchor_pos: np.ndarray, num_chains: int,
                  segments: int, min_length: float = 0.03, spacing: float = 0.0) -> np.ndarray:
    """(c, segments+1, 3) rest joints of the chains of one region (c <= num_chains), in angular order.

    vertices: (V, 3) rest positions; anchor_pos: (3,) rest position of the anchor joint; spacing:
    metres of arc per chain (0: always ``num_chains``).
    """
    sel = np.nonzero(region.weight > 0)[0]
    P = vertices[sel].astype(np.float64)
    if len(P) < 3:
        return np.zeros((0, segments + 1, 3))
    theta = np.arctan2(P[:, 0] - anchor_pos[0], P[:, 2] - anchor_pos[2])
    radius = np.hypot(P[:, 0] - anchor_pos[0], P[:, 2] - anchor_pos[2])
    labels = _strip_labels(theta, strip_count(theta, radius, num_chains, spacing))
    chains = []
    for s in range(labels.max() + 1):
        Q = P[labels == s]
        y_top, y_bot = Q[:, 1].max(), Q[:, 1].min()
        if y_top - y_bot < min_length:
            continue
        levels = np.linspace(y_top, y_bot, segments + 1)
        half = 0.5 * (y_top - y_bot) / segments
        # strip centroid (x, z) in a slab around each level; empty slabs interpolate
        inslab = np.abs(Q[:, 1][None, :] - levels[:, None]) <= half * 1.0001
        cnt = inslab.sum(1)
        xz = (inslab @ Q[:, [0, 2]]) / np.maximum(cnt, 1)[:, None]
        ok = cnt > 0
        xz = np.stack([np.interp(levels[::-1], levels[ok][::-1], xz[ok, i][::-1])[::-1] for i in range(2)], 1)
        chains.append(np.stack([xz[:, 0], levels, xz[:, 1]], axis=1))
    return np.array(chains).reshape(-1, segments + 1, 3)


def build_chains(regions: list[Region], vertices: np.ndarray, rest_joints: np.ndarray,
                 chains_per_kind: dict[str, int], segments: int, spacing: float | dict[str, float] = 0.0) -> Chains:
    """Chains of every region; ``spacing``: metres of arc per chain, one value or one per region kind."""
    rest, anchor, reg = [], [], []
    for i, r in enumerate(regions):
        sp = spacing[r.kind] if isinstance(spacing, dict) else spacing
        c = region_chains(r, vertices, rest_joints[r.anchor], chains_per_kind[r.kind], segments, spacing=sp)
        rest.append(c)
        anchor += [r.anchor] * len(c)
        reg += [i] * len(c)
    rest_arr = np.concatenate(rest) if rest else np.zeros((0, segments + 1, 3))
    return Chains(rest_arr, np.array(anchor, np.int64), np.array(reg, np.int64))


def lateral_links(chains: Chains) -> tuple[np.ndarray, np.ndarray]:
    """Links between angularly adjacent chains of each region: pairs (P, 2) of chain indices and the
    rest distances (P, D) of their joints 1..D. A region whose chains go all the way round its anchor
    (a skirt) is closed: its last chain links to its first when that gap is no wider than twice the
    region's median neighbour distance."""
    pairs = []
    for i in np.unique(chains.region):
        ci = np.nonzero(chains.region == i)[0]  # region_chains keeps the angular order
        if len(ci) < 2:
            continue
        pairs += [(a, b) for a, b in zip(ci[:-1], ci[1:])]
        if len(ci) >= 3:
            d = np.linalg.norm(chains.rest[ci[1:], 1:] - chains.rest[ci[:-1], 1:], axis=-1).mean(1)
            close = np.linalg.norm(chains.rest[ci[-1], 1:] - chains.rest[ci[0], 1:], axis=-1).mean()
            if close <= 2.0 * float(np.median(d)):
                pairs.append((ci[-1], ci[0]))
    pairs_arr = np.array(pairs, np.int64).reshape(-1, 2)
    rest = np.linalg.norm(chains.rest[pairs_arr[:, 1], 1:] - chains.rest[pairs_arr[:, 0], 1:], axis=-1)
    return pairs_arr, rest


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points p (..., 3) to segments a-b (..., 3) (broadcast) and the closest points."""
    ab = b - a  # np.add.reduce / minimum-maximum: np.sum / np.clip / np.linalg.norm bit for bit, less overhead
    t = np.minimum(np.maximum(np.add.reduce((p - a) * ab, -1) / np.maximum(np.add.reduce(ab * ab, -1), 1e-18), 0.0),
                   1.0)
    q = a + t[..., None] * ab
    e = p - q
    return np.sqrt(np.add.reduce(e * e, -1)), q


@dataclass
class Binding:
    """Region vertices bound to chain segments: vertex (n,) indices into the mesh, seg (n, k)
    flat segment indices (chain * D + segment), w (n, k) weights summing to 1, fade (n,) the
    region weight (the displacement's scale), region (n,) the owning region's index."""

    vertex: np.ndarray
    seg: np.ndarray
    w: np.ndarray
    fade: np.ndarray
    region: np.ndarray


def bind_vertices(regions: list[Region], chains: Chains, vertices: np.ndarray, k: int = 3,
                  eps: float = 0.01) -> Binding:
    """Bind every vertex with region weight > 0 to its k nearest segments of its region's chains,
    weights proportional to 1 / (d^2 + eps^2). A vertex in several regions takes the strongest."""
    D = chains.rest.shape[1] - 1
    V = len(vertices)
    best = np.zeros(V, np.float32)
    owner = np.full(V, -1)
    for i, r in enumerate(regions):
        if (chains.region == i).any():
            take = r.weight > best
            best[take], owner[take] = r.weight[take], i
    vs, segs, ws = [], [], []
    for i in range(len(regions)):
        vi = np.nonzero(owner == i)[0]
        ci = np.nonzero(chains.region == i)[0]
        if len(vi) == 0 or len(ci) == 0:
            continue
        a = chains.rest[ci, :-1].reshape(-1, 3)
        b = chains.rest[ci, 1:].reshape(-1, 3)
        flat = (ci[:, None] * D + np.arange(D)[None, :]).reshape(-1)
        d, _ = point_segment_distance(vertices[vi, None, :].astype(np.float64), a[None], b[None])
        kk = min(k, d.shape[1])
        near = np.argpartition(d, kk - 1, axis=1)[:, :kk]
        dn = np.take_along_axis(d, near, 1)
        w = 1.0 / (dn ** 2 + eps ** 2)
        vs.append(vi)
        segs.append(flat[near])
        ws.append(w / w.sum(1, keepdims=True))
    if not vs:
        return Binding(np.zeros(0, np.int64), np.zeros((0, k), np.int64), np.zeros((0, k)),
                       np.zeros(0, np.float32), np.zeros(0, np.int64))
    kmin = min(s.shape[1] for s in segs)
    vertex = np.concatenate(vs)
    return Binding(vertex, np.concatenate([s[:, :kmin] for s in segs]),
                   np.concatenate([w[:, :kmin] / w[:, :kmin].sum(1, keepdims=True) for w in ws]), best[vertex],
                   owner[vertex])


def smooth_binding(binding: Binding, faces: np.ndarray, num_segments: int, iterations: int = 4,
                   k: int = 4) -> Binding:
    """The binding weights averaged along the mesh: ``iterations`` times w <- (w + mean of the region
    neighbours' w) / 2 over the (n, S) vertex x segment weight matrix, then each vertex keeps its ``k``
    strongest segments, renormalised. Vertices of one region only average with their own region."""
    import scipy.sparse as sp

    n = len(binding.vertex)
    if n == 0 or iterations <= 0:
        return binding
    local = np.full(max(int(faces.max()) if len(faces) else 0, int(binding.vertex.max())) + 1, -1)
    local[binding.vertex] = np.arange(n)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    a, b = local[e[:, 0]], local[e[:, 1]]
    keep = (a >= 0) & (b >= 0)
    a, b = a[keep], b[keep]
    same = binding.region[a] == binding.region[b]
    a, b = a[same], b[same]
    A = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)).tocsr()
    A = ((A + A.T) > 0).astype(np.float64)
    deg = np.asarray(A.sum(1)).ravel()
    Avg = sp.diags(1.0 / np.maximum(deg, 1.0)) @ A
    W = np.zeros((n, num_segments))  # dense: a few thousand vertices x a few hundred segments
    np.add.at(W, (np.repeat(np.arange(n), binding.seg.shape[1]), binding.seg.ravel()), binding.w.ravel())
    lone = (deg == 0)[:, None]  # no neighbour in the region: keeps its own weights
    for _ in range(iterations):
        W = 0.5 * W + 0.5 * np.where(lone, W, Avg @ W)
    kk = min(k, num_segments)
    seg = np.argsort(-W, axis=1, kind="stable")[:, :kk]
    w = np.take_along_axis(W, seg, 1)
    w /= np.maximum(w.sum(1, keepdims=True), 1e-12)
    return Binding(binding.vertex, seg, w, binding.fade, binding.region)
