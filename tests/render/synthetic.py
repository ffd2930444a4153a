"""A synthetic character for the render/animate tests: boxes rigidly bound to a canonical skeleton."""

from __future__ import annotations

import numpy as np

from rig2wave.domain import (Character, Drawing, Framing, Mesh, Skeleton,
                             canonical_parents, canonical_skeleton_names)

from stick_figure import REST  # noqa: E402  (tests/ is on sys.path)

#: (joint, box centre, half sizes, part)
BOXES = [
    ("chest", (0, 1.2, 0), (0.15, 0.25, 0.1), 0),
    ("head", (0, 1.6, 0), (0.09, 0.1, 0.09), 0),
    ("head", (0, 1.5, -0.12), (0.1, 0.15, 0.025), 1),  # "hair" plate behind the head
    ("right_forearm", (-0.42, 1.1, 0), (0.05, 0.05, 0.05), 0),
    ("left_forearm", (0.42, 1.1, 0), (0.05, 0.05, 0.05), 0),
    ("right_leg", (-0.12, 0.3, 0), (0.06, 0.28, 0.06), 0),
    ("left_leg", (0.12, 0.3, 0), (0.06, 0.28, 0.06), 0),
]

_CUBE_V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float32)
# counter-clockwise from outside
_CUBE_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], np.int32)


def skeleton() -> Skeleton:
    names = canonical_skeleton_names()
    return Skeleton(names, canonical_parents(names), np.array([REST[n] for n in names]))


def boxes_character(sdi_parts=(1,), texture_px: int = 64) -> Character:
    """Boxes bound rigidly (one influence) to canonical joints; sdi_weight = 1 on the given parts."""
    sk = skeleton()
    verts, faces, part, joint = [], [], [], []
    for name, c, h, p in BOXES:
        faces.append(_CUBE_F + 8 * len(verts))
        verts.append(_CUBE_V * np.array(h) + np.array(c))
        part += [p] * 8
        joint += [sk.index(name)] * 8
    V = np.concatenate(verts).astype(np.float32)
    mesh = Mesh(V, np.concatenate(faces), np.array(part))
    sj = np.zeros((len(V), 4), np.int32)
    sw = np.zeros((len(V), 4), np.float32)
    sj[:, 0], sw[:, 0] = joint, 1.0
    n = texture_px
    framing = Framing((n, n), (n / 2, n - 1.0), 1.8 / n)
    yy, xx = np.mgrid[0:n, 0:n]
    front = np.stack([xx * 4 % 256, yy * 4 % 256, np.full_like(xx, 200)], -1).astype(np.uint8)
    back = np.stack([np.full_like(xx, 30), yy * 4 % 256, xx * 4 % 256], -1).astype(np.uint8)
    sdi = np.isin(mesh.part, sdi_parts).astype(np.float32)
    mask = np.ones((n, n), bool)
    drawing = Drawing(front.copy(), mask, front.copy(), np.zeros((n, n), bool), {})
    return Character(mesh, sk, sj, sw, front, back, framing, sdi, drawing)
