import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "rig"))
import rig_doubles as dbl  # noqa: E402

from rig2wave.domain import Motion, forward_kinematics  # noqa: E402
from rig2wave.errors import InputError  # noqa: E402
from rig2wave.io.gltf import export_glb, import_glb  # noqa: E402


@pytest.fixture(scope="module")
def character():
    return dbl.make_character(0.03)


@pytest.fixture(scope="module")
def motion(character):
    skel = character.skeleton
    F, J = 5, skel.num_joints
    R = np.broadcast_to(np.eye(3, dtype=np.float32), (F, J, 3, 3)).copy()
    for f in range(F):
        a = 0.4 * f
        R[f, skel.index("right_forearm")] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
        R[f, skel.index("spine")] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    root = skel.rest_positions[0] + np.outer(np.arange(F), [0.01, 0.02, 0.0])
    return Motion(R, root, 30.0)


def test_round_trip_is_exact(tmp_path, character):
    path = export_glb(character, tmp_path / "c.glb")
    r = import_glb(path)
    m, s = character.mesh, character.skeleton
    assert np.array_equal(r.vertices, m.vertices) and np.array_equal(r.welded_faces, m.faces)
    assert np.array_equal(r.part, m.part) and np.array_equal(r.sdi_weight, character.sdi_weight)
    assert np.array_equal(r.skin_joints, character.skin_joints)
    assert np.array_equal(r.skin_weights, character.skin_weights)
    assert r.names == s.names and np.array_equal(r.parents, s.parents)
    assert np.allclose(r.global_rest()[:, :3, 3], s.rest_positions, atol=1e-6)
    assert np.array_equal(r.inverse_bind[:, :3, 3], -s.rest_positions)
    assert np.array_equal(r.texture, np.concatenate([character.texture_front, character.texture_back], 1))


def test_glb_skinning_reproduces_rest_mesh(tmp_path, character):
    r = import_glb(export_glb(character, tmp_path / "c.glb"))
    S = r.global_rest() @ r.inverse_bind.astype(np.float64)  # what a viewer computes per joint
    x = np.concatenate([r.positions, np.ones((len(r.positions), 1))], 1).astype(np.float64)
    w = character.skin_weights[r.orig_index].astype(np.float64)
    j = character.skin_joints[r.orig_index]
    out = sum(w[:, k, None] * np.einsum("vab,vb->va", S[j[:, k]], x)[:, :3] for k in range(4))
    assert np.abs(out - r.positions).max() < 1e-6


def test_seam_split_only_in_file(tmp_path, character):
    r = import_glb(export_glb(character, tmp_path / "c.glb"))
    V = character.mesh.num_vertices
    assert V < len(r.positions) < 1.5 * V  # split along the front/back seam only
    assert np.array_equal(r.positions, character.mesh.vertices[r.orig_index])
    back = r.texcoords[:, 0] >= 0.5
    assert (back[r.faces].all(1) | (~back[r.faces]).all(1)).all()  # one texture half per face
    # a front-facing vertex samples texture_front at its framing pixel
    n_z = character.mesh.vertex_normals()[:, 2]
    k = np.nonzero((n_z[r.orig_index] > 0.9) & ~back)[0][0]
    H, W = character.texture_front.shape[:2]
    col = int(np.floor(r.texcoords[k, 0] * 2 * W))
    row = int(np.floor(r.texcoords[k, 1] * H))
    px = character.framing.to_pixels(r.positions[k])
    assert (col, row) == (int(np.floor(px[0] + 0.5)), int(np.floor(px[1] + 0.5)))


def test_trimesh_parses_the_file(tmp_path, character):
    import trimesh

    scene = trimesh.load(export_glb(character, tmp_path / "c.glb"), process=False)
    geom = list(scene.geometry.values())
    assert len(geom) == 1 and len(geom[0].faces) == len(character.mesh.faces)


def test_animation_channels_reproduce_world_transforms(tmp_path, character, motion):
    G = forward_kinematics(character.skeleton, motion)
    r = import_glb(export_glb(character, tmp_path / "a.glb", world_transforms=G, fps=30.0))
    from scipy.spatial.transform import Rotation

    assert np.allclose(r.times, np.arange(5) / 30.0)
    J = len(r.names)
    for f in range(5):
        Gf = np.zeros((J, 4, 4))
        for j in range(J):
            L = np.eye(4)
            L[:3, :3] = Rotation.from_quat(r.anim_rotations[f, j]).as_matrix()
            L[:3, 3] = r.anim_translations[f, j]
            Gf[j] = L if r.parents[j] < 0 else Gf[r.parents[j]] @ L
        assert np.abs(Gf - G[f]).max() < 1e-5
    q = r.anim_rotations
    assert ((q[1:] * q[:-1]).sum(-1) >= 0).all()  # sign-continuous quaternions


def test_bad_transforms_leave_earlier_file_intact(tmp_path, character, motion):
    path = export_glb(character, tmp_path / "c.glb")
    before = path.read_bytes()
    G = forward_kinematics(character.skeleton, motion)
    G[2, 3, 0, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        export_glb(character, path, world_transforms=G)
    with pytest.raises(InputError, match="shape"):
        export_glb(character, path, world_transforms=G[:, :3])
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["c.glb"]


def test_foreign_file_is_a_clear_error(tmp_path):
    p = tmp_path / "x.glb"
    p.write_bytes(b"not a glb at all")
    with pytest.raises(InputError, match="x.glb"):
        import_glb(p)


def test_many_joints_use_unsigned_short(tmp_path):
    """Beyond 256 joints JOINTS_0 switches from UNSIGNED_BYTE to UNSIGNED_SHORT; a tetrahedron on a
    300-joint chain round-trips exactly."""
    import pygltflib

    from rig2wave.domain import Character, Framing, Mesh, Skeleton

    J = 300
    skel = Skeleton([f"j{k}" for k in range(J)], np.arange(-1, J - 1), np.column_stack(
        [np.zeros(J), np.linspace(0, 1.7, J), np.zeros(J)]))
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32) * 0.1
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32)
    sj = np.array([[299, 5, 0, 0], [1, 0, 0, 0], [280, 281, 0, 0], [0, 0, 0, 0]], np.int32)
    sw = np.array([[0.5, 0.5, 0, 0], [1, 0, 0, 0], [0.25, 0.75, 0, 0], [1, 0, 0, 0]], np.float32)
    tex = np.full((32, 32, 3), 128, np.uint8)
    ch = Character(Mesh(v, f), skel, sj, sw, tex, tex, Framing((32, 32), (16.0, 31.5), 0.01))
    path = export_glb(ch, tmp_path / "chain.glb")
    gl = pygltflib.GLTF2.load_binary(str(path))
    assert gl.accessors[gl.meshes[0].primitives[0].attributes.JOINTS_0].componentType == 5123
    r = import_glb(path)
    assert np.array_equal(r.skin_joints, sj) and np.array_equal(r.skin_weights, sw)
    assert np.array_equal(r.parents, skel.parents) and np.allclose(r.global_rest()[:, :3, 3], skel.rest_positions, atol=1e-5)


# ------------------------------------------------------------------ spring bones (baked secondary dynamics)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "dynamics"))
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="module")
def springs():
    import synth

    from rig2wave.dynamics import DynamicsConfig, simulate_detailed
    from rig2wave.dynamics.bake import bake_spring_bones

    ch = synth.character()
    m = synth.motion(ch.skeleton, "sway", 0.5, 30)
    world, skinned = synth.pose(ch, m)
    res = simulate_detailed(ch, world, skinned, 30, DynamicsConfig(collide=False))
    return ch, world, bake_spring_bones(ch, world, res.rig, res.joints, res.kin_joints)


def test_glb_structure_is_clean_with_and_without_spring_bones(tmp_path, character, motion, springs):
    from gltf_checks import glb_problems

    export_glb(character, tmp_path / "static.glb")
    export_glb(character, tmp_path / "anim.glb", world_transforms=forward_kinematics(character.skeleton, motion))
    ch, world, sp = springs
    export_glb(ch, tmp_path / "springs.glb", world_transforms=world, fps=30, springs=sp)
    for name in ("static.glb", "anim.glb", "springs.glb"):
        assert glb_problems(tmp_path / name) == [], name


def test_structure_check_catches_broken_files(tmp_path, character):
    import json
    import struct

    from gltf_checks import glb_problems

    export_glb(character, tmp_path / "a.glb")
    raw = bytearray((tmp_path / "a.glb").read_bytes())
    jlen = struct.unpack_from("<I", raw, 12)[0]
    gl = json.loads(raw[20:20 + jlen])
    gl["nodes"][1]["children"] = gl["nodes"][1].get("children", []) + [1]  # a node its own child
    text = json.dumps(gl).encode()
    text += b" " * ((-len(text)) % 4)
    bad = raw[:12] + struct.pack("<II", len(text), 0x4E4F534A) + text + raw[20 + jlen:]
    struct.pack_into("<I", bad, 8, len(bad))
    (tmp_path / "b.glb").write_bytes(bytes(bad))
    assert any("cycle" in p or "two parents" in p for p in glb_problems(tmp_path / "b.glb"))


def test_spring_bones_round_trip_through_the_file(tmp_path, springs):
    ch, world, sp = springs
    path = export_glb(ch, tmp_path / "s.glb", world_transforms=world, fps=30, springs=sp)
    g = import_glb(path)
    J = ch.skeleton.num_joints
    assert g.names[:J] == ch.skeleton.names and g.names[J:] == sp.names
    assert np.array_equal(g.parents[J:], sp.parent) and np.array_equal(g.skin_joints, sp.skin_joints)
    expect = sp.skinning(slice(None))
    for f in (0, len(world) // 2, len(world) - 1):  # the viewer's skinning matrices are the baked ones
        assert np.allclose(g.skin_matrices(f), expect[f], atol=2e-5)
    with pytest.raises(InputError, match="world_transforms"):
        export_glb(ch, tmp_path / "t.glb", springs=sp)


def test_drawn_lines_in_the_texture_and_an_inverted_hull_outline(tmp_path):
    import json
    import struct

    import synth
    from gltf_checks import glb_problems

    from rig2wave.io.gltf import texture_atlas

    ch = synth.character()
    d = ch.drawing
    d.image = d.image.copy()
    d.image[40:43, :] = d.line_color  # a drawn line across the drawing
    d.mask = d.mask.copy()
    d.mask[:, :8] = False  # paper at the left: the completed texture stays there
    plain, lined = texture_atlas(ch), texture_atlas(ch, lines=True)
    W = ch.texture_front.shape[1]
    assert (lined[41, 8:W] == d.line_color).all() and np.array_equal(lined[41, :8], plain[41, :8])
    assert np.array_equal(lined[:, W:], plain[:, W:])  # the back keeps no lines
    path = export_glb(ch, tmp_path / "o.glb", lines=True, outline=1.0)
    assert glb_problems(path) == []
    raw = path.read_bytes()
    gl = json.loads(raw[20:20 + struct.unpack_from("<I", raw, 12)[0]])
    body, hull = gl["meshes"][0]["primitives"]
    assert gl["materials"][hull["material"]]["name"] == "outline"
    rgb = np.array(gl["materials"][1]["pbrMetallicRoughness"]["baseColorFactor"][:3]) ** (1 / 2.2) * 255
    assert np.allclose(rgb, d.line_color, atol=0.5)
    g = import_glb(path)  # the body primitive reads back as before
    assert np.array_equal(g.vertices, ch.mesh.vertices)
    acc = gl["accessors"][hull["attributes"]["POSITION"]]
    bv = gl["bufferViews"][acc["bufferView"]]
    blob = raw[28 + struct.unpack_from("<I", raw, 12)[0]:]
    pos = np.frombuffer(blob, np.float32, acc["count"] * 3, bv.get("byteOffset", 0)).reshape(-1, 3)
    width = 0.5 * d.line_width_px * ch.framing.metres_per_px  # the outer half of the drawn line
    assert np.allclose(np.linalg.norm(pos - ch.mesh.vertices, axis=1), width, atol=1e-6)
    ia = gl["accessors"][hull["indices"]]
    ibv = gl["bufferViews"][ia["bufferView"]]
    idx = np.frombuffer(blob, np.uint32, ia["count"], ibv.get("byteOffset", 0)).reshape(-1, 3)
    assert np.array_equal(idx, ch.mesh.faces[:, ::-1])  # reversed winding: only the rim survives culling


def test_body_layer_textures_are_a_second_atlas_row(tmp_path):
    import dataclasses

    import synth
    from gltf_checks import glb_problems

    from rig2wave.io.gltf import _uv, split_by_side, texture_atlas

    ch = synth.character()
    H, W = ch.texture_front.shape[:2]
    plain = texture_atlas(ch)
    assert plain.shape[:2] == (H, 2 * W)  # no body textures: the atlas as before
    body = dataclasses.replace(ch, texture_body_front=255 - ch.texture_front, texture_body_back=255 - ch.texture_back)
    atlas = texture_atlas(body)
    assert atlas.shape[:2] == (2 * H, 2 * W) and np.array_equal(atlas[:H], plain)
    assert np.array_equal(atlas[H:, :W], body.texture_body_front) and np.array_equal(atlas[H:, W:], body.texture_body_back)
    orig, side, _ = split_by_side(body)
    part = np.zeros(len(orig), np.uint8)
    part[::2] = 1
    v = _uv(body, body.mesh.vertices[orig], side, part)[:, 1]
    v0 = _uv(ch, ch.mesh.vertices[orig], side, part)[:, 1]
    np.testing.assert_allclose(v[part == 1], v0[part == 1] * 0.5, atol=1e-6)          # other layers: top row
    np.testing.assert_allclose(v[part == 0], (v0[part == 0] + 1.0) * 0.5, atol=1e-6)  # the body: its own row
    assert glb_problems(export_glb(body, tmp_path / "b.glb")) == []
