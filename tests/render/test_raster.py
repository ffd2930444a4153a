import numpy as np
import pytest

from rig2wave.domain import Framing
from rig2wave.errors import Rig2WaveError
from rig2wave.render.camera import Camera, CameraConfig
from rig2wave.render.raster import BUFFERS, Rasterizer, reference_render
from synthetic import boxes_character

# Two triangles: one facing the camera, one (nearer, overlapping) whose rest normal faces away, so
# the front/back texture rule, the depth test and every attribute are exercised. Vertex positions
# avoid pixel centres on edges, so coverage is unambiguous.
V = np.array([[-0.4, 0.1, 0.0], [0.5, 0.2, 0.1], [0.05, 0.93, -0.2],
              [-0.3, 0.0, 0.3], [0.6, 0.8, 0.3], [0.1, 0.6, 0.3]], np.float32)
FACES = np.array([[0, 1, 2], [3, 4, 5]], np.int32)
N = np.array([[0, 0, 1]] * 3 + [[0.3, 0, -1]] * 3, np.float32)
N /= np.linalg.norm(N, axis=1, keepdims=True)
PART = np.array([0, 0, 0, 1, 1, 1])
ATTR = np.linspace(0, 1, 6).astype(np.float32)
FRAMING = Framing((20, 16), (8.0, 19.0), 0.06)
_rng = np.random.default_rng(0)
FRONT = _rng.integers(0, 256, (20, 16, 3), dtype=np.uint8)
BACK = _rng.integers(0, 256, (20, 16, 3), dtype=np.uint8)


BODY_FRONT = _rng.integers(0, 256, (20, 16, 3), dtype=np.uint8)
BODY_BACK = _rng.integers(0, 256, (20, 16, 3), dtype=np.uint8)


def _compare(cam, body=(None, None)):
    with Rasterizer(cam.width, cam.height, texture_filter="nearest") as r:
        r.set_mesh(FACES, V, N, PART, ATTR)
        r.set_textures(FRONT, BACK, FRAMING, *body)
        fast = r.render(V, cam)
    ref = reference_render(V, FACES, V, N, PART, ATTR, FRONT, BACK, FRAMING, cam, body_front=body[0],
                           body_back=body[1])
    assert set(fast) == set(BUFFERS)
    a = ref["alpha"]
    assert 30 < a.sum() < a.size and (fast["face_id"] == 1).any() and (fast["face_id"] == 0).any()
    for k in ("alpha", "color", "part", "face_id"):
        np.testing.assert_array_equal(fast[k], ref[k], err_msg=k)
    np.testing.assert_allclose(fast["depth"][a], ref["depth"][a], atol=1e-5)
    assert np.isinf(fast["depth"][~a]).all()
    np.testing.assert_allclose(fast["attr"], ref["attr"], atol=1e-5)
    np.testing.assert_allclose(fast["normal"], ref["normal"], atol=1e-4)  # GPU derivatives in float32
    return fast


def test_fast_path_matches_reference_orthographic():
    _compare(Camera(24, 20, np.array([0.1, 0.5, 0.0]), 1.2))


def test_body_layer_samples_its_own_textures():
    cam = Camera(24, 20, np.array([0.1, 0.5, 0.0]), 1.2)
    plain = _compare(cam)
    own = _compare(cam, (BODY_FRONT, BODY_BACK))
    body, hair = own["part"] == 0, own["part"] == 1
    assert body.sum() > 10 and hair.sum() > 10
    np.testing.assert_array_equal(own["color"][hair], plain["color"][hair])  # other layers: unchanged
    assert (own["color"][body] != plain["color"][body]).any(axis=-1).mean() > 0.9  # body: its own texels


def test_fast_path_matches_reference_perspective_and_rotated():
    cam = Camera.fit(24, 20, V, cfg=CameraConfig(projection="perspective", orbit_deg=120.0), num_frames=3)
    cam.azimuth_deg = cam.azimuth_deg[1:2]  # 40 degrees: the back-facing triangle is seen obliquely
    _compare(cam)
    _compare(cam, (BODY_FRONT, BODY_BACK))


def test_character_render_matches_reference_on_boxes():
    c = boxes_character()
    cam = Camera.fit(48, 48, c.mesh.vertices)
    with Rasterizer(48, 48, texture_filter="nearest") as r:
        r.set_character(c)
        fast = r.render(c.mesh.vertices, cam)
    ref = reference_render(c.mesh.vertices, c.mesh.faces, c.mesh.vertices, c.mesh.vertex_normals(), c.mesh.part, c.sdi_weight,
                           c.texture_front, c.texture_back, c.framing, cam)
    # boxes sit on a regular grid: allow the few pixel centres that land exactly on an edge
    assert (fast["alpha"] != ref["alpha"]).mean() < 0.01
    both = fast["alpha"] & ref["alpha"]
    assert (fast["part"][both] == ref["part"][both]).mean() > 0.99
    assert (np.abs(fast["color"][both].astype(int) - ref["color"][both]).max(1) == 0).mean() > 0.97


def test_context_is_reused_across_frames():
    c = boxes_character()
    cam = Camera.fit(32, 32, c.mesh.vertices)
    with Rasterizer(32, 32) as r:
        r.set_character(c)
        a = r.render(c.mesh.vertices, cam, buffers=("alpha",))["alpha"]
        b = r.render(c.mesh.vertices + [0.3, 0, 0], cam, buffers=("alpha",))["alpha"]
        a2 = r.render(c.mesh.vertices, cam, buffers=("alpha",))["alpha"]
    np.testing.assert_array_equal(a, a2)
    assert (a != b).any()


def test_partial_clears_leave_no_trace_of_earlier_frames():
    """Each draw clears only the previous draw's box (colour and depth; the packed target is never cleared but
    every MAX_TAG draws: the edge pass takes another draw's tag as background): a rasterizer that drew other
    frames, with other buffers and another background, returns exactly what a fresh one returns, every buffer,
    also across the tags' wrap."""
    from rig2wave.render.raster import MAX_TAG
    from rig2wave.style import StyleConfig, edge_params

    c = boxes_character()
    moves = [np.zeros(3), np.array([0.6, 0.1, 0.0]), np.array([-0.5, -0.3, 0.2]), np.array([3.0, 0.0, 0.0])]
    cam = Camera.fit(48, 40, c.mesh.vertices, np.concatenate([c.mesh.vertices + d for d in moves[:3]]))
    every = BUFFERS + ("edges",)
    sequence = [(0, ("color", "alpha")), (1, every), (2, ("color", "alpha", "depth")), (0, ("color", "alpha", "edges")),
                (3, every), (1, ("color", "alpha", "line", "edges")), (2, every)]
    backgrounds = [(255, 255, 255), (255, 255, 255), (10, 20, 30), (10, 20, 30), (255, 255, 255), (0, 0, 0), (0, 0, 0)]
    got = []
    for tag in (None, MAX_TAG - 2):  # the tags wrap at the fourth draw, back to the tag of a draw beside it
        with Rasterizer(48, 40) as used:
            used.set_character(c)
            used.set_edges(**edge_params(StyleConfig()))
            if tag is not None:
                used.render(c.mesh.vertices + [0.08, 0.0, 0.5], cam, buffers=every)  # tag 1, 1-2 px aside, 0.5 m off
                used._tag = tag
            got.append([used.render(c.mesh.vertices + moves[k], cam, buffers=b, background=bg)
                        for (k, b), bg in zip(sequence, backgrounds)])
    for i, ((k, b), bg) in enumerate(zip(sequence, backgrounds)):
        with Rasterizer(48, 40) as fresh:
            fresh.set_character(c)
            fresh.set_edges(**edge_params(StyleConfig()))
            w = fresh.render(c.mesh.vertices + moves[k], cam, buffers=b, background=bg)
        for g in (got[0][i], got[1][i]):
            assert set(g) == set(w)
            for name in w:
                np.testing.assert_array_equal(g[name], w[name], err_msg=f"draw {i}, pose {k}, {name}")
    assert not got[0][4]["alpha"].any() and got[0][6]["alpha"].any()  # pose 3 leaves the image


def test_missing_egl_is_a_clear_error(monkeypatch):
    import moderngl

    def fail(**kw):
        raise RuntimeError("eglGetDisplay failed")

    monkeypatch.setattr(moderngl, "create_standalone_context", fail)
    with pytest.raises(Rig2WaveError, match="EGL.*libegl1"):
        Rasterizer(8, 8)


@pytest.mark.parametrize("method", ["lbs", "dqs"])
def test_gpu_skinning_matches_cpu_skinning(method):
    from scipy.spatial.transform import Rotation

    from rig2wave.domain import forward_kinematics, rest_motion, skinning_transforms
    from rig2wave.render.skinning import SKINNING

    c = boxes_character()
    rng = np.random.default_rng(5)
    V = c.mesh.num_vertices
    c.skin_joints = rng.integers(0, c.skeleton.num_joints, (V, 4)).astype(np.int32)  # blended influences
    c.skin_weights = rng.random((V, 4)).astype(np.float32)
    c.skin_weights /= c.skin_weights.sum(1, keepdims=True)
    m = rest_motion(c.skeleton, 3)
    m.rotations[:, 0] = Rotation.from_euler("y", [[0.0], [0.7], [2.5]]).as_matrix()
    m.rotations[:, 3] = Rotation.from_euler("z", [[0.3], [0.8], [1.4]]).as_matrix()  # a bent neck
    S = skinning_transforms(c.skeleton, forward_kinematics(c.skeleton, m))
    verts = SKINNING[method](c.mesh.vertices, c.skin_joints, c.skin_weights, S)
    cam = Camera.fit(64, 64, c.mesh.vertices, verts, num_frames=3)
    with Rasterizer(64, 64) as r:
        r.set_character(c)
        for f in range(3):
            cpu = r.render(verts[f], cam, f)
            gpu = r.render_skinned(S[f], cam, f, method)
            assert (cpu["alpha"] != gpu["alpha"]).mean() < 0.005
            both = cpu["alpha"] & gpu["alpha"]
            np.testing.assert_allclose(cpu["depth"][both], gpu["depth"][both], atol=1e-4)


def test_back_face_culling_leaves_closed_meshes_unchanged():
    c = boxes_character()
    from scipy.spatial.transform import Rotation

    v = c.mesh.vertices @ Rotation.from_euler("xy", [0.4, 0.9]).as_matrix().T.astype(np.float32)
    cam = Camera.fit(64, 64, v)
    out = []
    for cull in (False, True):
        with Rasterizer(64, 64, cull_back_faces=cull) as r:
            r.set_character(c)
            out.append(r.render(v, cam))
    for k in BUFFERS:
        np.testing.assert_array_equal(out[0][k], out[1][k], err_msg=k)


def test_shader_variants_agree():
    c = boxes_character()
    cam = Camera.fit(48, 48, c.mesh.vertices)
    S = np.tile(np.eye(4, dtype=np.float32), (c.skeleton.num_joints, 1, 1))
    with Rasterizer(48, 48) as r:
        r.set_character(c)
        full = r.render(c.mesh.vertices, cam)
        for buffers in (("color", "alpha"), ("color", "alpha", "depth", "attr")):
            for out in (r.render(c.mesh.vertices, cam, buffers=buffers),
                        r.render_skinned(S, cam, buffers=buffers, method="lbs")):
                assert set(out) == set(buffers)
                for k in buffers:
                    np.testing.assert_array_equal(out[k], full[k], err_msg=k)


def test_offsets_are_added_after_gpu_skinning():
    c = boxes_character()
    cam = Camera.fit(48, 48, c.mesh.vertices)
    S = np.tile(np.eye(4, dtype=np.float32), (c.skeleton.num_joints, 1, 1))
    d = np.zeros((c.mesh.num_vertices, 3), np.float32)
    d[c.mesh.part == 1] = [0.05, -0.1, 0.02]  # move the "hair" plate only
    with Rasterizer(48, 48) as r:
        r.set_character(c)
        want = r.render(c.mesh.vertices + d, cam, 0, ("alpha", "depth"))
        r.set_offsets(d)
        got = r.render_skinned(S, cam, 0, "lbs", ("alpha", "depth"))
        r.set_offsets(None)
        plain = r.render_skinned(S, cam, 0, "lbs", ("alpha",))
    assert (got["alpha"] != want["alpha"]).mean() < 0.005 and (plain["alpha"] != want["alpha"]).any()
    both = got["alpha"] & want["alpha"]
    np.testing.assert_allclose(got["depth"][both], want["depth"][both], atol=1e-4)


@pytest.mark.parametrize("style", [{}, {"crease_deg": 30.0, "depth_jump_m": 0.01}, {"occlusion": False},
                                   {"creases": False, "parts": False}, {"silhouette": False}])
def test_edge_pass_matches_edge_map(style):
    """The rasterizer's edge pass finds exactly rig2wave.style.edge_map's edges on its own buffers, for
    every kind of edge (boxes seen obliquely: creases, occlusions, parts), also where the character
    leaves the image (the camera cut at the border)."""
    from rig2wave.style import StyleConfig, edge_map, edge_params

    cfg = StyleConfig(**style)
    c = boxes_character()
    cams = [Camera.fit(64, 56, c.mesh.vertices, cfg=CameraConfig(projection="perspective", orbit_deg=120.0),
                       num_frames=3), Camera(40, 40, np.array([0.0, 0.9, 0.0]), 0.9)]
    found = 0
    for cam, frames in ((cams[0], (0, 1, 2)), (cams[1], (0,))):
        with Rasterizer(cam.width, cam.height) as ras:  # one GL context at a time
            ras.set_character(c)
            ras.set_edges(**edge_params(cfg))
            for f in frames:
                b = ras.render(c.mesh.vertices, cam, f, buffers=("color", "alpha", "depth", "normal", "part", "edges"))
                inner, sil_in, sil_out = edge_map({k: v for k, v in b.items() if k != "edges"}, cfg)
                found += int(inner.sum())
                np.testing.assert_array_equal((b["edges"] & 1) != 0, inner)
                np.testing.assert_array_equal((b["edges"] & 2) != 0, sil_in)
                np.testing.assert_array_equal((b["edges"] & 4) != 0, sil_out)
                # without depth / normal / part read back: the same edges, the same colour
                b2 = ras.render(c.mesh.vertices, cam, f, buffers=("color", "alpha", "edges"))
                np.testing.assert_array_equal(b2["edges"], b["edges"])
                np.testing.assert_array_equal(b2["color"], b["color"])
    assert found > 20 or not (cfg.occlusion or cfg.creases or cfg.parts)
    assert not cfg.silhouette or sil_in[0].any() or sil_in[-1].any() or sil_in[:, 0].any() or sil_in[:, -1].any()  # cut at the border
    with Rasterizer(8, 8) as r:
        r.set_character(c)
        with pytest.raises(RuntimeError, match="set_edges"):
            r.render(c.mesh.vertices, Camera.fit(8, 8, c.mesh.vertices), buffers=("edges",))


@pytest.mark.parametrize("method", ["lbs", "dqs"])
def test_gpu_skinning_takes_up_to_eight_influences(method):
    """A simplified render mesh keeps up to 8 influences per vertex (rig2wave.render.decimate): the vertex
    shader skins with all of them, as the CPU does; more than 8 is refused."""
    from scipy.spatial.transform import Rotation

    from rig2wave.domain import forward_kinematics, rest_motion, skinning_transforms
    from rig2wave.render.raster import MAX_INFLUENCES
    from rig2wave.render.skinning import SKINNING

    c = boxes_character()
    rng = np.random.default_rng(7)
    V, J = c.mesh.num_vertices, c.skeleton.num_joints
    joints = np.stack([rng.permutation(J)[:7] for _ in range(V)]).astype(np.int32)  # 7 distinct joints each
    weights = rng.random((V, 7)).astype(np.float32) + np.float32(0.2)
    weights /= weights.sum(1, keepdims=True)
    m = rest_motion(c.skeleton, 2)
    m.rotations[:, 0] = Rotation.from_euler("y", [[0.0], [0.9]]).as_matrix()
    m.rotations[:, 3] = Rotation.from_euler("z", [[0.4], [1.2]]).as_matrix()
    S = skinning_transforms(c.skeleton, forward_kinematics(c.skeleton, m))
    verts = SKINNING[method](c.mesh.vertices, joints, weights, S)
    cam = Camera.fit(64, 64, c.mesh.vertices, verts, num_frames=2)
    with Rasterizer(64, 64) as r:
        r.set_mesh(c.mesh.faces, c.mesh.vertices, c.mesh.vertex_normals(), c.mesh.part)
        r.set_textures(c.texture_front, c.texture_back, c.framing)
        r.set_skin(joints, weights, J)
        for f in range(2):
            cpu = r.render(verts[f], cam, f, buffers=("alpha", "depth"))
            gpu = r.render_skinned(S[f], cam, f, method, buffers=("alpha", "depth"))
            assert cpu["alpha"].sum() > 100 and (cpu["alpha"] != gpu["alpha"]).mean() < 0.005
            both = cpu["alpha"] & gpu["alpha"]
            np.testing.assert_allclose(cpu["depth"][both], gpu["depth"][both], atol=1e-4)
        with pytest.raises(ValueError, match="influences"):
            r.set_skin(np.zeros((V, MAX_INFLUENCES + 1), np.int32), np.zeros((V, MAX_INFLUENCES + 1), np.float32), J)


def test_line_level_is_the_trilinear_mipmap_filter():
    """line_level: the image itself when magnified (lod <= 0); a 1-pixel checkerboard is its 2x2 mean 0.5 at
    mip level 1 and half-way between at lod 0.5 (the blend of levels 0 and 1); constants stay constant."""
    from rig2wave.render.raster import line_level

    checker = (np.indices((16, 20)).sum(0) % 2).astype(np.float32)
    np.testing.assert_array_equal(line_level(checker, 0.0), checker)
    np.testing.assert_array_equal(line_level(checker, -1.5), checker)
    np.testing.assert_allclose(line_level(checker, 1.0), 0.5, atol=1e-6)
    np.testing.assert_allclose(line_level(checker, 0.5), 0.5 * checker + 0.25, atol=1e-6)
    np.testing.assert_allclose(line_level(np.full((9, 7), 0.3, np.float32), 2.7), 0.3, atol=1e-6)


def test_the_body_layer_samples_its_own_lines():
    """set_lines(lines, body_lines): the body layer (part 0, the body textures' half of the atlas) shows
    body_lines, every other part lines (arms drawn over the torso keep their outlines, the torso behind has none)."""
    c = boxes_character()
    n = c.texture_front.shape[0]
    cam = Camera.fit(48, 48, c.mesh.vertices)
    with Rasterizer(48, 48) as r:
        r.set_character(c)
        r.set_lines(np.ones((n, n), np.float32), np.zeros((n, n), np.float32))
        b = r.render(c.mesh.vertices, cam, buffers=("line", "part"))
        r.set_lines(np.ones((n, n), np.float32))
        same = r.render(c.mesh.vertices, cam, buffers=("line", "part"))
    body, other = b["part"] == 0, b["part"] == 1
    assert body.any() and other.any()
    assert b["line"][body].max() == 0.0 and b["line"][other].max() > 0.9
    assert same["line"][body].max() > 0.9  # without body lines the body layer samples the lines too


def test_arms_drawn_over_the_body_take_the_front_texture_all_round():
    """Parts >= 2 (arms with their own surfaces in front of the torso) sample the front texture on their back
    too: the drawing shows their front only (the back texture there belongs to the torso or the hair)."""
    import dataclasses

    c = boxes_character()
    cam = dataclasses.replace(Camera.fit(48, 48, c.mesh.vertices), azimuth_deg=np.array([180.0], np.float32))
    with Rasterizer(48, 48) as r:
        r.set_character(c)
        plain = r.render(c.mesh.vertices, cam, buffers=("color", "part"))
        c.mesh.part = np.where(c.mesh.part == 1, 2, c.mesh.part).astype(np.uint8)
        r.set_character(c)
        limb = r.render(c.mesh.vertices, cam, buffers=("color", "part"))
    was, now = plain["part"] == 1, limb["part"] == 2
    assert was.any() and (was == now).all()
    # synthetic textures: the front's blue channel is 200 everywhere, the back's red channel 30
    assert (plain["color"][was][:, 0] == 30).mean() > 0.9 and (limb["color"][now][:, 2] == 200).mean() > 0.9
