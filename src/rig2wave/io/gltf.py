"""Binary glTF 2.0 (GLB) export and import of a rigged character, optionally animated.

The file holds one skinned, textured mesh and the joint nodes of the skeleton:

* nodes 0..J-1 are the joints (names, rest translations relative to their parent, identity
  rotations, as in domain.Skeleton); node J is the mesh node, which carries the skin.
* the skin's inverseBindMatrices are inv([I | rest_position_j]) = [I | -rest_position_j], so a
  glTF viewer that computes ``global_j @ IBM_j`` gets the domain's skinning transform S_j.
* JOINTS_0 (UNSIGNED_BYTE, or UNSIGNED_SHORT beyond 255 joints) and WEIGHTS_0 (FLOAT) are the
  character's skin_joints / skin_weights.
* the texture is an atlas [texture_front | texture_back] (H, 2W). Each face samples the front half
  when it faces the camera in the rest pose (its vertices' normals have n_z >= 0; the face normal
  decides mixed faces), else the back half, at framing.to_pixels(p) (the back image is indexed
  with the same (x, y), not mirrored). A character with body-layer textures (texture_body_front /
  _back: the surfaces hidden under the hair completed) gets a (2H, 2W) atlas with those as a second
  row, sampled by the body layer (mesh.part 0), as the renderer does.
* **vertex split, in the file only**: a vertex used by both front- and back-facing faces gets one
  copy per side, so that each copy has a single UV. The in-memory mesh stays welded. The extra
  attributes ``_ORIG_INDEX`` (welded vertex index), ``_PART`` (mesh.part) and ``_SDI_WEIGHT`` (all
  FLOAT, exact for integers below 2^24) let ``import_glb`` weld it back exactly.
* with world transforms (F, J, 4, 4), one animation with per-joint translation and rotation
  channels (local TRS: L_j = inv(G_parent) G_j, rotations as unit quaternions xyzw, sign-continuous).
* with ``springs`` (the baked secondary dynamics, ``SpringBoneData``, e.g. rig2wave.dynamics.bake), B more
  joints: nodes J+1..J+B, skin joints J..J+B-1 (chains hanging from skeleton joints, rest frames at the
  segments' rest heads), animated like the skeleton, and the hair/skirt vertices skinned to them; any glTF
  viewer then plays the secondary motion of the frames.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from rig2wave.domain import FIRST_LIMB_PART, Character
from rig2wave.errors import InputError
from rig2wave.io.files import atomic_path

# glTF component types and accessor types
_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_DTYPE = {_FLOAT: np.float32, _UBYTE: np.uint8, _USHORT: np.uint16, _UINT: np.uint32}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def texture_atlas(character: Character, lines: bool = False) -> np.ndarray:
    """(H, 2W, 3) uint8: [texture_front | texture_back]; with ``lines`` the front half is the drawing with
    its drawn lines (drawing.image, same framing) instead of the contour-free texture."""
    front, body = character.texture_front, character.texture_body_front
    d = character.drawing
    if lines and d is not None and d.image.shape[:2] == front.shape[:2]:
        img = d.image[..., :3]
        # the drawing outside its mask is paper: keep the completed texture there
        drawn = np.asarray(d.mask, bool)
        front = np.where(drawn[..., None], img, front)
        if body is not None:  # the body's lines where it is seen, not the hair's over it
            if d.hair_front is not None:
                drawn = drawn & ~np.asarray(d.hair_front, bool)
            body = np.where(drawn[..., None], img, body)
    atlas = np.concatenate([front, character.texture_back], axis=1)
    if body is None or character.texture_body_back is None:
        return atlas
    return np.concatenate([atlas, np.concatenate([body, character.texture_body_back], axis=1)], axis=0)


def outline_hull(character: Character, normals: np.ndarray, width_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The inverted hull of the outline: rest vertices pushed out along their normals by ``width_m`` metres
    (V, 3) float32, and the faces with reversed winding (F, 3), so that back-face culling draws only the
    rim around the silhouette (and creases), in the line colour, without shaders."""
    pos = (character.mesh.vertices + width_m * normals).astype(np.float32)
    return pos, character.mesh.faces[:, ::-1].copy()


def split_by_side(character: Character, normals: np.ndarray | None = None):
    """The file's vertex split (``normals``: (V, 3) rest vertex normals, computed when not given).

    Returns (orig (V',) int64 welded index of each exported vertex, side (V',) int8 0 front / 1 back,
    faces (F, 3) int64 into the exported vertices)."""
    mesh = character.mesh
    n_z = (mesh.vertex_normals() if normals is None else normals)[:, 2]
    vside = ((n_z < 0) & (mesh.part < FIRST_LIMB_PART)).astype(np.int64)  # 1 = back; arms drawn over the body: front all round
    fs = vside[mesh.faces]
    face_side = np.where(fs.min(axis=1) == fs.max(axis=1), fs[:, 0], (mesh.face_normals()[:, 2] < 0).astype(np.int64))
    key = mesh.faces.astype(np.int64) * 2 + face_side[:, None]
    uniq, inv = np.unique(key.ravel(), return_inverse=True)
    return uniq // 2, (uniq % 2).astype(np.int8), inv.reshape(-1, 3)


def _uv(character: Character, p: np.ndarray, side: np.ndarray, part: np.ndarray) -> np.ndarray:
    H, W = character.texture_front.shape[:2]
    px = character.framing.to_pixels(p).astype(np.float64)
    u = ((px[:, 0] + 0.5) / W + side) * 0.5
    v = (px[:, 1] + 0.5) / H
    if character.texture_body_front is not None and character.texture_body_back is not None:
        v = (v + (np.asarray(part) == 0)) * 0.5  # the body layer samples the second row
    return np.stack([u, v], axis=1).astype(np.float32)


class SpringBoneData(Protocol):
    """Extra skin bones (rig2wave.dynamics.bake.SpringBones). names: B; parent: (B,) index into the
    combined joints (skeleton 0..J-1, these J..J+B-1), parents before children; rest_head: (B, 3) rest
    origins (identity rest rotation); skin_joints (V, 4) combined indices / skin_weights (V, 4) for all
    vertices; world(frames: slice) -> (f, B, 4, 4) world transforms."""

    names: list[str]
    parent: np.ndarray
    rest_head: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray

    def world(self, frames: slice) -> np.ndarray: ...


def _local_chunk(parents: np.ndarray, world: np.ndarray, parent_world: np.ndarray | None = None):
    """Local translations and unit quaternions xyzw of (f, J, 4, 4) world transforms; ``parent_world``
    (f, P, 4, 4) supplies parents with index >= 0 when given (else ``world`` itself)."""
    from scipy.spatial.transform import Rotation

    world = np.asarray(world, np.float64)
    f, J = world.shape[:2]
    local = world.copy()
    has = parents >= 0
    pw = world if parent_world is None else np.asarray(parent_world, np.float64)
    local[:, has] = np.linalg.inv(pw[:, parents[has]]) @ world[:, has]
    q = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(f, J, 4)
    return local[..., :3, 3].astype(np.float32), q


def _continuous(q: np.ndarray, prev: np.ndarray | None = None) -> np.ndarray:
    """Quaternions (f, J, 4) with signs flipped for continuity over time (and with ``prev`` (J, 4), the
    last of the previous chunk), so viewers' slerp takes the short way."""
    for i in range(len(q)):
        last = prev if i == 0 else q[i - 1]
        if last is not None:
            q[i, (q[i] * last).sum(axis=1) < 0] *= -1
    return q


def local_trs(parents: np.ndarray, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, J, 4, 4) world transforms -> local translations (F, J, 3) and quaternions xyzw (F, J, 4)."""
    t, q = _local_chunk(parents, world)
    return t, _continuous(q).astype(np.float32)


def trs_chunks(parents: np.ndarray, world: np.ndarray, springs: SpringBoneData | None = None, chunk: int = 256):
    """Local translations (f, J + B, 3) and quaternions xyzw (f, J + B, 4) float32 of the skeleton (and the
    spring bones) in frame chunks: yields (slice, t, q); quaternions sign-continuous across chunks, so the
    concatenated chunks equal :func:`local_trs` of the whole clip (no (F, J + B, ...) array is held)."""
    F, J = world.shape[:2]
    prev_skel = prev_spring = None
    for f0 in range(0, F, chunk):
        sl = slice(f0, min(F, f0 + chunk))
        W = np.asarray(world[sl], np.float64)
        t, q = _local_chunk(parents, W)
        q = _continuous(q, prev_skel)
        prev_skel = q[-1].copy()
        q = q.astype(np.float32)
        if springs is not None:
            G = springs.world(sl)
            ts, qs = _local_chunk(np.asarray(springs.parent), G, np.concatenate([W, G], axis=1))
            qs = _continuous(qs, prev_spring).astype(np.float32)
            prev_spring = qs[-1].astype(np.float64)
            t, q = np.concatenate([t, ts], axis=1), np.concatenate([q, qs], axis=1)
        yield sl, t, q


class _Blob:
    """Collects buffer views and accessors for one GLB binary chunk."""

    def __init__(self, gltf) -> None:
        self.gltf = gltf
        self.data = io.BytesIO()

    def view(self, raw: bytes, target: int | None = None) -> int:
        import pygltflib as g

        pad = (-self.data.tell()) % 4
        self.data.write(b"\0" * pad)
        off = self.data.tell()
        self.data.write(raw)
        self.gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=off, byteLength=len(raw), target=target))
        return len(self.gltf.bufferViews) - 1

    def accessor(self, arr: np.ndarray, ctype: int, atype: str, target: int | None = None,
                 minmax: bool = False) -> int:
        import pygltflib as g

        arr = np.ascontiguousarray(arr, dtype=_DTYPE[ctype])
        bv = self.view(arr.tobytes(), target)
        flat = arr.reshape(len(arr), -1)
        acc = g.Accessor(bufferView=bv, componentType=ctype, count=len(arr), type=atype)
        if minmax:
            acc.min = flat.min(axis=0).tolist()
            acc.max = flat.max(axis=0).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def export_glb(character: Character, path: str | Path, world_transforms: np.ndarray | None = None,
               fps: float = 30.0, bone_names: str = "rig2wave", springs: SpringBoneData | None = None,
               lines: bool = False, outline: float = 0.0) -> Path:
    """Write ``character`` as a skinned GLB at ``path`` (atomically); animated when
    ``world_transforms`` (F, J, 4, 4) float, metres, are given, sampled at ``fps`` (an array, or any object
    with ``shape`` read by frame slices, such as ``rig2wave.animate.ClipTransforms``: it is read in chunks). ``bone_names``:
    "rig2wave" (canonical joint names) or "mixamo" (rig2wave.io.bone_names); ``springs`` adds the baked
    secondary-dynamics bones (needs ``world_transforms``); ``lines``: the drawing's lines in the texture;
    ``outline`` > 0: a second primitive, the inverted hull (``outline_hull``) in the drawing's line colour,
    ``outline`` x half the drawing's line width wide (same skin, unlit, culled front faces)."""
    from rig2wave.io.bone_names import bone_names as _bone_names

    import pygltflib as g
    from PIL import Image

    mesh, skel = character.mesh, character.skeleton
    J = skel.num_joints
    if world_transforms is not None:
        if not hasattr(world_transforms, "shape"):  # else an array, or any (F, J, 4, 4) read by frame slices
            world_transforms = np.asarray(world_transforms)
        shape = tuple(world_transforms.shape)
        if len(shape) != 4 or shape[1:] != (J, 4, 4) or shape[0] == 0:
            raise InputError(f"world transforms have shape {shape}; expected (F, {J}, 4, 4)")
        if not all(np.isfinite(world_transforms[f0:f0 + 256]).all() for f0 in range(0, shape[0], 256)):
            raise InputError("world transforms contain NaN or infinite values; check the motion")
    if springs is not None and world_transforms is None:
        raise InputError("spring bones need the clip's world transforms; pass world_transforms too")
    B = 0 if springs is None else len(springs.names)
    skin_j = character.skin_joints if springs is None else springs.skin_joints
    skin_w = character.skin_weights if springs is None else springs.skin_weights
    normals = mesh.vertex_normals()
    orig, side, faces = split_by_side(character, normals)
    pos = mesh.vertices[orig]
    gl = g.GLTF2(asset=g.Asset(version="2.0", generator="rig2wave"))
    gl.extensionsUsed = ["KHR_materials_unlit"]
    blob = _Blob(gl)
    jt = _UBYTE if J + B <= 256 else _USHORT
    sdi = character.sdi_weight if character.sdi_weight is not None else np.zeros(mesh.num_vertices, np.float32)
    attrs = g.Attributes(
        POSITION=blob.accessor(pos, _FLOAT, "VEC3", _ARRAY_BUFFER, minmax=True),
        NORMAL=blob.accessor(normals[orig], _FLOAT, "VEC3", _ARRAY_BUFFER),
        TEXCOORD_0=blob.accessor(_uv(character, pos, side, mesh.part[orig]), _FLOAT, "VEC2", _ARRAY_BUFFER),
        JOINTS_0=blob.accessor(skin_j[orig], jt, "VEC4", _ARRAY_BUFFER),
        WEIGHTS_0=blob.accessor(skin_w[orig], _FLOAT, "VEC4", _ARRAY_BUFFER),
    )
    for name, values in (("_ORIG_INDEX", orig), ("_PART", mesh.part[orig]), ("_SDI_WEIGHT", sdi[orig])):
        setattr(attrs, name, blob.accessor(values.astype(np.float32), _FLOAT, "SCALAR", _ARRAY_BUFFER))
    indices = blob.accessor(faces.reshape(-1), _UINT, "SCALAR", _ELEMENT_ARRAY_BUFFER)

    png = io.BytesIO()
    Image.fromarray(texture_atlas(character, lines)).save(png, format="PNG", compress_level=6)
    gl.images = [g.Image(bufferView=blob.view(png.getvalue()), mimeType="image/png", name="atlas_front_back")]
    gl.samplers = [g.Sampler(magFilter=9729, minFilter=9729, wrapS=33071, wrapT=33071)]
    gl.textures = [g.Texture(sampler=0, source=0)]
    gl.materials = [g.Material(
        name="drawing", doubleSided=False, extensions={"KHR_materials_unlit": {}},
        pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorTexture=g.TextureInfo(index=0),
                                                    metallicFactor=0.0, roughnessFactor=1.0))]
    prims = [g.Primitive(attributes=attrs, indices=indices, material=0)]
    if outline > 0:
        d = character.drawing
        colour = np.asarray(d.line_color if d is not None else (0, 0, 0), np.float64)[:3] / 255.0
        width_px = float(d.line_width_px) if d is not None else 2.0
        hull, hull_faces = outline_hull(character, normals, outline * 0.5 * width_px * character.framing.metres_per_px)
        gl.materials.append(g.Material(
            name="outline", doubleSided=False, extensions={"KHR_materials_unlit": {}},
            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=[*(colour ** 2.2).tolist(), 1.0],
                                                        metallicFactor=0.0, roughnessFactor=1.0)))
        prims.append(g.Primitive(attributes=g.Attributes(
            POSITION=blob.accessor(hull, _FLOAT, "VEC3", _ARRAY_BUFFER, minmax=True),
            NORMAL=blob.accessor(-normals, _FLOAT, "VEC3", _ARRAY_BUFFER),
            JOINTS_0=blob.accessor(skin_j, jt, "VEC4", _ARRAY_BUFFER),
            WEIGHTS_0=blob.accessor(skin_w, _FLOAT, "VEC4", _ARRAY_BUFFER)),
            indices=blob.accessor(hull_faces.reshape(-1), _UINT, "SCALAR", _ELEMENT_ARRAY_BUFFER), material=1))
    gl.meshes = [g.Mesh(name="character", primitives=prims)]

    offsets = skel.offsets()
    # combined joint c (skeleton 0..J-1, spring bones J..J+B-1) is node c for c < J and node c + 1 after
    # the mesh node J
    sparent = np.zeros(0, np.int64) if springs is None else np.asarray(springs.parent, np.int64)
    node_of = lambda c: int(c) if c < J else int(c) + 1  # noqa: E731
    spring_children = {int(c): [node_of(J + i) for i in np.nonzero(sparent == c)[0]] for c in np.unique(sparent)}
    for j, name in enumerate(_bone_names(skel.names, bone_names)):
        gl.nodes.append(g.Node(name=name, translation=offsets[j].astype(float).tolist(),
                               children=skel.children(j) + spring_children.get(j, [])))
    gl.nodes.append(g.Node(name="character_mesh", mesh=0, skin=0))
    rest_all = skel.rest_positions.astype(np.float64)
    if springs is not None:
        rest_all = np.concatenate([rest_all, np.asarray(springs.rest_head, np.float64)])
        for i, name in enumerate(springs.names):
            off = rest_all[J + i] - rest_all[sparent[i]]
            gl.nodes.append(g.Node(name=name, translation=off.tolist(), children=spring_children.get(J + i, [])))
    ibm = np.tile(np.eye(4, dtype=np.float32), (J + B, 1, 1))
    ibm[:, :3, 3] = -rest_all
    gl.skins = [g.Skin(name="skeleton", joints=[node_of(c) for c in range(J + B)], skeleton=0,
                       inverseBindMatrices=blob.accessor(ibm.transpose(0, 2, 1).reshape(J + B, 16), _FLOAT, "MAT4"))]
    roots = [j for j in range(J) if skel.parents[j] < 0]
    gl.scenes = [g.Scene(name="character", nodes=roots + [J])]
    gl.scene = 0

    anim = None
    if world_transforms is not None:
        F = len(world_transforms)
        times = (np.arange(F) / float(fps)).astype(np.float32)
        tin = blob.accessor(times, _FLOAT, "SCALAR", minmax=True)
        # the keyframes are not assembled in memory: their buffer views are laid out here (joint j:
        # translations then rotations, F x 12 and F x 16 bytes) and filled chunk by chunk in the file
        start = blob.data.tell() + (-blob.data.tell()) % 4
        offset, samplers, channels, views = start, [], [], []
        for j in range(J + B):
            for prop, atype, size in (("translation", "VEC3", 12), ("rotation", "VEC4", 16)):
                gl.bufferViews.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=F * size))
                gl.accessors.append(g.Accessor(bufferView=len(gl.bufferViews) - 1, componentType=_FLOAT, count=F,
                                               type=atype))
                samplers.append(g.AnimationSampler(input=tin, output=len(gl.accessors) - 1, interpolation="LINEAR"))
                channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                                   target=g.AnimationChannelTarget(node=node_of(j), path=prop)))
                views.append(offset)
                offset += F * size
        gl.animations = [g.Animation(name="motion", samplers=samplers, channels=channels)]
        anim = (start, offset, np.asarray(views, np.int64).reshape(J + B, 2))
    head = blob.data.getvalue()
    total = len(head) + (-len(head)) % 4 if anim is None else anim[1]
    gl.buffers = [g.Buffer(byteLength=total)]
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(_glb_header(gl, total))
        bin0 = fh.tell()
        fh.write(head + b"\0" * ((anim[0] if anim else total) - len(head)))
        if anim is not None:
            views = anim[2]
            for sl, t, q in trs_chunks(skel.parents, world_transforms, springs):
                for j in range(J + B):
                    fh.seek(bin0 + int(views[j, 0]) + sl.start * 12)
                    fh.write(np.ascontiguousarray(t[:, j]).tobytes())
                    fh.seek(bin0 + int(views[j, 1]) + sl.start * 16)
                    fh.write(np.ascontiguousarray(q[:, j]).tobytes())
            fh.seek(bin0 + total)
    return Path(path)


def _glb_header(gl, bin_length: int) -> bytes:
    """The GLB header, the JSON chunk (pygltflib's compact JSON, space-padded to 4 bytes) and the BIN chunk
    header for a binary chunk of ``bin_length`` bytes (a multiple of 4) that follows: the layout
    ``GLTF2.save_binary`` writes, without holding the binary chunk in memory."""
    import struct

    js = gl.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8")
    js += b" " * (-(12 + len(js)) % 4)
    return (b"glTF" + struct.pack("<II", 2, 12 + 8 + len(js) + 8 + bin_length) + struct.pack("<I", len(js)) + b"JSON"
            + js + struct.pack("<I", bin_length) + b"BIN\0")


@dataclass
class ImportedGlb:
    """What import_glb reads back. File-level arrays (after the seam split) and welded ones.

    positions (V', 3), faces (F, 3) into them, texcoords (V', 2), orig_index (V',);
    vertices (V, 3), welded_faces (F, 3), part (V,), sdi_weight (V,), skin_joints (V, 4) int32,
    skin_weights (V, 4) float32; names, parents (J,), translations (J, 3), rotations (J, 4) xyzw,
    inverse_bind (J, 4, 4); texture (H, 2W, 3); times (F,), anim_translations (F, J, 3) and
    anim_rotations (F, J, 4) (empty when the file has no animation)."""

    positions: np.ndarray
    faces: np.ndarray
    texcoords: np.ndarray
    orig_index: np.ndarray
    vertices: np.ndarray
    welded_faces: np.ndarray
    part: np.ndarray
    sdi_weight: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray
    names: list[str]
    parents: np.ndarray
    translations: np.ndarray
    rotations: np.ndarray
    inverse_bind: np.ndarray
    texture: np.ndarray
    times: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    anim_translations: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3), np.float32))
    anim_rotations: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 4), np.float32))

    def global_rest(self) -> np.ndarray:
        """(J, 4, 4) float64 global node transforms from the file's rest TRS."""
        from scipy.spatial.transform import Rotation

        J = len(self.names)
        G = np.zeros((J, 4, 4))
        for j in range(J):
            L = np.eye(4)
            L[:3, :3] = Rotation.from_quat(self.rotations[j].astype(np.float64)).as_matrix()
            L[:3, 3] = self.translations[j]
            G[j] = L if self.parents[j] < 0 else G[self.parents[j]] @ L
        return G


    def skin_matrices(self, frame: int) -> np.ndarray:
        """(J', 4, 4) float64 skinning matrices global_j @ inverse_bind_j of animation frame ``frame``
        (J' = every joint of the skin, spring bones included), as a glTF viewer computes them."""
        from scipy.spatial.transform import Rotation

        J = len(self.names)
        L = np.tile(np.eye(4), (J, 1, 1))
        L[:, :3, :3] = Rotation.from_quat(self.anim_rotations[frame].astype(np.float64)).as_matrix()
        L[:, :3, 3] = self.anim_translations[frame]
        G = np.zeros((J, 4, 4))
        for j in range(J):  # parents come before their children
            G[j] = L[j] if self.parents[j] < 0 else G[self.parents[j]] @ L[j]
        return G @ self.inverse_bind


def _read_glb(path: Path) -> tuple[dict, bytes]:
    """The JSON and binary chunks of a GLB, parsed with the json module (pygltflib's dataclass decoding
    takes seconds on files with thousands of accessors)."""
    import json
    import struct

    raw = path.read_bytes()
    magic, version, length = struct.unpack_from("<III", raw, 0)
    if magic != 0x46546C67 or version != 2 or length > len(raw):
        raise ValueError("no GLB 2.0 header")
    jlen, jtype = struct.unpack_from("<II", raw, 12)
    if jtype != 0x4E4F534A:
        raise ValueError("first chunk is not JSON")
    gl = json.loads(raw[20:20 + jlen])
    blob = b""
    if 20 + jlen + 8 <= len(raw):
        blen, _ = struct.unpack_from("<II", raw, 20 + jlen)
        blob = raw[28 + jlen:28 + jlen + blen]
    return gl, blob


def import_glb(path: str | Path) -> ImportedGlb:
    """Read a GLB written by export_glb (InputError for unreadable or foreign files)."""
    from PIL import Image

    path = Path(path)
    try:
        gl, blob = _read_glb(path)
        prim = gl["meshes"][0]["primitives"][0]
        skin = gl["skins"][0]
        nodes_all = gl["nodes"]
    except Exception as exc:  # foreign/corrupt files fail in assorted ways
        raise InputError(f"'{path}' is not a readable rig2wave GLB ({exc}); re-export it with rig2wave build") from None

    def read(i: int) -> np.ndarray:
        acc = gl["accessors"][i]
        bv = gl["bufferViews"][acc["bufferView"]]
        n = _NCOMP[acc["type"]]
        dt = np.dtype(_DTYPE[acc["componentType"]])
        start = bv.get("byteOffset", 0) + acc.get("byteOffset", 0)
        arr = np.frombuffer(blob, dtype=dt, count=acc["count"] * n, offset=start)
        return arr.reshape(acc["count"], n) if n > 1 else arr.copy()

    a = prim["attributes"]
    orig = a.get("_ORIG_INDEX")
    if orig is None:
        raise InputError(f"'{path}' lacks rig2wave's _ORIG_INDEX attribute; it was not written by rig2wave")
    positions = read(a["POSITION"]).copy()
    faces = read(prim["indices"]).astype(np.int64).reshape(-1, 3)
    orig_index = read(orig).astype(np.int64)
    V = int(orig_index.max()) + 1
    first = np.unique(orig_index, return_index=True)[1]

    def weld(x):
        return x[first]

    joints_nodes = list(skin["joints"])
    joint_of = {n: j for j, n in enumerate(joints_nodes)}
    node_parent = {c: i for i, n in enumerate(nodes_all) for c in n.get("children", [])}
    parents = np.array([joint_of[node_parent[n]] if n in node_parent else -1 for n in joints_nodes], np.int32)
    nodes = [nodes_all[n] for n in joints_nodes]
    ibm = read(skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1).copy()
    bv = gl["bufferViews"][gl["images"][0]["bufferView"]]
    off = bv.get("byteOffset", 0)
    texture = np.asarray(Image.open(io.BytesIO(blob[off:off + bv["byteLength"]])).convert("RGB"))
    out = ImportedGlb(
        positions=positions, faces=faces, texcoords=read(a["TEXCOORD_0"]).copy(), orig_index=orig_index,
        vertices=weld(positions), welded_faces=orig_index[faces], part=weld(read(a["_PART"])).astype(np.uint8),
        sdi_weight=weld(read(a["_SDI_WEIGHT"])), skin_joints=weld(read(a["JOINTS_0"])).astype(np.int32),
        skin_weights=weld(read(a["WEIGHTS_0"])).copy(), names=[n.get("name", "") for n in nodes], parents=parents,
        translations=np.array([n.get("translation", [0, 0, 0]) for n in nodes], np.float32),
        rotations=np.array([n.get("rotation", [0, 0, 0, 1]) for n in nodes], np.float32),
        inverse_bind=ibm, texture=texture)
    if len(out.vertices) != V:
        raise InputError(f"'{path}': _ORIG_INDEX skips welded vertices; the file is damaged, re-export it")
    if gl.get("animations"):
        anim = gl["animations"][0]
        J = len(joints_nodes)
        F = gl["accessors"][anim["samplers"][0]["input"]]["count"]
        out.times = read(anim["samplers"][0]["input"])
        out.anim_translations = np.zeros((F, J, 3), np.float32)
        out.anim_rotations = np.tile(np.array([0, 0, 0, 1], np.float32), (F, J, 1))
        for ch in anim["channels"]:
            j = joint_of[ch["target"]["node"]]
            vals = read(anim["samplers"][ch["sampler"]]["output"])
            (out.anim_translations if ch["target"]["path"] == "translation" else out.anim_rotations)[:, j] = vals
    return out
