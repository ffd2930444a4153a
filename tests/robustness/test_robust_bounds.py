"""Hostile input stays bounded (issue 9, "unbounded work" 7-9): huge images refused from the header,
memory-bounded paper segmentation, YAML anchors/aliases refused, BVH read header-first and iteratively."""

import numpy as np
import pytest
from PIL import Image

from rig2wave.cli import main
from rig2wave.config import read_yaml_file
from rig2wave.errors import ConfigError, InputError
from rig2wave.io.files import MAX_DRAWING_PIXELS, read_image
from rig2wave.motion import MotionConfig, load_source
from rig2wave.motion.bvh import parse_bvh


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("rig2wave: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_huge_white_drawing_is_refused_from_the_header(tmp_path, capsys):
    p = _png_header_only(tmp_path / "white.png", 8192, 8192)  # 67 Mpixel if it were decoded
    assert main(["build", str(p), "--out", str(tmp_path / "c")]) == 2
    err = _error(capsys)
    assert "8192x8192" in err and "Mpixel limit" in err and "resize" in err
    assert MAX_DRAWING_PIXELS == 4096 * 4096
    with pytest.raises(InputError, match="cannot be read as an image"):  # other images: the side limit only
        read_image(p)


def _png_header_only(path, w, h):
    """A PNG whose header says w x h over the pixel data of a 16x16 image (read fails after the header)."""
    import struct
    import zlib

    Image.fromarray(np.full((16, 16), 255, np.uint8)).save(path)
    b = bytearray(path.read_bytes())
    b[16:24] = struct.pack(">II", w, h)
    b[29:33] = struct.pack(">I", zlib.crc32(bytes(b[12:29])))
    path.write_bytes(bytes(b))
    return path


def test_segmentation_ramp_is_evaluated_in_bounded_rows():
    from rig2wave.drawing import foreground as fg

    rgb = np.random.default_rng(0).integers(0, 256, (37, 53, 3), dtype=np.uint8)
    coef, _ = fg._background_fit(rgb)
    full = (fg._quadratic_basis(37, 53) @ coef).astype(np.float32)  # the old (H, W, 6) evaluation
    np.testing.assert_allclose(fg._ramp_rows(coef, 37, 53, 0, 37), full, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(fg._ramp_rows(coef, 37, 53, 5, 9), full[5:9], rtol=1e-5, atol=1e-3)
    white = np.full((300, 200, 3), 255, np.uint8)
    white[100:200, 50:150] = 0  # a filled square on paper
    m = fg.segment_paper(white)
    assert m[150, 100] and not m[10, 10] and m.shape == (300, 200)


def test_16_bit_png_is_scaled_not_clipped(tmp_path):
    a = np.full((64, 64), 60000, np.uint16)
    a[16:48, 16:48] = 1000  # a dark square on light paper, 16 bits per pixel
    p = tmp_path / "d16.png"
    Image.fromarray(a).save(p)
    img = read_image(p)
    assert img.dtype == np.uint8 and img[0, 0] == round(60000 * 255 / 65535) and img[32, 32] == 4
    assert read_image(p, "RGB")[32, 32].tolist() == [4, 4, 4]


def test_tiny_image_message_names_the_real_limit(tmp_path):
    p = tmp_path / "one.png"
    Image.fromarray(np.zeros((1, 1), np.uint8)).save(p)
    with pytest.raises(InputError, match="at least 16x16"):
        read_image(p)


BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi"))


@pytest.mark.parametrize("where", ["config", "char_cfg", "mapping"])
def test_yaml_alias_bomb_is_refused_with_a_short_message(tmp_path, capsys, where):
    from rig2wave.assets import example_paths

    from rig2wave.motion import export_builtin

    bvh = export_builtin(tmp_path)[0]
    y = tmp_path / "bomb.yaml"
    y.write_text(BOMB)  # 9**9 = 387 M strings once expanded
    args = {"config": ["animate", str(example_paths()["drawing"]), "--motion", "wave", "--config", str(y)],
            "char_cfg": ["build", str(example_paths()["drawing"]), "--joints", str(y)],
            "mapping": ["motions", "--preview", str(tmp_path / "o"), "--mapping", str(y), str(bvh)]}[where]
    assert main([*args] + ([] if where == "mapping" else ["--out", str(tmp_path / "o")])) == 2
    err = _error(capsys)
    assert "anchor/alias" in err and "line 1, column 4" in err and len(err) < 400
    assert not (tmp_path / "o").exists()


def test_yaml_reader_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"fps: \xff\xfe 12\n")
    with pytest.raises(ConfigError, match=r"not UTF-8 text \(byte 0xff at offset 5\)"):
        read_yaml_file(bad)
    bad.write_text("a: [1, 2\nb: 3\n")
    with pytest.raises(ConfigError, match=r"cannot be read as YAML at line \d+, column \d+") as e:
        read_yaml_file(bad)
    assert "\n" not in str(e.value)
    bad.write_text("[" * 1200 + "]" * 1200)
    with pytest.raises(ConfigError, match="nests too deeply|cannot be read as YAML"):
        read_yaml_file(bad)
    bad.write_text("x: " + "9" * (2 << 20))
    with pytest.raises(ConfigError, match="larger than the 1 MB limit"):
        read_yaml_file(bad)
    with pytest.raises(InputError, match="does not exist"):
        read_yaml_file(tmp_path / "none.yaml", error=InputError)


def _chain_bvh(depth: int, frames: int) -> str:
    head = ["HIERARCHY", "ROOT j0", "{", " OFFSET 0 0 0", " CHANNELS 6 Xposition Yposition Zposition "
            "Zrotation Xrotation Yrotation"]
    for d in range(1, depth):
        head += [f"JOINT j{d}", "{", " OFFSET 0 1 0", " CHANNELS 3 Zrotation Xrotation Yrotation"]
    head += ["End Site", "{", " OFFSET 0 1 0", "}"] + ["}"] * depth
    row = " ".join(["0"] * (6 + 3 * (depth - 1)))
    return "\n".join(head + ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"] + [row] * frames) + "\n"


def test_2000_deep_hierarchy_parses_iteratively(tmp_path):
    p = tmp_path / "deep.bvh"
    p.write_text(_chain_bvh(2000, 2))
    d = parse_bvh(p)
    assert len(d.names) == 2001 and d.parents[2000] == 1999 and d.frames.shape == (2, 6 + 3 * 1999)


def test_long_bvh_is_read_header_first(tmp_path, capsys):
    from rig2wave.motion import export_builtin

    wave = [p for p in export_builtin(tmp_path) if p.stem == "wave"][0].read_text().splitlines()
    m = wave.index("MOTION")
    F = 100_000
    p = tmp_path / "long.bvh"
    p.write_text("\n".join(wave[:m] + ["MOTION", f"Frames: {F}", "Frame Time: 0.0333333"])
                 + "\n" + (wave[m + 3] + "\n") * F + "this line is never read\n")  # 50 MB
    src = load_source(p, MotionConfig(end=10))
    assert src.num_frames == 11 and src.meta["frames_in_file"] == F and src.meta["frames_read"] == 11
    with pytest.raises(InputError, match=r"has 100000 frames at 30 fps \(100000 in the file\), more than the limit"):
        load_source(p, MotionConfig())
    assert main(["motions", str(p)]) == 0  # inspecting reads the header and one frame
    assert "100000 frames, 30 fps" in capsys.readouterr().out
    bad = tmp_path / "short.bvh"
    bad.write_text(_chain_bvh(2, 5).replace("Frames: 5", "Frames: 7"))
    with pytest.raises(InputError, match="declares 7 frames but holds only 5"):
        parse_bvh(bad)
    assert parse_bvh(bad, lambda n, t: 3).num_frames == 3  # a prefix of a truncated file is fine


def test_hundreds_of_extra_limbs_are_refused_from_the_file(tmp_path, capsys):
    import yaml

    from rig2wave.assets import example_paths
    from rig2wave.drawing.char_cfg import MAX_CHAR_CFG_JOINTS

    p = example_paths()
    cfg = yaml.safe_load(p["joints"].read_text())
    loc = next(e["loc"] for e in cfg["skeleton"] if e["name"] == "right_hand")
    for k in range(2, 202):  # 200 extra arms: 616 joints (73 s and 1.7 GB to rig before)
        for part, parent in (("shoulder", "torso"), ("elbow", f"right_shoulder{k}"), ("hand", f"right_elbow{k}")):
            cfg["skeleton"].append({"name": f"right_{part}{k}", "parent": parent, "loc": list(loc)})
    (tmp_path / "many.yaml").write_text(yaml.safe_dump(cfg))
    assert main(["build", str(p["drawing"]), "--joints", str(tmp_path / "many.yaml"), "--out", str(tmp_path / "c")]) == 2
    assert f"616 joints, more than the {MAX_CHAR_CFG_JOINTS}" in _error(capsys)


def test_ad_motion_config_reads_its_long_bvh_header_first(tmp_path):
    """issue 9 item 9 through an AnimatedDrawings motion config: the cut and the output window decide
    the frames read, the frame limit is checked from the BVH header."""
    from rig2wave.motion import export_builtin

    wave = [p for p in export_builtin(tmp_path) if p.stem == "wave"][0].read_text().splitlines()
    m = wave.index("MOTION")
    F = 100_000
    (tmp_path / "long.bvh").write_text("\n".join(wave[:m] + ["MOTION", f"Frames: {F}", "Frame Time: 0.0333333"])
                                       + "\n" + (wave[m + 3] + "\n") * F + "this line is never read\n")
    cfg = tmp_path / "motion.yaml"
    cfg.write_text("filepath: long.bvh\nstart_frame_idx: 5\nend_frame_idx: null\nup: +y\n")
    src = load_source(cfg, MotionConfig(end=10))
    assert src.num_frames == 11 and src.meta["frames_in_file"] == F and src.meta["frames_read"] == 16
    assert src.meta["format"] == "ad_motion" and src.meta["trimmed"] == [5, 16]
    with pytest.raises(InputError, match=r"motion config '.*motion.yaml' has 99995 frames at 30 fps \(100000 in "
                                         r"the file\), more than the limit"):
        load_source(cfg, MotionConfig())
    cfg.write_text("filepath: long.bvh\nstart_frame_idx: 100\nend_frame_idx: 140\nup: +y\n")
    src = load_source(cfg, MotionConfig())  # the cut alone: its 40 frames are read, not the file's 100,000
    assert src.num_frames == 40 and src.meta["frames_read"] == 140
    cfg.write_text("filepath: long.bvh\nstart_frame_idx: 100000\nup: +y\n")
    with pytest.raises(InputError, match=r"start_frame_idx 100000 is past the end of .*long.bvh' \(100000 frames\)"):
        load_source(cfg, MotionConfig(end=10))
