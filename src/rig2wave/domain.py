"""Domain data shared by every stage: plain dataclasses of numpy arrays plus small functions.

Conventions (fixed for the whole project, see docs/conventions.md):

* World space: right-handed, metres, +X to the character's left as seen by the viewer
  (image right), +Y up, +Z towards the camera (front view). Feet rest on y = 0 and the
  character's height is normalised to ``CHARACTER_HEIGHT_M``.
* Image space: pixels, origin at the top-left corner, x right, y down; the centre of pixel
  (i, j) is at (x=j, y=i).
* Rest pose: every joint's rest frame is aligned with the world axes (identity rotation),
  so a motion's local rotation is expressed directly in world-aligned parent axes.
* Skinning transform of joint j at a frame: ``S_j = G_j @ inv(G_j_rest)``, with
  ``G_j_rest = [I | rest_positions[j]]``.
* "left"/"right" are the character's own sides: the character's right arm appears on the
  image's left in a frontal drawing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Height every character is normalised to, in metres (physics and BVH units agree).
CHARACTER_HEIGHT_M = 1.7

# --------------------------------------------------------------------------------------
# Canonical skeleton: Mixamo-like joint set (names without the "mixamorig:" prefix are ours).
# --------------------------------------------------------------------------------------

#: (name, parent) in topological order. Face points and head_top are leaf joints of "head";
#: they carry no skinning weight and move rigidly with the head.
CANONICAL_JOINTS: tuple[tuple[str, str | None], ...] = (
    ("hips", None),
    ("spine", "hips"),
    ("chest", "spine"),
    ("neck", "chest"),
    ("head", "neck"),
    ("head_top", "head"),
    ("nose", "head"),
    ("right_eye", "head"),
    ("left_eye", "head"),
    ("right_ear", "head"),
    ("left_ear", "head"),
    ("right_shoulder", "chest"),
    ("right_arm", "right_shoulder"),
    ("right_forearm", "right_arm"),
    ("right_hand", "right_forearm"),
    ("left_shoulder", "chest"),
    ("left_arm", "left_shoulder"),
    ("left_forearm", "left_arm"),
    ("left_hand", "left_forearm"),
    ("right_up_leg", "hips"),
    ("right_leg", "right_up_leg"),
    ("right_foot", "right_leg"),
    ("left_up_leg", "hips"),
    ("left_leg", "left_up_leg"),
    ("left_foot", "left_leg"),
)

#: Joints that are landmarks only (no bone of their own that skins vertices).
LANDMARK_JOINTS = frozenset({"head_top", "nose", "right_eye", "left_eye", "right_ear", "left_ear"})

#: Joint position meanings (the joint is the *head* of the bone named after it):
#: right_arm = shoulder joint (glenohumeral), right_forearm = elbow, right_hand = wrist,
#: right_up_leg = hip joint, right_leg = knee, right_foot = ankle, right_shoulder = clavicle root.


@dataclass
class Skeleton:
    """A joint hierarchy in its rest pose.

    names: J joint names; parents: (J,) int32, -1 for the root, parent index < child index;
    rest_positions: (J, 3) float32, world-space joint positions in metres.
    """

    names: list[str]
    parents: np.ndarray
    rest_positions: np.ndarray

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.int32)
        self.rest_positions = np.asarray(self.rest_positions, dtype=np.float32)
        J = len(self.names)
        if self.parents.shape != (J,) or self.rest_positions.shape != (J, 3):
            raise ValueError(f"Skeleton: {J} names, parents {self.parents.shape}, rest {self.rest_positions.shape}")
        for j, p in enumerate(self.parents):
            if p >= j:
                raise ValueError(f"Skeleton: parent of joint {self.names[j]!r} must come before it")

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in skeleton ({', '.join(self.names)})") from None

    def offsets(self) -> np.ndarray:
        """(J, 3) float32 rest offset of each joint from its parent (the root's is its position)."""
        off = self.rest_positions.copy()
        has_parent = self.parents >= 0
        off[has_parent] -= self.rest_positions[self.parents[has_parent]]
        return off

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.nonzero(self.parents == j)[0]]

    def to_dict(self) -> dict[str, Any]:
        return {"names": list(self.names), "parents": self.parents.tolist(),
                "rest_positions": self.rest_positions.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Skeleton":
        return cls(list(d["names"]), np.array(d["parents"]), np.array(d["rest_positions"]))


@dataclass
class Motion:
    """A motion on a given skeleton (after retargeting).

    rotations: (F, J, 3, 3) float32 local rotations relative to the rest pose, in world-aligned
    parent axes; root_positions: (F, 3) float32 world position of the root joint in metres;
    fps: frames per second. ``meta`` is free-form provenance (source file, mapping, ...).
    """

    rotations: np.ndarray
    root_positions: np.ndarray
    fps: float
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.rotations = np.asarray(self.rotations, dtype=np.float32)
        self.root_positions = np.asarray(self.root_positions, dtype=np.float32)
        F = self.rotations.shape[0]
        if self.rotations.ndim != 4 or self.rotations.shape[2:] != (3, 3) or self.root_positions.shape != (F, 3):
            raise ValueError(f"Motion: rotations {self.rotations.shape}, root {self.root_positions.shape}")

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])


def forward_kinematics(skeleton: Skeleton, motion: Motion) -> np.ndarray:
    """World transforms of every joint: (F, J, 4, 4) float32.

    G_root = [R_root | root_position]; G_j = G_parent @ [R_j | offset_j].
    Vectorised over frames; a loop over joints (J ~ 25) only.
    """
    R = motion.rotations
    F, J = R.shape[:2]
    if J != skeleton.num_joints:
        raise ValueError(f"motion has {J} joints, skeleton {skeleton.num_joints}")
    off = skeleton.offsets()
    G = np.zeros((F, J, 4, 4), dtype=np.float32)
    G[:, :, 3, 3] = 1.0
    for j in range(J):
        p = skeleton.parents[j]
        if p < 0:
            G[:, j, :3, :3] = R[:, j]
            G[:, j, :3, 3] = motion.root_positions
        else:
            Gp = G[:, p]
            G[:, j, :3, :3] = Gp[:, :3, :3] @ R[:, j]
            G[:, j, :3, 3] = Gp[:, :3, :3] @ off[j] + Gp[:, :3, 3]
    return G


def skinning_transforms(skeleton: Skeleton, world: np.ndarray) -> np.ndarray:
    """S_j = G_j @ inv(G_j_rest) for world transforms (F, J, 4, 4) -> (F, J, 4, 4) float32."""
    world = np.asarray(world)  # also a clip computed per frame chunk (rig2wave.animate.ClipTransforms)
    S = world.copy()
    # inv([I | r]) = [I | -r]  =>  S = [R | t - R r]
    S[..., :3, 3] = world[..., :3, 3] - np.einsum("fjab,jb->fja", world[..., :3, :3], skeleton.rest_positions)
    return S


def rest_motion(skeleton: Skeleton, num_frames: int = 1, fps: float = 30.0) -> Motion:
    """A motion that holds the rest pose."""
    J = skeleton.num_joints
    R = np.broadcast_to(np.eye(3, dtype=np.float32), (num_frames, J, 3, 3)).copy()
    root = np.broadcast_to(skeleton.rest_positions[0], (num_frames, 3)).copy()
    return Motion(R, root, fps, {"source": "rest"})


# --------------------------------------------------------------------------------------
# Drawing, mesh, character
# --------------------------------------------------------------------------------------


@dataclass
class Drawing:
    """A prepared drawing (output of the ``drawing`` stage). All images share one (H, W).

    image: (H, W, 3) uint8 RGB, composited on white, with the drawn contours.
    mask: (H, W) bool foreground.
    image_nc: (H, W, 3) uint8 contour-free image I_nc (contours inpainted, fills kept).
    contour_mask: (H, W) bool pixels detected as contour lines.
    joints2d: canonical joint name -> (2,) float32 pixel (x, y); includes face points.
    hair_front / hair_right: (H, W) bool hair masks S_front_hair and S_right_hair (right view in
    the same framing, see the HLM docs), or None.
    sdi_front / sdi_back: (H, W) bool SDI masks (True = regenerate / dynamic), or None.
    line_color: (3,) uint8 and line_width_px: measured contour style.
    """

    image: np.ndarray
    mask: np.ndarray
    image_nc: np.ndarray
    contour_mask: np.ndarray
    joints2d: dict[str, np.ndarray]
    hair_front: np.ndarray | None = None
    hair_right: np.ndarray | None = None
    sdi_front: np.ndarray | None = None
    sdi_back: np.ndarray | None = None
    line_color: np.ndarray = field(default_factory=lambda: np.zeros(3, np.uint8))
    line_width_px: float = 2.0
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def size(self) -> tuple[int, int]:
        """(H, W)."""
        return tuple(self.mask.shape)  # type: ignore[return-value]


@dataclass
class Mesh:
    """A triangle mesh. vertices: (V, 3) float32 metres; faces: (F, 3) int32, counter-clockwise
    seen from outside (outward normals). ``part``: (V,) uint8 layer label per vertex
    (0 = body, 1 = hair, 2 / 3 = the right / left arm drawn over the body, its own surface in front of
    the torso, see PART_NAMES); a mesh may hold several closed components."""

    vertices: np.ndarray
    faces: np.ndarray
    part: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.vertices = np.asarray(self.vertices, dtype=np.float32)
        self.faces = np.asarray(self.faces, dtype=np.int32)
        if self.part is None:
            self.part = np.zeros(len(self.vertices), np.uint8)
        self.part = np.asarray(self.part, dtype=np.uint8)

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    def face_normals(self) -> np.ndarray:
        v = self.vertices[self.faces]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

    def vertex_normals(self, vertices: np.ndarray | None = None) -> np.ndarray:
        """(V, 3) area-weighted unit vertex normals (optionally for deformed ``vertices``)."""
        vtx = self.vertices if vertices is None else vertices
        v = vtx[self.faces]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        out = np.zeros_like(vtx)
        for k in range(3):
            np.add.at(out, self.faces[:, k], n)
        return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


PART_NAMES = {0: "body", 1: "hair", 2: "right arm in front", 3: "left arm in front"}
#: Mesh part of an arm drawn over the body (reconstruct.limbs), per side.
LIMB_PARTS = {"right": 2, "left": 3}
#: Mesh parts from this one on are arms drawn over the body: the drawing shows their front, never their back, so
#: they take the front texture all round (renderer, preview, GLB).
FIRST_LIMB_PART = min(LIMB_PARTS.values())


@dataclass
class Framing:
    """Map between the drawing's pixels and world space (orthographic front view).

    world_x = (px - origin_px[0]) * metres_per_px, world_y = (origin_px[1] - py) * metres_per_px,
    where origin_px is the pixel at world (0, 0): horizontally the character's centre,
    vertically its lowest foreground pixel (the ground).
    """

    image_size: tuple[int, int]  # (H, W) of the drawing
    origin_px: tuple[float, float]
    metres_per_px: float

    def to_world(self, px: np.ndarray) -> np.ndarray:
        """(..., 2) pixel (x, y) -> (..., 2) world (x, y)."""
        px = np.asarray(px, dtype=np.float64)
        x = (px[..., 0] - self.origin_px[0]) * self.metres_per_px
        y = (self.origin_px[1] - px[..., 1]) * self.metres_per_px
        return np.stack([x, y], axis=-1).astype(np.float32)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2+) world (x, y, ...) -> (..., 2) pixel (x, y)."""
        xy = np.asarray(xy, dtype=np.float64)
        px = xy[..., 0] / self.metres_per_px + self.origin_px[0]
        py = self.origin_px[1] - xy[..., 1] / self.metres_per_px
        return np.stack([px, py], axis=-1).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {"image_size": list(self.image_size), "origin_px": list(self.origin_px),
                "metres_per_px": self.metres_per_px}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Framing":
        return cls(tuple(d["image_size"]), tuple(d["origin_px"]), float(d["metres_per_px"]))


@dataclass
class Character:
    """A rigged, textured character (output of ``build``; saved as character.glb + .json).

    mesh: combined layers (``mesh.part`` labels body/hair), closed components.
    skeleton: canonical joint set (CANONICAL_JOINTS, possibly extended for extra limbs).
    skin_joints: (V, 4) int32 and skin_weights: (V, 4) float32; rows sum to 1, unused slots 0.
    texture_front / texture_back: (H, W, 3) uint8 colour images in the drawing's framing;
    a surface point p takes texture_front at framing.to_pixels(p) when its rest normal faces
    the camera (n_z >= 0) and texture_back there otherwise (the back image is *not* mirrored:
    it is indexed with the same (x, y) as the front).
    sdi_weight: (V,) float32 in [0, 1], the SDI masks back-projected to vertices (1 = regenerate).
    drawing: the prepared Drawing (reference image with contours, I_nc, masks, joints).
    texture_body_front / texture_body_back: (H, W, 3) uint8 or None: the textures of the body layer
    (``mesh.part == 0``), the same rule, with the surfaces the hair hides completed from each part's
    own colours (rig2wave.reconstruct.texture.hidden_surface_textures); None: the body samples
    texture_front / texture_back like every other layer.
    """

    mesh: Mesh
    skeleton: Skeleton
    skin_joints: np.ndarray
    skin_weights: np.ndarray
    texture_front: np.ndarray
    texture_back: np.ndarray
    framing: Framing
    sdi_weight: np.ndarray | None = None
    drawing: Drawing | None = None
    config: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    texture_body_front: np.ndarray | None = None
    texture_body_back: np.ndarray | None = None


def canonical_skeleton_names() -> list[str]:
    return [n for n, _ in CANONICAL_JOINTS]


def canonical_parents(names: list[str] | None = None) -> np.ndarray:
    names = names or canonical_skeleton_names()
    lookup = dict(CANONICAL_JOINTS)
    return np.array([-1 if lookup[n] is None else names.index(lookup[n]) for n in names], np.int32)
