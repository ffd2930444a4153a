"""A synthetic character for the dynamics tests: ellipsoid body parts rigidly bound to a canonical
skeleton, a hair sheet behind the head (part 1) and a skirt around the hips, plus analytic motions
(continuous functions of time, so different frame rates sample the same motion)."""

from __future__ import annotations

import numpy as np

from rig2wave.domain import (Character, Drawing, Framing, Mesh, Motion, Skeleton, canonical_parents,
                             canonical_skeleton_names, forward_kinematics, skinning_transforms)
from rig2wave.render.skinning import lbs

from stick_figure import REST  # noqa: E402  (tests/ is on sys.path)

#: (joint, centre, radii, part)
PARTS = [
    ("spine", (0, 1.08, 0), (0.13, 0.12, 0.09), 0),
    ("chest", (0, 1.3, 0), (0.15, 0.14, 0.1), 0),
    ("neck", (0, 1.47, 0), (0.04, 0.05, 0.04), 0),
    ("head", (0, 1.6, 0), (0.09, 0.1, 0.09), 0),
    ("right_arm", (-0.265, 1.3, 0), (0.05, 0.12, 0.05), 0),
    ("right_forearm", (-0.425, 1.1, 0), (0.04, 0.12, 0.04), 0),
    ("left_arm", (0.265, 1.3, 0), (0.05, 0.12, 0.05), 0),
    ("left_forearm", (0.425, 1.1, 0), (0.04, 0.12, 0.04), 0),
    ("right_up_leg", (-0.11, 0.71, 0), (0.06, 0.22, 0.06), 0),
    ("right_leg", (-0.125, 0.28, 0), (0.05, 0.22, 0.05), 0),
    ("left_up_leg", (0.11, 0.71, 0), (0.06, 0.22, 0.06), 0),
    ("left_leg", (0.125, 0.28, 0), (0.05, 0.22, 0.05), 0),
    ("hips", (0, 0.84, 0), (0.21, 0.15, 0.13), 0),  # skirt
    ("head", (0, 1.42, -0.17), (0.12, 0.24, 0.03), 1),  # hair sheet behind the head
]


def ellipsoid(center, radii, n_lat: int = 12, n_lon: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Closed UV ellipsoid: (V, 3) vertices, (T, 3) faces counter-clockwise from outside."""
    th = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(T) * np.sin(P), np.cos(T), np.sin(T) * np.cos(P)], -1).reshape(-1, 3)
    v = np.concatenate([[[0, 1, 0]], ring, [[0, -1, 0]]]) * np.array(radii) + np.array(center)
    f = []
    top, bot = 0, len(v) - 1
    idx = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    for j in range(n_lon):
        f.append((top, idx(0, j), idx(0, j + 1)))
        f.append((bot, idx(n_lat - 2, j + 1), idx(n_lat - 2, j)))
        for i in range(n_lat - 2):
            f.append((idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)))
            f.append((idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)))
    return v.astype(np.float32), np.array(f, np.int32)


def skeleton() -> Skeleton:
    names = canonical_skeleton_names()
    return Skeleton(names, canonical_parents(names), np.array([REST[n] for n in names]))


def character(sdi: bool = False, skirt: bool = True, hair: bool = True) -> Character:
    sk = skeleton()
    verts, faces, part, joint = [], [], [], []
    n = 0
    for name, c, r, p in PARTS:
        if (name == "hips" and not skirt) or (p == 1 and not hair):
            continue
        v, f = ellipsoid(c, r, 16 if p == 1 else 10, 20 if p == 1 else 14)
        verts.append(v)
        faces.append(f + n)
        n += len(v)
        part += [p] * len(v)
        joint += [sk.index(name)] * len(v)
    V = np.concatenate(verts)
    mesh = Mesh(V, np.concatenate(faces), np.array(part))
    sj = np.zeros((len(V), 4), np.int32)
    sw = np.zeros((len(V), 4), np.float32)
    sj[:, 0], sw[:, 0] = joint, 1.0
    px = 128
    framing = Framing((px, px), (px / 2, px - 1.0), 1.8 / px)
    tex = np.full((px, px, 3), 200, np.uint8)
    sdi_w = None
    if sdi:  # the lower half of the hair sheet
        sdi_w = ((mesh.part == 1) & (V[:, 1] < 1.4)).astype(np.float32)
    drawing = Drawing(tex.copy(), np.ones((px, px), bool), tex.copy(), np.zeros((px, px), bool), {},
                      line_color=np.array([20, 20, 40], np.uint8), line_width_px=2.0)
    return Character(mesh, sk, sj, sw, tex, tex.copy(), framing, sdi_w, drawing)


def _rot(axis: str, a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    m = {"x": [[o, z, z], [z, c, -s], [z, s, c]], "y": [[c, z, s], [z, o, z], [-s, z, c]],
         "z": [[c, -s, z], [s, c, z], [z, z, o]]}[axis]
    return np.moveaxis(np.array(m, np.float64), (0, 1), (-2, -1))


def motion(sk: Skeleton, kind: str, seconds: float, fps: float, seed: int = 0) -> Motion:
    """Analytic motions: rest, sway (root + head), stop (root moves then stops), spin, bow, violent."""
    F = int(round(seconds * fps)) + 1
    t = np.arange(F) / fps
    R = np.broadcast_to(np.eye(3), (F, sk.num_joints, 3, 3)).copy()
    root = np.broadcast_to(sk.rest_positions[0].astype(np.float64), (F, 3)).copy()
    if kind == "sway":
        root[:, 0] += 0.15 * np.sin(2 * np.pi * 0.8 * t)
        R[:, sk.index("head")] = _rot("z", 0.3 * np.sin(2 * np.pi * 1.1 * t))
    elif kind == "stop":  # 1.5 m/s along +x for 0.6 s, then hold
        root[:, 0] += 1.5 * np.minimum(t, 0.6)
    elif kind == "spin":
        R[:, 0] = _rot("y", 2 * np.pi * 1.0 * t)
    elif kind == "bow":
        R[:, sk.index("spine")] = _rot("x", 0.9 * np.sin(np.pi * np.minimum(t, 1.0)) ** 2)
        R[:, sk.index("head")] = _rot("x", 0.5 * np.sin(2 * np.pi * t))
    elif kind == "violent":
        g = np.random.default_rng(seed)
        for j in (0, sk.index("spine"), sk.index("head")):
            R[:, j] = _rot("y", g.uniform(-np.pi, np.pi, F)) @ _rot("x", g.uniform(-1.5, 1.5, F))
        root += g.uniform(-1.0, 1.0, (F, 3))
    elif kind != "rest":
        raise ValueError(kind)
    return Motion(R, root, fps)


def pose(ch: Character, m: Motion) -> tuple[np.ndarray, np.ndarray]:
    world = forward_kinematics(ch.skeleton, m)
    S = skinning_transforms(ch.skeleton, world)
    return world, lbs(ch.mesh.vertices, ch.skin_joints, ch.skin_weights, S)
