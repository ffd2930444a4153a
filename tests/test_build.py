"""rig2wave build: end to end on the bundled example and the shared characters, exact save/load,
atomic outputs, and bad input through the CLI (exit 2, the file named, DIR untouched)."""

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from rig2wave import FORMAT_VERSION
from rig2wave.assets import example_paths
from rig2wave.build import BuildConfig, build_character, load_character, save_character
from rig2wave.cli import main
from rig2wave.config import from_dict
from rig2wave.domain import CANONICAL_JOINTS
from rig2wave.errors import InputError

FAST = {"reconstruct": {"grid_resolution": 96}}  # coarser grid: same code paths, faster tests


@pytest.fixture(scope="module")
def example_build(tmp_path_factory):
    ex = example_paths()
    cfg = from_dict(BuildConfig, {"drawing": {"image": str(ex["drawing"]), "joints": str(ex["joints"]),
                                              "hair_front": str(ex["hair_front"]), "sdi_front": str(ex["sdi_front"]),
                                              "sdi_back": str(ex["sdi_back"])}})
    ch = build_character(cfg)
    out = save_character(ch, tmp_path_factory.mktemp("ex") / "character")
    return ch, out


def check_character(ch):
    names = [n for n, _ in CANONICAL_JOINTS]
    assert ch.skeleton.names[:len(names)] == names
    sw = ch.skin_weights.astype(np.float64)
    assert np.abs(sw.sum(1) - 1).max() < 1e-6 and sw.min() >= 0 and sw.max() <= 1
    assert ((ch.skin_weights > 0).sum(1) <= 4).all()
    hair = ch.mesh.part == 1
    allowed = {ch.skeleton.index("head"), ch.skeleton.index("neck")}
    assert set(ch.skin_joints[hair][ch.skin_weights[hair] > 0].tolist()) <= allowed
    # no weight leaks across the torso: vertices around one hand (nearer to it than to any other
    # joint) carry no joint of the other side
    sk, v = ch.skeleton, ch.mesh.vertices
    nearest = np.argmin(np.linalg.norm(v[:, None] - sk.rest_positions[None], axis=2), axis=1)
    for side, other in (("left", "right"), ("right", "left")):
        near = (nearest == sk.index(f"{side}_hand")) & ~hair
        others = [sk.index(n) for n in sk.names if n.startswith(f"{other}_")]
        assert near.sum() > 10 and not (np.isin(ch.skin_joints[near], others) & (ch.skin_weights[near] > 0)).any()
    # every joint lies inside the body's bounding box in x, y (lifted into the mesh)
    lo, hi = ch.mesh.vertices.min(0), ch.mesh.vertices.max(0)
    assert ((ch.skeleton.rest_positions >= lo - 1e-3) & (ch.skeleton.rest_positions <= hi + 1e-3)).all()


def check_folder(out: Path):
    for name in ("character.glb", "character.json", "character.npz", "image.png", "image_nc.png", "mask.png",
                 "preview.png"):
        assert (out / name).is_file(), name
    meta = json.loads((out / "character.json").read_text())
    assert meta["format_version"] == FORMAT_VERSION
    assert set(meta["joints3d"]) == set(meta["skeleton"]["names"]) and meta["joints2d"]
    assert meta["config"]["rig"]["max_influences"] == 4 and "numpy" in meta["versions"]
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]  # no staging left


def test_example_builds_and_reloads_exactly(example_build):
    ch, out = example_build
    check_character(ch)
    check_folder(out)
    assert (ch.mesh.part == 1).sum() > 100 and (out / "hair_front.png").is_file() and (out / "sdi_back.png").is_file()
    back = load_character(out)
    for a, b in [(ch.mesh.vertices, back.mesh.vertices), (ch.mesh.faces, back.mesh.faces),
                 (ch.mesh.part, back.mesh.part), (ch.skin_joints, back.skin_joints),
                 (ch.skin_weights, back.skin_weights), (ch.texture_front, back.texture_front),
                 (ch.texture_back, back.texture_back), (ch.sdi_weight, back.sdi_weight),
                 (ch.texture_body_front, back.texture_body_front), (ch.texture_body_back, back.texture_body_back),
                 (ch.skeleton.rest_positions, back.skeleton.rest_positions),
                 (ch.drawing.image, back.drawing.image), (ch.drawing.mask, back.drawing.mask),
                 (ch.drawing.image_nc, back.drawing.image_nc), (ch.drawing.hair_front, back.drawing.hair_front),
                 (ch.drawing.sdi_front, back.drawing.sdi_front), (ch.drawing.line_color, back.drawing.line_color)]:
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert back.skeleton.names == ch.skeleton.names and back.framing == ch.framing
    assert back.drawing.joints2d.keys() == ch.drawing.joints2d.keys()
    assert all(np.array_equal(ch.drawing.joints2d[k], back.drawing.joints2d[k]) for k in ch.drawing.joints2d)
    assert back.drawing.hair_right is None and back.drawing.line_width_px == ch.drawing.line_width_px


def test_example_glb_matches_character(example_build):
    import trimesh

    from rig2wave.io.gltf import import_glb

    ch, out = example_build
    r = import_glb(out / "character.glb")
    assert np.array_equal(r.vertices, ch.mesh.vertices) and np.array_equal(r.skin_weights, ch.skin_weights)
    assert np.array_equal(r.skin_joints, ch.skin_joints) and r.names == ch.skeleton.names
    scene = trimesh.load(out / "character.glb", process=False)
    assert sum(len(g.faces) for g in scene.geometry.values()) == len(ch.mesh.faces)


def test_same_character_same_bytes(example_build, tmp_path):
    ch, out = example_build
    again = save_character(ch, tmp_path / "again")
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(p.name for p in again.iterdir())
    assert all((out / n).read_bytes() == (again / n).read_bytes() for n in names)


def test_failed_save_leaves_earlier_folder_intact(example_build, tmp_path, monkeypatch):
    ch, _ = example_build
    out = save_character(ch, tmp_path / "c")
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def boom(*a, **k):
        raise InputError("simulated failure while writing the preview")

    monkeypatch.setattr("rig2wave.rig.preview.render_preview", boom)
    with pytest.raises(InputError, match="simulated"):
        save_character(ch, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]


def _cli_build(args, out, fast_cfg: Path | None = None):
    extra = ["--build-config", str(fast_cfg)] if fast_cfg else []
    return main(["build", *map(str, args), *extra, "--out", str(out), "--quiet"])


@pytest.fixture(scope="module")
def fast_cfg(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "fast.yaml"
    p.write_text(yaml.safe_dump(FAST))
    return p


@pytest.mark.parametrize("name", ["char1", "char2", "char3"])
def test_shared_characters_build(shared_data, tmp_path, fast_cfg, name, capsys):
    d = shared_data / "characters" / name
    out = tmp_path / name
    rc = _cli_build([d / "texture.png", "--mask", d / "mask.png", "--joints", d / "char_cfg.yaml"], out, fast_cfg)
    assert rc == 0, capsys.readouterr().err
    assert f"built {out}" in capsys.readouterr().out
    check_folder(out)
    ch = load_character(out)
    check_character(ch)
    run = json.loads((out / "run.json").read_text())
    assert run["command"] == "build" and set(run["timings_s"]) >= {"drawing", "reconstruct", "weights", "save"}
    assert run["config"]["reconstruct"]["grid_resolution"] == 96


def test_shared_character_without_joints(shared_data, tmp_path, fast_cfg, capsys):
    d = shared_data / "characters" / "char2"
    rc = _cli_build([d / "texture.png", "--mask", d / "mask.png"], tmp_path / "c", fast_cfg)
    assert rc == 0, capsys.readouterr().err
    check_character(load_character(tmp_path / "c"))


def test_example_without_joints(tmp_path, fast_cfg, capsys):
    ex = example_paths()
    rc = _cli_build([ex["drawing"], "--hair-front", ex["hair_front"]], tmp_path / "c", fast_cfg)
    assert rc == 0, capsys.readouterr().err
    ch = load_character(tmp_path / "c")
    check_character(ch)
    assert (ch.mesh.part == 1).any()


# ------------------------------------------------------------------------------------ bad input


def _png_header(path: Path, w: int, h: int) -> Path:
    """A PNG whose header claims w x h pixels (no real pixel data): tests size limits cheaply."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 1, 0, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0")) + chunk(b"IEND", b""))
    return path


def _mask(path: Path, arr: np.ndarray) -> Path:
    from PIL import Image

    Image.fromarray(arr.astype(np.uint8)).save(path)
    return path


def _char_cfg(path: Path, edit) -> Path:
    data = yaml.safe_load(example_paths()["joints"].read_text())
    edit(data)
    path.write_text(yaml.safe_dump(data))
    return path


def _move_hand(d):
    next(j for j in d["skeleton"] if j["name"] == "left_hand")["loc"] = [3, 3]


def _orphan(d):
    next(j for j in d["skeleton"] if j["name"] == "left_elbow")["parent"] = "left_wing"


def _six_arms(d):
    for side in ("left", "right"):
        for k in (2, 3):
            prev = f"{side}_shoulder"
            for part in ("shoulder", "elbow", "hand"):
                src = next(j for j in d["skeleton"] if j["name"] == f"{side}_{part}")
                name = f"{side}_{part}_{k}"
                d["skeleton"].append({"name": name, "parent": prev if part != "shoulder" else "torso",
                                      "loc": [src["loc"][0], src["loc"][1] + 12 * k]})
                prev = name


BAD = {  # case -> (function of tmp_path giving extra CLI args, the file the message must name)
    "corrupt image": lambda t: ([(t / "bad.png").write_bytes(b"\x89PNG garbage") and t / "bad.png"], "bad.png"),
    "truncated image": lambda t: ([(t / "cut.png").write_bytes(example_paths()["drawing"].read_bytes()[:3000])
                                   and t / "cut.png"], "cut.png"),
    "empty mask": lambda t: ([None, "--mask", _mask(t / "empty.png", np.zeros((512, 512)))], "empty.png"),
    "full mask": lambda t: ([None, "--mask", _mask(t / "full.png", np.full((512, 512), 255))], "full.png"),
    "mask size": lambda t: ([None, "--mask", _mask(t / "small.png", np.full((100, 120), 255))], "small.png"),
    "joint outside": lambda t: ([None, "--joints", _char_cfg(t / "outside.yaml", _move_hand)], "outside.yaml"),
    "missing parent": lambda t: ([None, "--joints", _char_cfg(t / "orphan.yaml", _orphan)], "orphan.yaml"),
    "huge image": lambda t: ([_png_header(t / "huge.png", 20000, 20000)], "huge.png"),
    "huge mask": lambda t: ([None, "--mask", _png_header(t / "hugemask.png", 20000, 20000)], "hugemask.png"),
    "bad build config": lambda t: ([None, "--build-config", _yaml(t / "cfg.yaml", {"rig": {"max_influences": 9}})],
                                   "cfg.yaml"),
    "unknown config key": lambda t: ([None, "--build-config", _yaml(t / "keys.yaml", {"rig": {"max_influence": 3}})],
                                     "keys.yaml"),
}


def _yaml(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_a_clear_error_and_leaves_dir_untouched(tmp_path, case, capsys):
    args, named = BAD[case](tmp_path)
    if args[0] is None:
        args[0] = example_paths()["drawing"]
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("earlier output")
    run = json.dumps({"format_version": FORMAT_VERSION, "rig2wave": "0", "command": "build"})
    (out / "run.json").write_text(run)  # an earlier rig2wave output: replaceable, but not by a failed run
    rc = main(["build", *map(str, args), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert named in err and "Traceback" not in err, err
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt", "run.json"]
    assert (out / "keep.txt").read_text() == "earlier output" and (out / "run.json").read_text() == run
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]


def test_six_arms_build_when_extra_joints_are_ignored(tmp_path, capsys):
    """extra_joints='ignore': extra limbs follow the nearest body bones."""
    ex = example_paths()
    cfg = _yaml(tmp_path / "ignore.yaml", {"drawing": {"extra_joints": "ignore"}, **FAST})
    rc = _cli_build([ex["drawing"], "--joints", _char_cfg(tmp_path / "six.yaml", _six_arms)], tmp_path / "c", cfg)
    assert rc == 0, capsys.readouterr().err
    check_character(load_character(tmp_path / "c"))


def test_out_is_a_file(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert main(["build", str(example_paths()["drawing"]), "--out", str(tmp_path / "f"), "--quiet"]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["build", str(example_paths()["drawing"]), "--out", str(tmp_path / "f" / "sub"), "--quiet"]) == 2
    assert "not writable" in capsys.readouterr().err


def test_load_character_errors(example_build, tmp_path):
    _, out = example_build
    with pytest.raises(InputError, match="does not exist"):
        load_character(tmp_path / "nothing")
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    (bad / "character.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(InputError, match="character.npz"):
        load_character(bad)
    (bad / "character.npz").unlink()
    with pytest.raises(InputError, match="missing"):
        load_character(bad)
    old = tmp_path / "old"
    shutil.copytree(out, old)
    meta = json.loads((old / "character.json").read_text())
    meta["format_version"] = FORMAT_VERSION + 1
    (old / "character.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="format_version"):
        load_character(old)
    half = tmp_path / "half"  # one body-layer texture without the other, or of another size: damaged
    shutil.copytree(out, half)
    with np.load(half / "character.npz") as z:
        arrays = {k: z[k] for k in z.files}
    assert "texture_body_front" in arrays
    for change in ({"texture_body_back": None}, {"texture_body_back": arrays["texture_body_back"][1:]}):
        a = {k: v for k, v in {**arrays, **change}.items() if v is not None}
        np.savez(half / "character.npz", **a)
        with pytest.raises(InputError, match="inconsistent"):
            load_character(half)


def test_build_config_from_args_for_other_commands(tmp_path):
    """animate reuses the build options: the command line wins over the YAML, which wins over defaults."""
    import argparse

    from rig2wave.commands.build import add_build_arguments, build_config_from_args

    p = argparse.ArgumentParser()
    add_build_arguments(p)
    cfg_file = _yaml(tmp_path / "b.yaml", {"drawing": {"mask": "yaml_mask.png"}, "rig": {"heat_scale": 2.0}})
    args = p.parse_args(["--mask", "cli_mask.png", "--build-config", str(cfg_file), "--sdi-back", "b.png"])
    cfg = build_config_from_args(args, drawing="d.png")
    assert (cfg.drawing.image, cfg.drawing.mask, cfg.drawing.sdi_back) == ("d.png", "cli_mask.png", "b.png")
    assert cfg.rig.heat_scale == 2.0 and cfg.rig.max_influences == 4 and cfg.drawing.joints is None
    args = p.parse_args(["--build-config", str(cfg_file)])
    assert build_config_from_args(args, drawing="d.png").drawing.mask == "yaml_mask.png"


def test_same_inputs_same_files(tmp_path, fast_cfg):
    ex = example_paths()
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        assert _cli_build([ex["drawing"], "--hair-front", ex["hair_front"], "--joints", ex["joints"]], out, fast_cfg) == 0
    names = sorted(p.name for p in outs[0].iterdir())
    for n in names:
        if n in ("character.json", "run.json"):  # they hold wall-clock timings
            continue
        assert (outs[0] / n).read_bytes() == (outs[1] / n).read_bytes(), n
    a, b = (json.loads((o / "character.json").read_text()) for o in outs)
    for d in (a, b):
        d.pop("timings_s"), d["meta"].pop("timings_s")
    assert a == b


# ------------------------------------------------------------------------------------ extra limbs

#: a second pair of (raised) arms, AD-style names; a second pair of legs with names of no convention
EXTRA_ARMS = {"right": [(206, 214), (160, 160), (122, 112)], "left": [(306, 214), (352, 160), (390, 112)]}
EXTRA_LEGS = {"r": [(243, 352), (241, 410), (240, 458)], "l": [(269, 352), (271, 410), (272, 458)]}


def _many_limbs(tmp_path: Path) -> tuple[Path, Path, Path]:
    """The bundled example with two more arms and two more legs drawn on (drawing, mask, char_cfg)."""
    import cv2

    from rig2wave.assets import make_example as mk

    ex = mk.render_example()
    img, mask = ex.image.copy(), ex.mask.astype(np.uint8) * 255
    data = yaml.safe_load(example_paths()["joints"].read_text())
    limbs = [(pts, 14) for pts in EXTRA_ARMS.values()] + [(pts, 12) for pts in EXTRA_LEGS.values()]
    for pts, width in limbs:
        poly = np.array(pts, np.int32).reshape(-1, 1, 2)
        for target, colour, w in ((img, (70, 40, 40), width + 4), (mask, 255, width + 4), (img, (250, 214, 182), width)):
            cv2.polylines(target, [poly], False, colour, w)
    for side, pts in EXTRA_ARMS.items():
        for part, xy, parent in zip(("shoulder", "elbow", "hand"), pts, ("torso", f"{side}_shoulder2", f"{side}_elbow2")):
            data["skeleton"].append({"name": f"{side}_{part}2", "parent": parent, "loc": list(xy)})
    for side, pts in EXTRA_LEGS.items():
        for k, xy in enumerate(pts):
            data["skeleton"].append({"name": f"hindleg_{side}{k}", "parent": "root" if k == 0 else f"hindleg_{side}{k - 1}",
                                     "loc": list(xy)})
    return (_mask(tmp_path / "many.png", img), _mask(tmp_path / "many_mask.png", mask),
            _yaml(tmp_path / "many.yaml", data))


def test_extra_arms_and_legs_build_a_sensible_skeleton_and_move_like_their_twins(tmp_path, fast_cfg, capsys):
    from rig2wave.domain import forward_kinematics
    from rig2wave.motion import load_source, retarget
    from rig2wave.motion.config import MotionConfig

    drawing, mask, joints = _many_limbs(tmp_path)
    rc = _cli_build([drawing, "--mask", mask, "--joints", joints], tmp_path / "c", fast_cfg)
    assert rc == 0, capsys.readouterr().err
    ch = load_character(tmp_path / "c")
    check_character(ch)
    sk = ch.skeleton
    parent = {n: sk.names[p] if p >= 0 else None for n, p in zip(sk.names, sk.parents)}
    for s in ("right", "left"):  # extra limbs hang like their canonical twins
        assert parent[f"{s}_shoulder_2"] == "chest" and parent[f"{s}_arm_2"] == f"{s}_shoulder_2"
        assert parent[f"{s}_forearm_2"] == f"{s}_arm_2" and parent[f"{s}_hand_2"] == f"{s}_forearm_2"
        assert parent[f"{s}_up_leg_2"] == "hips" and parent[f"{s}_leg_2"] == f"{s}_up_leg_2"
        assert parent[f"{s}_foot_2"] == f"{s}_leg_2"
    assert len(sk.names) == len(CANONICAL_JOINTS) + 14
    for (s, pts), (t, legs) in zip(EXTRA_ARMS.items(), EXTRA_LEGS.items()):  # joints where they were drawn
        for n, xy in zip((f"{s}_arm_2", f"{s}_forearm_2", f"{s}_hand_2", f"{s}_up_leg_2", f"{s}_leg_2", f"{s}_foot_2"),
                         pts + legs):
            assert np.abs(ch.framing.to_pixels(sk.rest_positions[sk.index(n)][None])[0] - xy).max() < 1.0, n
    # the extra hands' vertices are skinned to the extra arms, the canonical hands' to the canonical ones
    v = ch.mesh.vertices
    d = np.linalg.norm(v[:, None] - sk.rest_positions[None], axis=2)
    for s in ("right", "left"):
        for arm in ("", "_2"):
            chain = [sk.index(f"{s}_{b}{arm}") for b in ("forearm", "hand")]
            r = 0.5 * np.linalg.norm(np.subtract(*sk.rest_positions[chain]))  # half the forearm
            near = (np.argmin(d, axis=1) == chain[1]) & (d[:, chain[1]] < r) & (ch.mesh.part == 0)
            assert near.sum() > 10 and np.isin(ch.skin_joints[near, 0], chain).mean() > 0.95, (s, arm)
    # animation: an extra limb turns as its twin does, from its own rest direction: its bone swings
    # away from its rest direction (in the parent's axes) by the twin's angle in every frame
    motion = retarget(load_source("wave"), sk, MotionConfig(end=30))
    Q = sk.rest_positions.astype(np.float64)
    for n, child in (("right_arm", "right_forearm"), ("left_forearm", "left_hand"), ("right_up_leg", "right_leg"),
                     ("left_leg", "left_foot")):
        angles = []
        for j, c in ((n, child), (f"{n}_2", f"{child}_2")):
            d = Q[sk.index(c)] - Q[sk.index(j)]
            d /= np.linalg.norm(d)
            moved = motion.rotations[:, sk.index(j)].astype(np.float64) @ d
            angles.append(np.degrees(np.arccos(np.clip(moved @ d, -1, 1))))
        assert np.abs(angles[0] - angles[1]).max() < 0.1 and angles[0].max() > 2, n
        assert motion.meta["kinds"][f"{n}_2"] == "twin"
    P = forward_kinematics(sk, motion)[..., :3, 3]
    hand, chest = sk.index("right_hand_2"), sk.index("chest")
    rel = P[:, hand] - P[:, chest]
    assert np.linalg.norm(rel - rel[0], axis=1).max() > 0.05  # metres
