"""Test double of a reconstructed character: capsule humanoid (body) + ellipsoid hair shell.

Both layers are marching-cubes meshes of analytic distance fields, so they are closed and their
joint positions are known exactly. Shared by tests/rig, tests/io/test_gltf.py and tests/test_build.py.
"""

from __future__ import annotations

import numpy as np
from skimage.measure import marching_cubes

from rig2wave.domain import CANONICAL_JOINTS, Character, Framing, Mesh

JOINTS3D = {
    "hips": (0.0, 0.95, 0.0), "spine": (0.0, 1.10, 0.0), "chest": (0.0, 1.28, 0.0),
    "neck": (0.0, 1.46, 0.0), "head": (0.0, 1.52, 0.0), "head_top": (0.0, 1.69, 0.0),
    "nose": (0.0, 1.60, 0.10), "right_eye": (-0.035, 1.63, 0.09), "left_eye": (0.035, 1.63, 0.09),
    "right_ear": (-0.095, 1.60, 0.0), "left_ear": (0.095, 1.60, 0.0),
    "right_shoulder": (-0.05, 1.40, 0.0), "right_arm": (-0.17, 1.38, 0.0),
    "right_forearm": (-0.40, 1.25, 0.0), "right_hand": (-0.62, 1.12, 0.0),
    "left_shoulder": (0.05, 1.40, 0.0), "left_arm": (0.17, 1.38, 0.0),
    "left_forearm": (0.40, 1.25, 0.0), "left_hand": (0.62, 1.12, 0.0),
    "right_up_leg": (-0.09, 0.90, 0.0), "right_leg": (-0.10, 0.50, 0.0), "right_foot": (-0.10, 0.09, 0.0),
    "left_up_leg": (0.09, 0.90, 0.0), "left_leg": (0.10, 0.50, 0.0), "left_foot": (0.10, 0.09, 0.0),
}
CAPSULES = [  # (joint a, joint b or tip, radius)
    ("hips", "neck", 0.12), ("neck", "head", 0.05),
    ("right_arm", "right_forearm", 0.045), ("right_forearm", "right_hand", 0.04),
    ("left_arm", "left_forearm", 0.045), ("left_forearm", "left_hand", 0.04),
    ("right_up_leg", "right_leg", 0.065), ("right_leg", "right_foot", 0.055),
    ("left_up_leg", "left_leg", 0.065), ("left_leg", "left_foot", 0.055),
    ("right_shoulder", "right_arm", 0.06), ("left_shoulder", "left_arm", 0.06),
]
#: a second right arm (a "six-armed" drawing's extra limb), used when make_mesh(extra_arm=True)
EXTRA_ARM = {"right_arm_2": (-0.17, 1.30, 0.0), "right_forearm_2": (-0.33, 1.02, 0.0),
             "right_hand_2": (-0.45, 0.82, 0.0)}
HEAD = ((0.0, 1.60, 0.0), 0.10)
HAIR = ((0.0, 1.52, -0.10), (0.14, 0.22, 0.05))
FRAMING = Framing((256, 256), (128.0, 243.0), 1.7 / 230.0)


def _capsule(p, a, b, r):
    a, b = np.asarray(a), np.asarray(b)
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1) - r


def _mc(sdf, origin, h):
    v, f, _, _ = marching_cubes(sdf, 0.0, spacing=(h, h, h))
    v = v + origin
    return v.astype(np.float32), f.astype(np.int32)  # skimage: CCW seen from outside for -inside fields


#: a skirt (make_mesh(skirt=True)): a solid cone around the hips, (y top, radius top, y hem, radius hem)
SKIRT = (1.0, 0.14, 0.55, 0.26)


def _skirt(p):
    """Signed distance (approximately) to the SKIRT cone: its side, capped at the waist and the hem."""
    y0, r0, y1, r1 = SKIRT
    t = np.clip((y0 - p[..., 1]) / (y0 - y1), 0.0, 1.0)
    side = np.hypot(p[..., 0], p[..., 2]) - (r0 + t * (r1 - r0))
    return np.maximum(side, np.maximum(p[..., 1] - y0, y1 - p[..., 1]))


def skirt_sdi(mesh: Mesh, h: float) -> np.ndarray:
    """(V,) float32 SDI weight of the skirt double: 1 on the cone's surface (within a grid cell), else 0."""
    return ((mesh.part == 0) & (np.abs(_skirt(mesh.vertices.astype(np.float64))) < h)).astype(np.float32)


def make_mesh(h: float = 0.02, extra_arm: bool = False, skirt: bool = False) -> Mesh:
    """Body (part 0) and hair (part 1) as two closed components; h = grid spacing in metres; skirt: a
    skirt around the thighs (SKIRT, skirt_sdi gives its mask)."""
    origin = np.array([-0.85, -0.05, -0.25]) + 0.0037
    n = np.ceil(np.array([1.7, 1.85, 0.5]) / h).astype(int)
    g = np.stack(np.meshgrid(*[origin[k] + h * np.arange(n[k]) for k in range(3)], indexing="ij"), -1)
    body = np.linalg.norm(g - np.array(HEAD[0]), axis=-1) - HEAD[1]
    for a, b, r in CAPSULES:
        body = np.minimum(body, _capsule(g, JOINTS3D[a], JOINTS3D[b], r))
    if extra_arm:
        e = EXTRA_ARM
        body = np.minimum(body, _capsule(g, e["right_arm_2"], e["right_forearm_2"], 0.04))
        body = np.minimum(body, _capsule(g, e["right_forearm_2"], e["right_hand_2"], 0.035))
    if skirt:
        body = np.minimum(body, _skirt(g))
    c, rad = np.array(HAIR[0]), np.array(HAIR[1])
    hair = (np.linalg.norm((g - c) / rad, axis=-1) - 1.0) * rad.min()
    vb, fb = _mc(body, origin, h)
    vh, fh = _mc(hair, origin, h)
    v = np.concatenate([vb, vh])
    f = np.concatenate([fb, fh + len(vb)])
    part = np.concatenate([np.zeros(len(vb), np.uint8), np.ones(len(vh), np.uint8)])
    return Mesh(v, f, part)


def joints2d(extra_arm: bool = False) -> dict[str, np.ndarray]:
    out = {n: FRAMING.to_pixels(np.array(JOINTS3D[n], np.float64)) for n, _ in CANONICAL_JOINTS}
    if extra_arm:
        out.update({n: FRAMING.to_pixels(np.array(p, np.float64)) for n, p in EXTRA_ARM.items()})
    return out


def make_character(h: float = 0.02) -> Character:
    from rig2wave.rig import RigConfig, compute_skin_weights, lift_skeleton

    mesh = make_mesh(h)
    skel = lift_skeleton(joints2d(), mesh, FRAMING)
    sj, sw = compute_skin_weights(mesh, skel, RigConfig())
    H, W = FRAMING.image_size
    yy, xx = np.mgrid[0:H, 0:W]
    front = np.stack([xx % 256, yy % 256, np.full_like(xx, 200)], -1).astype(np.uint8)
    back = front[..., ::-1].copy()
    return Character(mesh, skel, sj, sw, front, back, FRAMING, sdi_weight=np.zeros(mesh.num_vertices, np.float32))


def lbs(vertices, sj, sw, S):
    """Slow reference LBS (4 influences): x' = sum_k w_k (S_jk x); vertices (V, 3), S (J, 4, 4) -> (V, 3) float64."""
    xh = np.concatenate([vertices, np.ones((len(vertices), 1))], 1).astype(np.float64)
    out = np.zeros((len(vertices), 3))
    for k in range(4):
        out += sw[:, k, None] * np.einsum("vab,vb->va", S[sj[:, k]].astype(np.float64), xh)[:, :3]
    return out
