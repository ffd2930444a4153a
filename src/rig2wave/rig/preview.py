"""Preview of a rigged character: front, side and back views with the skeleton drawn.

A small numpy z-buffer rasteriser (orthographic, one sample per pixel centre) using
``triangle_coverage``; colours follow domain.Character's texture rule (front texture where the rest
normal faces the camera, back texture otherwise, both indexed by the rest position), shaded by the
view-space normal so that the side view reads as 3D.
"""

from __future__ import annotations

import numpy as np

from rig2wave.domain import FIRST_LIMB_PART, Character
from rig2wave.rig.geometry import triangle_coverage

#: view name -> (screen-x axis, depth axis) as rows of world axes (screen y is always world +Y);
#: depth grows towards the camera.
VIEWS = {
    "front": (np.array([1.0, 0, 0]), np.array([0, 0, 1.0])),
    "side": (np.array([0, 0, 1.0]), np.array([-1.0, 0, 0])),  # seen from the character's right
    "back": (np.array([-1.0, 0, 0]), np.array([0, 0, -1.0])),
}
BONE_COLOUR = (230, 40, 40)
JOINT_COLOUR = (20, 90, 230)


def _sample(tex: np.ndarray, px: np.ndarray) -> np.ndarray:
    H, W = tex.shape[:2]
    c = np.clip(np.rint(px[:, 0]).astype(np.int64), 0, W - 1)
    r = np.clip(np.rint(px[:, 1]).astype(np.int64), 0, H - 1)
    return tex[r, c].astype(np.float64)


def render_view(character: Character, view: str, size: int, scale: float, centre: np.ndarray,
                normals: np.ndarray | None = None) -> np.ndarray:
    """(size, size, 3) uint8 orthographic view; ``scale`` pixels per metre around world ``centre``;
    ``normals``: (V, 3) rest vertex normals (computed when not given)."""
    import cv2

    ax, dz = VIEWS[view]
    mesh = character.mesh
    v = mesh.vertices.astype(np.float64)
    n = (mesh.vertex_normals() if normals is None else normals).astype(np.float64)
    sx = (v - centre) @ ax * scale + size / 2
    sy = size / 2 - (v[:, 1] - centre[1]) * scale
    depth = v @ dz
    # closed meshes: faces turned away from the camera are always hidden (back-face culling)
    faces = mesh.faces[mesh.face_normals() @ dz > 0]
    f, r, c, bary = triangle_coverage(np.stack([sx, sy], 1), faces, (size, size))
    img = np.full((size, size, 3), 255.0)
    if len(f):
        d = np.einsum("nk,nk->n", bary, depth[faces[f]])
        pix = r * size + c
        order = np.lexsort((d, pix))
        last = np.r_[pix[order][1:] != pix[order][:-1], True]  # nearest sample of each pixel
        sel = order[last]
        tri = faces[f[sel]]
        p = np.einsum("nk,nkd->nd", bary[sel], v[tri])
        nn = np.einsum("nk,nkd->nd", bary[sel], n[tri])
        nn /= np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-12)
        px = character.framing.to_pixels(p)
        front = (nn[:, 2] >= 0) | (mesh.part[tri[:, 2]] >= FIRST_LIMB_PART)  # arms drawn over the body: front all round
        col = np.where(front[:, None], _sample(character.texture_front, px), _sample(character.texture_back, px))
        if character.texture_body_front is not None and character.texture_body_back is not None:
            body = (mesh.part[tri[:, 2]] == 0)[:, None]  # the body layer's own textures, as the renderer
            col = np.where(body, np.where((nn[:, 2] >= 0)[:, None], _sample(character.texture_body_front, px),
                                          _sample(character.texture_body_back, px)), col)
        shade = 0.55 + 0.45 * np.abs(nn @ dz)
        img.reshape(-1, 3)[pix[sel]] = col * shade[:, None]
    img = img.astype(np.uint8)
    sk = character.skeleton
    J = sk.rest_positions.astype(np.float64)
    jp = np.stack([(J - centre) @ ax * scale + size / 2, size / 2 - (J[:, 1] - centre[1]) * scale], 1)
    jp = np.rint(jp).astype(int)
    lw = max(1, size // 200)
    for j, p in enumerate(sk.parents):
        if p >= 0:
            cv2.line(img, tuple(map(int, jp[p])), tuple(map(int, jp[j])), BONE_COLOUR, lw, cv2.LINE_AA)
    for q in jp:
        cv2.circle(img, tuple(map(int, q)), lw + 1, JOINT_COLOUR, -1, cv2.LINE_AA)
    return img


def render_preview(character: Character, size: int = 384) -> np.ndarray:
    """(size, 3 * size, 3) uint8: front | side | back, same scale, labelled."""
    import cv2

    v = character.mesh.vertices.astype(np.float64)
    lo, hi = v.min(0), v.max(0)
    centre = 0.5 * (lo + hi)
    scale = 0.9 * size / max(float((hi - lo).max()), 1e-6)
    normals = character.mesh.vertex_normals()
    panels = []
    for name in VIEWS:
        img = render_view(character, name, size, scale, centre, normals)
        cv2.putText(img, name, (8, 8 + size // 24), cv2.FONT_HERSHEY_SIMPLEX, size / 768, (60, 60, 60), 1,
                    cv2.LINE_AA)
        panels.append(img)
    return np.concatenate(panels, axis=1)
