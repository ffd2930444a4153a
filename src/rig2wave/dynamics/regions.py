"""Dynamic regions: which vertices swing, how strongly, and which bone they hang from.

A region is a per-vertex weight w(v) in [0, 1] (0 = rigid skinning, bit-for-bit; 1 = fully
driven by the chains) plus an anchor joint.  Sources, in order (``DynamicsConfig.regions``):

* the user's SDI masks back-projected to vertices (``character.sdi_weight``, 1 = regenerate, the
  paper's M_sdi): each connected piece of it is a region, of kind "hair" on the hair layer and
  "skirt" (cloth) on the body below the waist (``rig.cloth.cloth_sheet``), hanging from the trunk
  joint above its top's skinning joint;
* suggestions when no SDI mask is given: the hair layer (``mesh.part == 1``) below mid-head, and
  a skirt, i.e. mesh that fills the gap between the legs below the hips.

Binary weights are feathered by the mesh-graph distance to the rigid vertices over ``fade_m``
metres, so nothing jumps at a region's border.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from rig2wave.domain import Character
from rig2wave.rig.cloth import TRUNK, cloth_sheet, skirt_mask, smoothstep

HAIR, BODY = 1, 0


@dataclass
class Region:
    """name: label for reports; kind: "hair" | "skirt" (parameter set); anchor: joint index the
    chains hang from; weight: (V,) float32 in [0, 1]; source: "sdi" | "suggested"."""

    name: str
    kind: str
    anchor: int
    weight: np.ndarray
    source: str

    def describe(self) -> dict:
        w = self.weight
        return {"name": self.name, "kind": self.kind, "source": self.source,
                "vertices": int((w > 0).sum()), "mean_weight": round(float(w[w > 0].mean()), 4) if (w > 0).any() else 0.0}


def _edge_graph(faces: np.ndarray, verts: np.ndarray) -> sp.csr_matrix:
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    length = np.linalg.norm(verts[e[:, 0]] - verts[e[:, 1]], axis=1).astype(np.float64)
    n = len(verts)
    g = sp.coo_matrix((np.maximum(length, 1e-9), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    return g.maximum(g.T)


def feather(weight: np.ndarray, faces: np.ndarray, verts: np.ndarray, fade_m: float) -> np.ndarray:
    """w * smoothstep(d / fade_m), d = mesh-graph distance (m) to the nearest vertex with w == 0
    on the same connected component (no rigid vertex there: d = inf, no feathering)."""
    w = np.asarray(weight, np.float32)
    if fade_m <= 0 or not (w > 0).any():
        return w.copy()
    zero = np.nonzero(w == 0)[0]
    if len(zero) == 0:
        return w.copy()
    d = dijkstra(_edge_graph(faces, verts), directed=False, indices=zero, min_only=True, limit=fade_m * 1.01)
    return (w * smoothstep(d / fade_m)).astype(np.float32)


def _joint(character: Character, name: str) -> int | None:
    try:
        return character.skeleton.index(name)
    except KeyError:
        return None


def _dominant_joint(character: Character) -> np.ndarray:
    sw = character.skin_weights
    return character.skin_joints[np.arange(len(sw)), np.argmax(sw, axis=1)]


def suggest_hair(character: Character) -> np.ndarray | None:
    """Weights on the hair layer: 0 above mid-head, rising smoothly over one head height below."""
    mesh, sk = character.mesh, character.skeleton
    hair = mesh.part == HAIR
    head, top = _joint(character, "head"), _joint(character, "head_top")
    if not hair.any() or head is None:
        return None
    y_head = float(sk.rest_positions[head, 1])
    head_h = float(sk.rest_positions[top, 1] - y_head) if top is not None else 0.2
    head_h = max(head_h, 0.05)
    y0 = y_head + 0.5 * head_h
    y = mesh.vertices[:, 1]
    w = np.where(hair, smoothstep((y0 - y) / head_h), 0.0).astype(np.float32)
    return w if (w > 0).any() else None


def suggest_skirt(character: Character) -> np.ndarray | None:
    """Weights on a skirt: body mesh that fills the gap between the thighs well below the hip joints
    (``rig.cloth.skirt_mask``: the build skins the same cloth to the trunk). 0 at the hips, 1 at the hem."""
    mesh = character.mesh
    return skirt_mask(mesh.vertices, mesh.part, character.skeleton, _dominant_joint(character))


def _anchor(character: Character, w: np.ndarray, default: str) -> int:
    """The trunk joint a region hangs from: the most common dominant skinning joint among the top
    fifth (by height) of the region, moved up the hierarchy to the first trunk joint (a skirt
    skinned to the thighs hangs from the hips, a sleeve ribbon from the chest)."""
    sk = character.skeleton
    sel = np.nonzero(w > 0)[0]
    y = character.mesh.vertices[sel, 1]
    top = sel[y >= np.quantile(y, 0.8)]
    dom = _dominant_joint(character)[top]
    j = int(np.bincount(dom).argmax()) if len(dom) else int(_joint(character, default) or 0)
    while sk.names[j] not in TRUNK and sk.parents[j] >= 0:
        j = int(sk.parents[j])
    return j


def components(w: np.ndarray, faces: np.ndarray, min_vertices: int = 20) -> list[np.ndarray]:
    """Connected pieces (vertex index arrays) of the vertices with w > 0, along mesh edges,
    keeping those with at least ``min_vertices`` vertices."""
    from scipy.sparse.csgraph import connected_components

    inside = w > 0
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = e[inside[e[:, 0]] & inside[e[:, 1]]]
    n = len(w)
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    label = np.where(inside, label, -1)
    ids, counts = np.unique(label[inside], return_counts=True)
    return [np.nonzero(label == i)[0] for i, c in zip(ids, counts) if c >= min_vertices]


def find_regions(character: Character, source: str, fade_m: float) -> tuple[list[Region], list[str]]:
    """Regions for ``character`` (see module doc) and human-readable notes about them."""
    mesh = character.mesh
    notes: list[str] = []
    regions: list[Region] = []
    sdi = character.sdi_weight
    have_sdi = sdi is not None and np.any(np.asarray(sdi) > 0)
    if source in ("auto", "sdi") and have_sdi:
        sdi = np.clip(np.asarray(sdi, np.float32), 0.0, 1.0)
        dropped = 0
        for kind, part, default in (("hair", HAIR, "head"), ("skirt", BODY, "hips")):
            # cloth: the body's SDI below the waist (above it: the torso behind long hair, tight cloth)
            on = mesh.part == HAIR if part == HAIR else cloth_sheet(mesh.vertices, mesh.part, sdi, character.skeleton)
            w_all = np.where(on, sdi, 0.0).astype(np.float32)
            pieces = components(w_all, mesh.faces)
            dropped += int((w_all > 0).sum()) - sum(len(c) for c in pieces)
            for k, piece in enumerate(pieces):  # each connected piece hangs from its own anchor
                w = np.zeros_like(w_all)
                w[piece] = w_all[piece]
                w = feather(w, mesh.faces, mesh.vertices, fade_m)
                regions.append(Region(f"sdi_{kind}_{k}", kind, _anchor(character, w, default), w, "sdi"))
        notes.append(f"dynamics: {len(regions)} region(s) from the SDI masks"
                     + (f" ({dropped} vertices in pieces too small for a chain stay rigid)" if dropped else ""))
    elif source in ("auto", "suggested"):
        for kind, fn, default in (("hair", suggest_hair, "head"), ("skirt", suggest_skirt, "hips")):
            w = fn(character)
            if w is not None:
                w = feather(w, mesh.faces, mesh.vertices, fade_m)
                regions.append(Region(kind, kind, _anchor(character, w, default), w, "suggested"))
        if regions:
            notes.append("dynamics: no SDI mask given; suggested region(s): "
                         + ", ".join(f"{r.name} ({int((r.weight > 0).sum())} vertices)" for r in regions)
                         + " (give --sdi-front/--sdi-back to choose them yourself)")
        else:
            notes.append("dynamics: no SDI mask, no hair layer and no skirt found: nothing to simulate")
    else:
        notes.append("dynamics: regions='sdi' but the character has no SDI mask")
    return regions, notes
