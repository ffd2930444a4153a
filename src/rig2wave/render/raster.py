"""Headless rasterizer: moderngl on an EGL context (Mesa llvmpipe on the CPU), real depth buffer.

One :class:`Rasterizer` owns one GL context and its framebuffer and is reused for every frame.
A draw takes the deformed vertices of one frame and returns per-pixel buffers:

* ``color`` (H, W, 3) uint8 — the texture rule of :class:`rig2wave.domain.Character`: the front
  texture where the *rest* normal faces the camera (n_z >= 0; everywhere on an arm drawn over the body, parts >= 2,
  whose back the drawing does not show but whose front it does), else the back texture, both indexed
  by the *rest* position through ``character.framing``; the body layer (part 0) samples the body's
  own pair (``texture_body_front`` / ``_back``, the surfaces hidden under the hair completed) when
  the character has them; evaluated per fragment from the interpolated Framing pixel of the rest
  position and the rest normal's z (one look-up in a 2 x 2 atlas: front | back over body front |
  body back).
  Background is ``background`` (default white).
* ``alpha`` (H, W) bool; ``depth`` (H, W) float32 camera-space metres, +inf on the background;
  ``normal`` (H, W, 3) float32 camera-space unit *face* normal of the visible triangle (outward,
  from the counter-clockwise winding; flat per triangle, computed on the GPU from the deformed
  positions, so no per-frame normal computation is needed on the CPU);
  ``part`` (H, W) int16 ``mesh.part``, -1 background; ``face_id`` (H, W) int32, -1 background;
  ``attr`` (H, W) float32 a per-vertex scalar (e.g. ``character.sdi_weight``), 0 background;
  ``line`` (H, W) float32 the line texture (``set_lines``: the drawing's interior lines) sampled like
  the front texture on the front-facing rest surface (the atlas's alpha, filtered once per render scale as a
  trilinear mipmap would sample it: :func:`line_level`), faded out towards grazing rest normals
  (n_z 0.35 -> 0.1, where the projected drawing smears), 0 elsewhere and on the background;
  ``edges`` (H, W) uint8 bit flags of the line edges between 4-neighbours, computed by a second GL pass
  over the first one's targets (``set_edges``: the thresholds; the same rules as
  ``rig2wave.style.edge_map`` on the depth / normal / part buffers, which then need not be read back):
  EDGE_INNER on the nearer pixel of an occlusion / crease / layer pair, EDGE_SIL_IN and EDGE_SIL_OUT on
  the character's and the background's side of the silhouette.

:func:`reference_render` is a slow numpy rasteriser with the same conventions (pixel centres, depth
test, attribute interpolation) used by the tests to check the fast path on tiny scenes.
"""

from __future__ import annotations

import cv2
import numpy as np

from rig2wave.domain import FIRST_LIMB_PART
from rig2wave.errors import ConfigError, MissingDependencyError, Rig2WaveError
from rig2wave.render.camera import Camera

BUFFERS = ("color", "alpha", "depth", "normal", "part", "face_id", "attr", "line")

#: The line buffer of a colour-target alpha code: 0 off the character, (code - 1) / 254 on it.
_LINE_OF_CODE = np.where(np.arange(256) > 0, (np.arange(256, dtype=np.float32) - 1.0) * np.float32(1.0 / 254.0),
                         np.float32(0.0)).astype(np.float32)

_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))

# The edge pass's pair bits (1, 2: an inner edge with the right neighbour, this pixel its front; 4, 8: the same with
# the pixel below) -> EDGE_INNER of this pixel, of its right neighbour, of the pixel below it.
_BITS = np.arange(256)
_PAIR_SELF = (((_BITS & 3) == 3) | ((_BITS & 12) == 12)).astype(np.uint8)
_PAIR_RIGHT = ((_BITS & 3) == 1).astype(np.uint8)
_PAIR_BELOW = ((_BITS & 12) == 4).astype(np.uint8)

#: Buffers drawn only when asked for (``edges``: after ``set_edges``).
EXTRA_BUFFERS = ("edges",)

#: Bits of the ``edges`` buffer.
EDGE_INNER, EDGE_SIL_IN, EDGE_SIL_OUT = 1, 2, 4

#: Most joints the GPU skinning path takes (uniform arrays); larger skeletons skin on the CPU.
MAX_GPU_JOINTS = 64

#: Most influences per vertex the GPU skinning path takes (two ivec4 / vec4 attributes).
MAX_INFLUENCES = 8

#: Tags of the packed target (8 bits; 0 = cleared): draws MAX_TAG apart share one, so the target is cleared
#: once every MAX_TAG draws.
MAX_TAG = 255

#: Parts the packed target holds (part + 1 in 8 bits).
MAX_PARTS = 255

#: Vertex positions: given per frame, or skinned in the vertex shader (LBS / DQS).
MODES = {"given": 0, "lbs": 1, "dqs": 2}

# One source, specialised per (MODE, GEOM, NORMAL, LINE, FACE) with #defines, so each draw runs only the
# work its buffers need. llvmpipe's cost grows with every varying and, steeply, with a third render
# target (about 3x the fragment cost of two at 500x500), so everything but the face id is packed
# into two targets: RGBA8 (colour, alpha = coverage code of the line buffer) and RGBA32UI (depth and
# attr as float bits, the face normal as 3 x snorm16, part + 1 in bits 16-23 of the last word and the draw's tag
# in bits 24-31: the edge pass takes a pixel of another tag as background, so the packed target needs no clearing).
_VERT = """
uniform mat4 u_view;
uniform mat4 u_proj;
uniform vec2 u_origin_px;     // Framing.origin_px
uniform float u_metres_per_px;
#if MODE == 1
uniform mat4 u_S[%(J)d];      // skinning transforms S_j
#elif MODE == 2
uniform vec4 u_qr[%(J)d];     // dual quaternions: real parts (w, x, y, z)
uniform vec4 u_qd[%(J)d];     // dual parts
#endif
in vec3 in_pos;
in vec3 in_rest;
in vec3 in_rest_normal;
in float in_part;
in float in_attr;
in ivec4 in_joints;           // influences sorted by decreasing weight: the 4 strongest
in vec4 in_weights;
in ivec4 in_joints2;          // and the next 4 (a simplified render mesh's vertices average several)
in vec4 in_weights2;
in vec3 in_offset;            // per-frame displacement added after skinning (secondary dynamics)
out vec2 v_px;                // Framing.to_pixels(rest position)
out float v_side;             // rest normal z: front texture where >= 0
flat out float v_row;         // atlas row: 1 = the body's own textures (part 0), 0 = the others
#if GEOM
out vec3 v_cam;
flat out float v_part;
out float v_attr;
#endif
vec3 skinned() {
#if MODE == 1
    mat4 M = in_weights.x * u_S[in_joints.x] + in_weights.y * u_S[in_joints.y]
           + in_weights.z * u_S[in_joints.z] + in_weights.w * u_S[in_joints.w]
           + in_weights2.x * u_S[in_joints2.x] + in_weights2.y * u_S[in_joints2.y]
           + in_weights2.z * u_S[in_joints2.z] + in_weights2.w * u_S[in_joints2.w];
    return (M * vec4(in_rest, 1.0)).xyz + in_offset;
#elif MODE == 2
    vec4 r0 = u_qr[in_joints.x];
    vec4 br = vec4(0.0), bd = vec4(0.0);
    for (int k = 0; k < 8; k++) {
        int jk = k < 4 ? in_joints[k] : in_joints2[k - 4];
        float wk = k < 4 ? in_weights[k] : in_weights2[k - 4];
        vec4 qr = u_qr[jk];
        float s = dot(qr, r0) < 0.0 ? -wk : wk;
        br += s * qr;
        bd += s * u_qd[jk];
    }
    float n = length(br);
    br /= n;
    bd /= n;
    vec3 t = 2.0 * (br.x * bd.yzw - bd.x * br.yzw + cross(br.yzw, bd.yzw));
    return in_rest + 2.0 * cross(br.yzw, cross(br.yzw, in_rest) + br.x * in_rest) + t + in_offset;
#else
    return in_pos;
#endif
}
void main() {
    vec4 cam = u_view * vec4(skinned(), 1.0);
    v_px = vec2(in_rest.x / u_metres_per_px + u_origin_px.x, u_origin_px.y - in_rest.y / u_metres_per_px);
    v_side = in_part >= %(LIMB).1f ? abs(in_rest_normal.z) : in_rest_normal.z;  // arms drawn over the body: front all round
    v_row = in_part == 0.0 ? 1.0 : 0.0;
#if GEOM
    v_cam = cam.xyz;
    v_part = in_part;
    v_attr = in_attr;
#endif
    gl_Position = u_proj * cam;
}
"""

_FRAG = """
uniform sampler2D u_atlas;    // [front | back] over [body front | body back], (2W, 2H); alpha: the line coverage
                              // on the front halves (prefiltered to the render's scale), 0 on the back ones
uniform vec2 u_tex_size;      // (W, H) of one texture
in vec2 v_px;
in float v_side;
flat in float v_row;
#if GEOM
in vec3 v_cam;
flat in float v_part;
in float v_attr;
#endif
layout(location = 0) out vec4 out_color;   // rgb, alpha = (1 + 254 line) / 255 (0 = background)
#if GEOM
layout(location = 1) out uvec4 out_geom;   // depth bits, attr bits, snorm16 (nx, ny), snorm16 nz | part + 1 | tag
uniform uint u_tag;           // 1..MAX_TAG, a new one per draw (Rasterizer._tag)
#endif
#if FACE
layout(location = 2) out vec4 out_face;    // face id
#endif
uint snorm16(float x) {
    return uint(int(round(clamp(x, -1.0, 1.0) * 32767.0))) & 0xFFFFu;
}
void main() {
    // clamp to the texel centres of one half (= CLAMP_TO_EDGE per texture, no bleeding across halves)
    vec2 px = clamp(v_px, vec2(0.0), u_tex_size - 1.0);
    px += vec2(v_side >= 0.0 ? 0.0 : u_tex_size.x, v_row * u_tex_size.y);
    vec4 texel = texture(u_atlas, (px + 0.5) / (2.0 * u_tex_size));
    float code = 1.0;
#if LINE
    // the line where the rest surface faces the camera (v_side >= 0.1: the front halves, whose alpha it is)
    code += 254.0 * texel.a * smoothstep(0.1, 0.35, v_side);
#endif
    out_color = vec4(texel.rgb, code / 255.0);
#if GEOM
    vec3 n = vec3(0.0);
#if NORMAL
    // exact face normal of the drawn triangle (v_cam is planar over it); outward by the CCW winding
    n = normalize(cross(dFdx(v_cam), dFdy(v_cam)));
    n = gl_FrontFacing ? n : -n;
#endif
    out_geom = uvec4(floatBitsToUint(-v_cam.z), floatBitsToUint(v_attr), snorm16(n.x) | (snorm16(n.y) << 16),
                     snorm16(n.z) | (uint(int(v_part) + 1) << 16) | (u_tag << 24));
#endif
#if FACE
    out_face = vec4(float(gl_PrimitiveID));
#endif
}
"""

# The edge pass: one fragment per pixel of the character's box (+1), reading the first pass's targets.
# Bit-exact with rig2wave.style.edge_map in float32 (same decode, same operation order).
_EDGE_VERT = """
#version 330
void main() {  // one triangle covering the viewport
    // at the far plane: with the depth test GREATER against the first pass's depth buffer, only the
    // character's pixels run the fragment shader (the background's side of the silhouette is dilated on the CPU)
    gl_Position = vec4(gl_VertexID == 1 ? 3.0 : -1.0, gl_VertexID == 2 ? 3.0 : -1.0, 1.0, 1.0);
}
"""

_EDGE_FRAG = """
#version 330
uniform usampler2D u_geom;    // packed target: depth bits, attr bits, snorm16 normal, part + 1, tag
uniform uint u_tag;           // the tag of the draw the pass reads: other tags (earlier draws, the clear's 0) are background
uniform ivec2 u_size;
uniform float u_jump;         // occlusion: depth difference > u_jump metres
uniform float u_cos;          // crease: n_p . n_q < u_cos
uniform float u_inv;          // float32(1 / 32767), the snorm16 decode of Rasterizer._read
uniform int u_kinds;          // 1 occlusion, 2 creases, 4 parts
out uint out_edge;            // bits 0, 1: an inner edge with the right neighbour, p its front pixel; 2, 3: the same
                              // with the image row below (each pair once: Rasterizer._edges flags the front pixel)
vec3 normal(uvec4 g) {
    ivec3 s = ivec3(int(g.z << 16) >> 16, int(g.z) >> 16, int(g.w << 16) >> 16);
    return max(vec3(s) * u_inv, vec3(-1.0));
}
uint pair(uvec4 gp, vec3 np_, ivec2 q) {
    // 1 | 2 (p is the front pixel: nearer or as near, edge_map's a_front = depth_a <= depth_b) for an inner edge
    // between the character pixel p and q; 0 when q is outside the image or on the background
    if (q != clamp(q, ivec2(0), u_size - 1)) return 0u;
    uvec4 gq = texelFetch(u_geom, q, 0);
    if ((gq.w >> 24) != u_tag) return 0u;
    float dp = uintBitsToFloat(gp.x), dq = uintBitsToFloat(gq.x);
    bool inner = (u_kinds & 1) != 0 && abs(dp - dq) > u_jump;
    if ((u_kinds & 2) != 0) {
        vec3 nq = normal(gq);
        float dot3 = np_.x * nq.x;
        dot3 += np_.y * nq.y;
        dot3 += np_.z * nq.z;
        inner = inner || dot3 < u_cos;
    }
    inner = inner || ((u_kinds & 4) != 0 && (gp.w >> 16) != (gq.w >> 16));
    return inner ? (dp <= dq ? 3u : 1u) : 0u;
}
void main() {  // on the character's pixels only (the depth test)
    ivec2 p = ivec2(gl_FragCoord.xy);
    uvec4 gp = texelFetch(u_geom, p, 0);
    vec3 np_ = normal(gp);
    out_edge = pair(gp, np_, p + ivec2(1, 0)) | (pair(gp, np_, p + ivec2(0, -1)) << 2);  // right; below (GL y - 1)
}
"""


def _moderngl():
    try:
        import moderngl
    except ImportError as exc:
        raise MissingDependencyError("moderngl is not installed; pip install moderngl") from exc
    return moderngl


def _variant_for(buffers) -> tuple[int, int, int, int]:
    """(GEOM, NORMAL, LINE, FACE) shader switches for a set of buffers: GEOM = the packed second target
    (depth, attr, normal, part), NORMAL = the face normal in it, LINE = the line texture sampled into
    the colour target's alpha, FACE = a third target with the face id (tests; the slow path)."""
    b = set(buffers)
    face = int("face_id" in b)
    return (int(face or bool({"depth", "attr", "normal", "part", "edges"} & b)), int(bool({"normal", "edges"} & b)),
            int("line" in b), face)


def check_render_size(info: dict, width: int, height: int) -> None:
    """Refuse (ConfigError, one line) a render target larger than the OpenGL driver's limits
    (``info``: moderngl ``Context.info``: GL_MAX_TEXTURE_SIZE, GL_MAX_RENDERBUFFER_SIZE, GL_MAX_VIEWPORT_DIMS)."""
    limits = [int(info.get(k, 1 << 30)) for k in ("GL_MAX_TEXTURE_SIZE", "GL_MAX_RENDERBUFFER_SIZE")]
    vp = info.get("GL_MAX_VIEWPORT_DIMS") or (1 << 30, 1 << 30)
    max_w, max_h = min(limits + [int(vp[0])]), min(limits + [int(vp[1])])
    if width > max_w or height > max_h:
        raise ConfigError(f"animate.size = '{width}x{height}' is larger than this OpenGL driver renders "
                          f"({max_w}x{max_h} at most); choose a smaller --size, e.g. {min(width, max_w)}x"
                          f"{min(height, max_h)}")


class Rasterizer:
    """A reusable headless GL context of size (width, height) pixels.

    ``set_mesh`` uploads the static per-vertex data of a character once; ``render(vertices, camera,
    frame)`` draws one frame; ``render_skinned(S, camera, frame, method)`` skins on the GPU.
    ``texture_filter``: "linear" or "nearest" (exact texel look-up).
    ``cull_back_faces``: skip triangles facing away from the camera (about half the work); the image
    is unchanged for closed, consistently wound meshes (the build's contract), wrong for open ones.
    """

    def __init__(self, width: int, height: int, texture_filter: str = "linear",
                 cull_back_faces: bool = False) -> None:
        mgl = _moderngl()
        self.width, self.height = int(width), int(height)
        try:
            self.ctx = mgl.create_standalone_context(backend="egl")
        except Exception as exc:  # noqa: BLE001 - any EGL failure gets the same advice
            raise Rig2WaveError(
                f"cannot create a headless OpenGL context through EGL ({type(exc).__name__}: {exc}); "
                "install Mesa's EGL and llvmpipe (Debian: apt-get install libegl1 libgl1-mesa-dri) "
                "and check with 'rig2wave env'"
            ) from None
        try:
            check_render_size(self.ctx.info, self.width, self.height)
        except ConfigError:
            self.ctx.release()
            raise
        self._filter = {"linear": mgl.LINEAR, "nearest": mgl.NEAREST}[texture_filter]
        self._triangles = mgl.TRIANGLES
        self.cull_back_faces = bool(cull_back_faces)
        ctx = self.ctx
        size = (self.width, self.height)
        # colour + line code, packed geometry (cleared only for the edge pass: read under the colour target's
        # alpha), face id
        self._targets = [ctx.texture(size, 4, dtype="f1"), ctx.texture(size, 4, dtype="u4"),
                         ctx.texture(size, 1, dtype="f4")]
        self._depth = ctx.depth_renderbuffer(size)
        # Framebuffers with the first 1, 2 or 3 targets: a draw writes (and reads back) only what is asked.
        self._fbos = {n: ctx.framebuffer(color_attachments=self._targets[:n], depth_attachment=self._depth)
                      for n in (1, 2, 3)}
        self._clear_face = ctx.framebuffer(color_attachments=[self._targets[2]])  # face id -1 on the background
        self._edge_target = ctx.texture(size, 1, dtype="u1")  # written (and read) inside the character's box only
        self._edge_fbo = ctx.framebuffer(color_attachments=[self._edge_target], depth_attachment=self._depth)
        self._clear_geom = ctx.framebuffer(color_attachments=[self._targets[1]])  # tag 0: background
        self._edge_prog = None
        self._edge_params: dict | None = None
        # Where the targets may hold drawn pixels, as GL viewports (x, y, w, h), None = nowhere: each draw clears
        # only the previous draw's box (colour + depth; the packed target: every box drawn since the edge pass
        # last cleared it), not the whole frame; everything outside stays the cleared values.
        self._dirty: tuple | None = (0, 0, self.width, self.height)
        self._tag = MAX_TAG  # the packed target's tag of the last draw; the first draw clears it (tag 0) and takes 1
        self._cleared_with = None  # the background colour of the last clear
        self._programs: dict[tuple, object] = {}
        self._vaos: dict[tuple, object] = {}
        self._buffers: list = []
        self._atlas = None
        self._lines = None  # (H, W) float32 line coverage of the front texture's size, None: none
        self._body_lines = None  # the body layer's own, None: _lines
        self._atlas_rgb = None  # (2H, 2W, 3) uint8 of set_textures
        self._atlas_lod = None  # the line filter level the atlas texture holds (None: to be uploaded)
        self._framing = None
        self.render_mesh = None  # set_character's (possibly simplified) copy of the character's mesh
        self.num_vertices = 0
        self.num_joints = 0

    # ------------------------------------------------------------------ setup
    def _program(self, mode: int, variant: tuple[int, int, int, int]):
        key = (mode, variant)
        if key not in self._vaos:
            if key not in self._programs:
                head = (f"#version 330\n#define MODE {mode}\n" +
                        "".join(f"#define {n} {v}\n" for n, v in zip(("GEOM", "NORMAL", "LINE", "FACE"), variant)))
                vert = _VERT % {"J": MAX_GPU_JOINTS, "LIMB": FIRST_LIMB_PART}
                self._programs[key] = self.ctx.program(vertex_shader=head + vert,
                                                       fragment_shader=head + _FRAG)
            prog = self._programs[key]
            self._vaos[key] = self.ctx.vertex_array(
                prog, [(self._vbo_dyn, "3f", "in_pos"),
                       (self._vbo_static, "3f 3f 1f", "in_rest", "in_rest_normal", "in_part"),
                       (self._vbo_attr, "1f", "in_attr"),
                       (self._vbo_skin, "4i 4f 4i 4f", "in_joints", "in_weights", "in_joints2", "in_weights2"),
                       (self._vbo_offset, "3f", "in_offset")],
                index_buffer=self._ibo, index_element_size=4, skip_errors=True)  # unused inputs are optimised out
        return self._programs[key], self._vaos[key]

    def set_mesh(self, faces: np.ndarray, rest_vertices: np.ndarray, rest_normals: np.ndarray,
                 part: np.ndarray | None = None, attr: np.ndarray | None = None) -> None:
        """Upload the static data: faces (T, 3) int, rest vertices / normals (V, 3), part (V,), attr (V,)."""
        ctx = self.ctx
        V = len(rest_vertices)
        part = np.zeros(V, np.float32) if part is None else np.asarray(part, np.float32)
        attr = np.zeros(V, np.float32) if attr is None else np.asarray(attr, np.float32)
        for vao in self._vaos.values():
            vao.release()
        for b in self._buffers:
            b.release()
        self._vaos = {}
        self.render_mesh = None
        if len(part) and (part.min() < 0 or part.max() >= MAX_PARTS):
            raise ValueError(f"the rasterizer draws parts 0..{MAX_PARTS - 1}, got {part.min():g}..{part.max():g}")
        self.num_vertices = V
        static = np.concatenate([np.asarray(rest_vertices, np.float32), np.asarray(rest_normals, np.float32),
                                 part[:, None]], 1)
        self._vbo_dyn = ctx.buffer(reserve=V * 12)
        self._vbo_static = ctx.buffer(np.ascontiguousarray(static, np.float32).tobytes())
        self._vbo_attr = ctx.buffer(np.ascontiguousarray(attr, np.float32).tobytes())
        self._ibo = ctx.buffer(np.ascontiguousarray(faces, np.int32).tobytes())
        self._vbo_skin = ctx.buffer(reserve=V * 64)  # zeros until set_skin
        self._vbo_offset = ctx.buffer(np.zeros(V * 3, np.float32).tobytes())  # zeros until set_offsets
        self._buffers = [self._vbo_dyn, self._vbo_static, self._vbo_attr, self._ibo, self._vbo_skin, self._vbo_offset]
        self.num_joints = 0

    def set_skin(self, skin_joints: np.ndarray, skin_weights: np.ndarray, num_joints: int) -> None:
        """Upload the (V, K <= MAX_INFLUENCES) influences for :meth:`render_skinned` (GPU skinning)."""
        if num_joints > MAX_GPU_JOINTS:
            raise ValueError(f"GPU skinning takes at most {MAX_GPU_JOINTS} joints, got {num_joints}")
        K = skin_joints.shape[1]
        if K > MAX_INFLUENCES:
            raise ValueError(f"GPU skinning takes at most {MAX_INFLUENCES} influences per vertex, got {K}")
        j = np.zeros((self.num_vertices, MAX_INFLUENCES), np.int32)
        w = np.zeros((self.num_vertices, MAX_INFLUENCES), np.float32)
        order = np.argsort(-np.asarray(skin_weights), axis=1, kind="stable")  # strongest first (DQS sign)
        j[:, :K] = np.take_along_axis(np.asarray(skin_joints, np.int32), order, 1)
        w[:, :K] = np.take_along_axis(np.asarray(skin_weights, np.float32), order, 1)
        data = np.empty((self.num_vertices, 16), np.int32)  # in_joints, in_weights, in_joints2, in_weights2
        data[:, 0:4], data[:, 4:8] = j[:, :4], w[:, :4].view(np.int32)
        data[:, 8:12], data[:, 12:16] = j[:, 4:], w[:, 4:].view(np.int32)
        self._vbo_skin.write(data.tobytes())
        self.num_joints = int(num_joints)

    def set_offsets(self, offsets: np.ndarray | None) -> None:
        """Per-vertex displacements (V, 3) metres added after GPU skinning (:meth:`render_skinned`),
        e.g. the secondary dynamics' offsets; None: zeros."""
        if offsets is None:
            self._vbo_offset.clear()
        else:
            self._vbo_offset.write(np.ascontiguousarray(offsets, np.float32).tobytes())

    def set_attr(self, attr: np.ndarray) -> None:
        """Replace the per-vertex scalar attribute (V,)."""
        self._vbo_attr.write(np.ascontiguousarray(attr, np.float32).tobytes())

    def set_textures(self, front: np.ndarray, back: np.ndarray, framing, body_front: np.ndarray | None = None,
                     body_back: np.ndarray | None = None) -> None:
        """front/back (H, W, 3) uint8 of one size, in the drawing's framing (domain.Framing); body_front /
        body_back: the body layer's own pair (Character.texture_body_*), None: the body samples front/back."""
        body_front = front if body_front is None else body_front
        body_back = back if body_back is None else body_back
        for name, t in (("back", back), ("body front", body_front), ("body back", body_back)):
            if t.shape[:2] != front.shape[:2]:
                raise ValueError(f"front texture {front.shape} and {name} texture {t.shape} differ in size")
        self._atlas_rgb = np.ascontiguousarray(np.concatenate(
            [np.concatenate([front[..., :3], back[..., :3]], axis=1),
             np.concatenate([body_front[..., :3], body_back[..., :3]], axis=1)], axis=0), np.uint8)
        self._atlas_lod = None
        self._framing = (tuple(float(x) for x in framing.origin_px), float(framing.metres_per_px),
                         (float(front.shape[1]), float(front.shape[0])))

    def set_lines(self, lines: np.ndarray | None, body_lines: np.ndarray | None = None) -> None:
        """(H, W) float coverage 0..1 in the front texture's framing (resized to its size if another), or None:
        no lines (the buffer is 0). Stored in the atlas's alpha on the front halves, filtered for the render's
        scale at the first draw (:func:`line_level`). body_lines: the same for the body layer's half (part 0, the
        body textures; e.g. without the lines of arms drawn over the torso that have their own surfaces), or
        None: ``lines`` there too."""
        self._lines = None if lines is None else np.clip(np.asarray(lines, np.float32), 0.0, 1.0)
        self._body_lines = None if lines is None or body_lines is None else \
            np.clip(np.asarray(body_lines, np.float32), 0.0, 1.0)
        self._atlas_lod = None

    def _upload_atlas(self, camera: Camera) -> None:
        """The RGBA atlas for ``camera``'s scale: colour, and on the front halves the line coverage as the GPU's
        trilinear mipmap filter would sample it there (one bilinear fetch per fragment for both)."""
        origin, mpp, (tw, th) = self._framing
        texels_per_px = camera.view_height / camera.height / mpp
        lod = max(0.0, round(float(np.log2(max(texels_per_px, 1e-6))) * 16.0) / 16.0)  # 1/16 steps: reused
        if self._atlas is not None and self._atlas_lod == lod:
            return
        H, W = int(th), int(tw)
        alpha = np.zeros(self._atlas_rgb.shape[:2], np.uint8)
        if self._lines is not None:
            for rows, lines in ((slice(0, H), self._lines),
                                (slice(H, 2 * H), self._lines if self._body_lines is None else self._body_lines)):
                if lines.shape != (H, W):
                    lines = cv2.resize(lines, (W, H), interpolation=cv2.INTER_LINEAR)
                alpha[rows, :W] = np.rint(np.clip(line_level(lines, lod), 0.0, 1.0) * 255.0).astype(np.uint8)
        rgba = np.ascontiguousarray(np.dstack([self._atlas_rgb, alpha]))
        size = (rgba.shape[1], rgba.shape[0])
        if self._atlas is None or self._atlas.size != size:
            if self._atlas is not None:
                self._atlas.release()
            self._atlas = self.ctx.texture(size, 4, rgba.tobytes())
            self._atlas.filter = (self._filter, self._filter)
            self._atlas.repeat_x = self._atlas.repeat_y = False
        else:
            self._atlas.write(rgba.tobytes())
        self._atlas_lod = lod

    def set_character(self, character, attr: np.ndarray | None = None, max_faces: int | None = None) -> None:
        """Mesh, rest normals, parts, textures of a domain.Character; attr defaults to sdi_weight;
        the line texture is the drawing's interior lines (rig2wave.drawing.contours.interior_lines).
        ``max_faces``: draw a simplified copy of the mesh with about that many faces
        (rig2wave.render.decimate; ``self.render_mesh``); None: the mesh itself. :meth:`render` then
        takes the character's own (V, 3) vertices and carries them to the render mesh."""
        from rig2wave.drawing.contours import interior_lines
        from rig2wave.render.decimate import simplify
        mesh = character.mesh
        if attr is None:
            attr = character.sdi_weight
        if attr is None:
            attr = np.zeros(mesh.num_vertices, np.float32)
        rm = simplify(mesh.vertices, mesh.faces, mesh.vertex_normals(), mesh.part, attr, character.skin_joints,
                      character.skin_weights, character.skeleton.num_joints,
                      len(mesh.faces) if max_faces is None else max_faces)
        self.set_mesh(rm.faces, rm.vertices, rm.normals, rm.part, rm.attr)
        self.render_mesh = rm
        self.set_textures(character.texture_front, character.texture_back, character.framing,
                          character.texture_body_front, character.texture_body_back)
        d = character.drawing
        ok = d is not None and d.contour_mask is not None and d.mask.shape == character.texture_front.shape[:2]
        lines = interior_lines(d) if ok else None
        body_lines = None
        if lines is not None and (mesh.part >= FIRST_LIMB_PART).any():  # arms over the torso: the torso has no copy of
            from rig2wave.reconstruct.limbs import lines_off_arms  # their outlines (they move with the arms)
            body_lines = lines_off_arms(lines, d.mask, d.joints2d, 1.0, mesh.part, np.asarray(d.image)[..., :3],
                                        d.hair_front, d.contour_mask, float(d.line_width_px))
        self.set_lines(lines, body_lines)
        if character.skeleton.num_joints <= MAX_GPU_JOINTS:
            self.set_skin(rm.skin_joints, rm.skin_weights, character.skeleton.num_joints)

    def set_edges(self, depth_jump_m: float, cos_crease: float, occlusion: bool = True, creases: bool = True,
                  parts: bool = True, silhouette: bool = True) -> None:
        """Thresholds and kinds of the ``edges`` buffer (rig2wave.style.edge_params gives them from a
        StyleConfig): occlusion where the depths differ by more than ``depth_jump_m`` metres, creases
        where the face normals' dot product is below ``cos_crease``, parts where ``part`` changes."""
        self._edge_params = {"u_jump": float(np.float32(depth_jump_m)), "u_cos": float(np.float32(cos_crease)),
                             "u_kinds": int(occlusion) | 2 * int(creases) | 4 * int(parts) | 8 * int(silhouette)}

    # ------------------------------------------------------------------ drawing
    def render(self, vertices: np.ndarray, camera: Camera, frame: int = 0,
               buffers: tuple[str, ...] = BUFFERS, background=(255, 255, 255)) -> dict[str, np.ndarray]:
        """Draw one frame. vertices (V, 3) deformed world positions (metres) -> dict of buffers; with a
        simplified render mesh (set_character's max_faces), the character's own vertices."""
        if not self._buffers:
            raise RuntimeError("Rasterizer.render: call set_mesh/set_character first")
        rm = self.render_mesh
        if rm is not None and rm.simplified and len(vertices) == len(rm.groups):
            vertices = rm.carry(vertices)
        self._vbo_dyn.write(np.ascontiguousarray(vertices, np.float32).tobytes())
        return self._draw(MODES["given"], None, camera, frame, buffers, background)

    def render_skinned(self, S: np.ndarray, camera: Camera, frame: int = 0, method: str = "lbs",
                       buffers: tuple[str, ...] = BUFFERS, background=(255, 255, 255)) -> dict[str, np.ndarray]:
        """Draw one frame skinned on the GPU from the rest mesh: S (J, 4, 4) skinning transforms of
        the frame, method "lbs" or "dqs" (the same formulas as rig2wave.render.skinning)."""
        if not self._buffers or self.num_joints == 0:
            raise RuntimeError("Rasterizer.render_skinned: call set_character/set_skin first")
        if method not in ("lbs", "dqs"):
            raise ValueError(f"skinning method {method!r}; use 'lbs' or 'dqs'")
        return self._draw(MODES[method], np.asarray(S, np.float32), camera, frame, buffers, background)

    def _draw(self, mode: int, S: np.ndarray | None, camera: Camera, frame: int, buffers: tuple[str, ...],
              background) -> dict[str, np.ndarray]:
        from rig2wave.render.skinning import dual_quaternions

        unknown = set(buffers) - set(BUFFERS + EXTRA_BUFFERS)
        if unknown:
            raise ValueError(f"unknown buffers {sorted(unknown)}; valid: {BUFFERS + EXTRA_BUFFERS}")
        if "edges" in buffers and self._edge_params is None:
            raise RuntimeError("Rasterizer: the edges buffer needs set_edges first")
        if self._atlas_rgb is None:
            raise RuntimeError("Rasterizer: call set_textures/set_character first")
        variant = _variant_for(buffers)
        prog, vao = self._program(mode, variant)
        if mode == MODES["lbs"]:
            pad = np.zeros((MAX_GPU_JOINTS, 4, 4), np.float32)
            pad[: len(S)] = S
            prog["u_S"].write(np.ascontiguousarray(pad.transpose(0, 2, 1)).tobytes())
        elif mode == MODES["dqs"]:
            dq = np.zeros((MAX_GPU_JOINTS, 8), np.float32)
            dq[: len(S)] = dual_quaternions(S)
            prog["u_qr"].write(np.ascontiguousarray(dq[:, :4]).tobytes())
            prog["u_qd"].write(np.ascontiguousarray(dq[:, 4:]).tobytes())
        origin, mpp, tex_size = self._framing
        prog["u_origin_px"].value, prog["u_metres_per_px"].value = origin, mpp
        prog["u_tex_size"].value = tex_size
        self._upload_atlas(camera)
        prog["u_atlas"].value = 0
        self._atlas.use(0)
        geom, _, line, face = variant
        prog["u_view"].write(camera.view_matrix(frame).T.astype("f4").tobytes())
        prog["u_proj"].write(camera.projection_matrix().T.astype("f4").tobytes())
        ctx = self.ctx
        targets = 3 if face else 2 if geom else 1
        fbo = self._fbos[targets]
        ctx.enable(ctx.DEPTH_TEST)
        if self.cull_back_faces:
            ctx.front_face, ctx.cull_face = "ccw", "back"
            ctx.enable(ctx.CULL_FACE)
        else:
            ctx.disable(ctx.CULL_FACE)
        bg = [float(c) / 255.0 for c in background]
        full = (0, 0, self.width, self.height)
        dirty = self._dirty if bg == self._cleared_with else full
        self._dirty = full  # until this draw's read-back tells where it drew
        if dirty is not None:  # colour target: background, alpha 0; depth 1
            self._fbos[1].clear(bg[0], bg[1], bg[2], 0.0, depth=1.0, viewport=dirty)
        self._cleared_with = bg
        if face:
            self._clear_face.clear(-1.0)
        if geom:  # a new tag (after MAX_TAG draws the target is cleared to tag 0 and they start again)
            if self._tag >= MAX_TAG:
                self._clear_geom.clear()
                self._tag = 0
            self._tag += 1
            prog["u_tag"].value = self._tag
        fbo.use()
        ctx.viewport = full
        vao.render(self._triangles)
        out, box = self._read(fbo, buffers, targets)
        # the pixels this draw wrote lie in box (every drawn fragment has alpha >= 1 / 255)
        self._dirty = None if box is None else (box[2], self.height - box[1], box[3] - box[2], box[1] - box[0])
        return out

    def _read_target(self, fbo, i: int, components: int, dtype: str, box=None) -> np.ndarray:
        """Target i as (H, W, C) rows top-down, or only the rows y0:y1, columns x0:x1 of box (y0, y1, x0, x1)."""
        y0, y1, x0, x1 = (0, self.height, 0, self.width) if box is None else box
        raw = fbo.read(viewport=(x0, self.height - y1, x1 - x0, y1 - y0), components=components, attachment=i,
                       dtype=dtype)
        arr = np.frombuffer(raw, dtype={"f1": np.uint8, "u4": np.uint32, "f4": np.float32}[dtype])
        return arr.reshape(y1 - y0, x1 - x0, components)[::-1]

    def _read(self, fbo, buffers, targets: int) -> tuple[dict[str, np.ndarray], tuple | None]:
        """The buffers of a draw, and the box (y0, y1, x0, x1) of its pixels (None: it drew none)."""
        # The packed target is read only inside the character's bounding box (from the colour target's alpha)
        # and its pixels off the character are set to the background values.
        out: dict[str, np.ndarray] = {}
        H, W = self.height, self.width
        raw = fbo.read(viewport=(0, 0, W, H), components=4, attachment=0, dtype="f1")
        rgba = np.frombuffer(raw, np.uint8).reshape(H, W, 4)  # rows bottom-up
        if "color" in buffers:  # cv2: the channel drop and the row flip as two fast contiguous passes
            out["color"] = cv2.flip(cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB), 0)
        code = cv2.flip(cv2.extractChannel(rgba, 3), 0)
        fg = code > 0
        if "alpha" in buffers:
            out["alpha"] = fg
        rows, cols = np.flatnonzero(fg.any(1)), np.flatnonzero(fg.any(0))
        box = (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1) if len(rows) else None
        crop = None if box is None else (slice(box[0], box[1]), slice(box[2], box[3]))
        if "line" in buffers:  # alpha = 1 + 254 * line on the character, 0 off it (a table, inside the box)
            out["line"] = line = np.zeros((H, W), np.float32)
            if crop is not None:
                line[crop] = cv2.LUT(code[crop], _LINE_OF_CODE)
        geom = [k for k in ("depth", "attr", "normal", "part") if k in buffers] if targets >= 2 else []
        if geom:
            empty = {"depth": np.full((H, W), np.inf, np.float32), "attr": np.zeros((H, W), np.float32),
                     "normal": np.zeros((H, W, 3), np.float32), "part": np.full((H, W), -1, np.int16)}
            out.update((k, empty[k]) for k in geom)
            if box is not None:
                g = self._read_target(fbo, 1, 4, "u4", box)  # a view of the read-back, rows flipped, no copy
                m = fg[crop]
                # written in place into the background-filled buffers, only where m (no full-frame temporaries)
                if "depth" in buffers:
                    np.copyto(out["depth"][crop], g[..., 0].view(np.float32), where=m)
                if "attr" in buffers:
                    np.copyto(out["attr"][crop], g[..., 1].view(np.float32), where=m)
                s16 = g[..., 2:].view(np.int16)  # (h, w, 4): nx, ny, nz (snorm16), part + 1 | tag << 8 (uint16)
                if "normal" in buffers:
                    n = out["normal"][crop]
                    np.multiply(s16[..., :3], np.float32(1.0 / 32767.0), out=n, where=m[..., None], casting="unsafe")
                    np.maximum(n, np.float32(-1.0), out=n)
                if "part" in buffers:  # part + 1 (the low byte) minus 1 into int16
                    np.subtract(s16[..., 3].view(np.uint16) & np.uint16(0xFF), np.uint16(1), out=out["part"][crop], where=m,
                                casting="unsafe")
        if "edges" in buffers:
            out["edges"] = self._edges(fg, box)
        if targets >= 3 and "face_id" in buffers:
            out["face_id"] = np.rint(self._read_target(fbo, 2, 1, "f4")[..., 0]).astype(np.int32)
        return out, box

    def _edges(self, fg: np.ndarray, box: tuple | None) -> np.ndarray:
        """The edge pass over the character's box (y0, y1, x0, x1) grown by one pixel (the silhouette's outer
        side) -> (H, W) uint8 EDGE_* flags, 0 elsewhere."""
        H, W = fg.shape
        out = np.zeros((H, W), np.uint8)
        if box is None:
            return out
        y0, y1 = max(box[0] - 1, 0), min(box[1] + 1, H)
        x0, x1 = max(box[2] - 1, 0), min(box[3] + 1, W)
        ctx = self.ctx
        if self._edge_prog is None:
            self._edge_prog = ctx.program(vertex_shader=_EDGE_VERT, fragment_shader=_EDGE_FRAG)
            self._edge_vao = ctx.vertex_array(self._edge_prog, [])
        prog = self._edge_prog
        for k, v in self._edge_params.items():
            prog[k].value = v & 7 if k == "u_kinds" else v
        prog["u_inv"].value = float(np.float32(1.0 / 32767.0))
        prog["u_size"].value = (W, H)
        prog["u_tag"].value = self._tag
        prog["u_geom"].value = 3
        self._targets[1].use(3)
        ctx.disable(ctx.CULL_FACE)
        ctx.enable(ctx.DEPTH_TEST)
        self._edge_fbo.use()
        self._edge_fbo.depth_mask = False
        ctx.depth_func = ">"
        ctx.viewport = (0, 0, W, H)
        ctx.scissor = (x0, H - y1, x1 - x0, y1 - y0)
        try:
            self._edge_vao.render(self._triangles, vertices=3)
        finally:
            ctx.scissor = None
            ctx.depth_func = "<"
        raw = self._edge_fbo.read(viewport=(x0, H - y1, x1 - x0, y1 - y0), components=1, dtype="u1")
        m = fg[y0:y1, x0:x1].view(np.uint8)  # 0 / 1
        pairs = cv2.flip(np.frombuffer(raw, np.uint8).reshape(y1 - y0, x1 - x0), 0)
        pairs *= m  # stale off the character
        # each pair's inner edge on its front pixel: this one, its right neighbour or the pixel below it
        e = out[y0:y1, x0:x1]
        e[:] = cv2.LUT(pairs, _PAIR_SELF)
        e[:, 1:] |= cv2.LUT(pairs[:, :-1], _PAIR_RIGHT)
        e[1:] |= cv2.LUT(pairs[:-1], _PAIR_BELOW)
        if self._edge_params["u_kinds"] & 8:  # silhouette: character pixels with a background 4-neighbour (none
            # across the image border: cv2's erode takes outside as character), background ones with a character one
            e |= cv2.subtract(m, cv2.erode(m, _CROSS)) * np.uint8(EDGE_SIL_IN)
            e |= cv2.subtract(cv2.dilate(m, _CROSS), m) * np.uint8(EDGE_SIL_OUT)
        return out

    def release(self) -> None:
        self.ctx.release()

    def __enter__(self) -> "Rasterizer":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def line_level(lines: np.ndarray, lod: float) -> np.ndarray:
    """(H, W) float32: the coverage ``lines`` (H, W) as a GPU's trilinear mipmap filter samples it at level of
    detail ``lod`` (log2 texels per output pixel; <= 0: magnified, the image itself), at full resolution so that
    one bilinear fetch replaces the mipmapped one: mip levels k and k + 1 (2^k box averages, as
    glGenerateMipmap), each resampled back to (H, W) bilinearly, blended by the fraction of ``lod``."""
    lines = np.asarray(lines, np.float32)
    if lod <= 0.0:
        return lines
    H, W = lines.shape
    k = int(np.floor(lod))
    t = np.float32(lod - k)

    def level(i: int) -> np.ndarray:
        if i == 0:
            return lines
        small = cv2.resize(lines, (max(1, W >> i), max(1, H >> i)), interpolation=cv2.INTER_AREA)
        return cv2.resize(small, (W, H), interpolation=cv2.INTER_LINEAR)

    out = level(k)
    return out if t == 0 else out * (np.float32(1.0) - t) + level(k + 1) * t


def reference_render(vertices, faces, rest_vertices, rest_normals, part, attr, front, back,
                     framing, camera: Camera, frame: int = 0, background=(255, 255, 255),
                     body_front=None, body_back=None) -> dict[str, np.ndarray]:
    """Slow numpy rasteriser with the conventions of :class:`Rasterizer` (nearest texel look-up,
    orthographic or perspective-correct interpolation, less-than depth test in face order; part 0
    samples body_front / body_back when given).
    For tests on tiny meshes only: a Python loop over triangles, vectorised over each bounding box."""
    W, H = camera.width, camera.height
    px, depth_v = camera.project(vertices, frame)
    persp = camera.projection == "perspective"
    color = np.empty((H, W, 3), np.uint8)
    color[:] = background
    zbuf = np.full((H, W), np.inf)
    out = {"color": color, "alpha": np.zeros((H, W), bool), "depth": np.full((H, W), np.inf, np.float32),
           "normal": np.zeros((H, W, 3), np.float32), "part": np.full((H, W), -1, np.int16),
           "face_id": np.full((H, W), -1, np.int32), "attr": np.zeros((H, W), np.float32)}
    Vm = camera.view_matrix(frame)
    cam_v = np.asarray(vertices, np.float64) @ Vm[:3, :3].T
    for t, (a, b, c) in enumerate(np.asarray(faces)):
        p = px[[a, b, c]].astype(np.float64)
        x0, y0 = np.floor(p.min(0)).astype(int)
        x1, y1 = np.ceil(p.max(0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W - 1), min(y1, H - 1)
        if x0 > x1 or y0 > y1:
            continue
        ys, xs = np.mgrid[y0:y1 + 1, x0:x1 + 1]
        area = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[2, 0] - p[0, 0]) * (p[1, 1] - p[0, 1])
        if area == 0:
            continue
        def edge(i, j):
            return ((p[j, 0] - p[i, 0]) * (ys - p[i, 1]) - (p[j, 1] - p[i, 1]) * (xs - p[i, 0])) / area
        l0, l1, l2 = edge(1, 2), edge(2, 0), edge(0, 1)
        inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        lam = np.stack([l0, l1, l2], -1)
        if persp:  # perspective-correct weights from the screen-space ones
            lam = lam / depth_v[[a, b, c]]
            lam = lam / lam.sum(-1, keepdims=True)
        d = lam @ depth_v[[a, b, c]].astype(np.float64)
        yy, xx = ys[inside], xs[inside]
        closer = d[inside] < zbuf[yy, xx]
        yy, xx = yy[closer], xx[closer]
        L = lam[inside][closer]
        zbuf[yy, xx] = d[inside][closer]
        rest = L @ np.asarray(rest_vertices, np.float64)[[a, b, c]]
        rn = L @ np.asarray(rest_normals, np.float64)[[a, b, c]]
        tp = framing.to_pixels(rest)
        tx = np.clip(np.floor(tp[:, 0] + 0.5).astype(int), 0, front.shape[1] - 1)
        ty = np.clip(np.floor(tp[:, 1] + 0.5).astype(int), 0, front.shape[0] - 1)
        f_tex, b_tex = (front, back) if int(part[c]) != 0 else (
            front if body_front is None else body_front, back if body_back is None else body_back)
        color[yy, xx] = np.where((rn[:, 2] >= 0)[:, None], f_tex[ty, tx], b_tex[ty, tx])
        n = np.cross(cam_v[b] - cam_v[a], cam_v[c] - cam_v[a])
        out["normal"][yy, xx] = n / np.linalg.norm(n)
        out["alpha"][yy, xx] = True
        out["depth"][yy, xx] = zbuf[yy, xx]
        out["part"][yy, xx] = int(part[c])  # GL flat attributes: last (provoking) vertex
        out["face_id"][yy, xx] = t
        out["attr"][yy, xx] = L @ np.asarray(attr, np.float64)[[a, b, c]]
    return out
