"""Tracebacks turned into one-line errors, silently wrong results refused or warned, misleading messages
fixed (issue 9: "tracebacks", "silently wrong output", "misleading messages")."""

import errno
import json
import os
import pickle
import shutil

import numpy as np
import pytest
import yaml
from PIL import Image

from rig2wave.cli import main
from rig2wave.errors import InputError, WeightsError

ANIM = ["--motion", "wave", "--size", "64x64", "--end", "2", "--no-glb", "--quiet"]


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("rig2wave: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def drawing():
    from rig2wave.assets import example_paths

    return example_paths()


def test_orbit_format_and_motion_values(tmp_path, capsys, drawing):
    d = str(drawing["drawing"])
    assert main(["animate", d, *ANIM, "--orbit", "1e308", "--out", str(tmp_path / "o")]) == 2
    assert "orbit_deg = 1e+308 is outside" in _error(capsys)
    assert main(["animate", d, *ANIM, "--format", ",", "--out", str(tmp_path / "o")]) == 2
    assert "names no output" in _error(capsys)
    args = ["animate", d, "--size", "64x64", "--end", "2", "--quiet", "--out", str(tmp_path / "o"), "--motion"]
    assert main([*args, str(tmp_path)]) == 2
    assert "is a folder; give a .bvh file" in _error(capsys)
    assert main([*args, ""]) == 2
    assert "the motion is empty" in _error(capsys)
    assert not (tmp_path / "o").exists()


def test_disk_full_and_copy_errors_are_one_line(tmp_path, capsys, monkeypatch):
    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "x.bvh"))

    monkeypatch.setattr("rig2wave.motion.bvh.write_bvh", full)
    assert main(["motions", "--export", str(tmp_path / "e")]) == 2
    err = _error(capsys)
    assert "No space left on device" in err and "free some disk space" in err
    monkeypatch.setattr("rig2wave.motion.bvh.write_bvh", lambda *a, **k: (_ for _ in ()).throw(
        shutil.Error([("/a" * 5000, "/b" * 5000, "recursive")])))
    assert main(["motions", "--export", str(tmp_path / "e")]) == 2
    assert len(_error(capsys)) < 700


def test_char_cfg_values_are_checked(tmp_path, capsys, drawing):
    cfg = yaml.safe_load(drawing["joints"].read_text())
    bad = dict(cfg, skeleton=[dict(e, parent=["torso"]) if e["name"] == "neck" else e for e in cfg["skeleton"]])
    (tmp_path / "list.yaml").write_text(yaml.safe_dump(bad))
    assert main(["build", str(drawing["drawing"]), "--joints", str(tmp_path / "list.yaml"),
                 "--out", str(tmp_path / "c")]) == 2
    assert "both must be joint names" in _error(capsys)
    piled = dict(cfg, skeleton=[dict(e, loc=[200, 300]) for e in cfg["skeleton"]])
    (tmp_path / "piled.yaml").write_text(yaml.safe_dump(piled))
    assert main(["build", str(drawing["drawing"]), "--joints", str(tmp_path / "piled.yaml"),
                 "--out", str(tmp_path / "c")]) == 2
    assert "bones are shorter than a pixel" in _error(capsys)
    assert not (tmp_path / "c").exists()


def test_blank_drawing_message_and_two_figures_warning(tmp_path, capsys):
    from rig2wave.drawing.prepare import DrawingConfig, prepare_drawing

    white = tmp_path / "white.png"
    Image.fromarray(np.full((64, 64), 255, np.uint8)).save(white)
    assert main(["build", str(white), "--out", str(tmp_path / "c")]) == 2
    err = _error(capsys)
    assert "nothing in the drawing stands out from the paper" in err and "white (255) must mark" not in err
    two = np.full((128, 128, 4), 255, np.uint8)
    two[..., 3] = 0
    two[20:110, 10:50, 3] = 255  # two opaque figures side by side
    two[20:110, 70:115, 3] = 255
    two[20:110, 10:50, :3] = two[20:110, 70:115, :3] = 90
    Image.fromarray(two).save(tmp_path / "two.png")
    try:
        prepare_drawing(DrawingConfig(image=str(tmp_path / "two.png")))
    except InputError:
        pass  # the joints of two boxes may not be found: the warning came first
    assert "holds 2 separate figures" in capsys.readouterr().err


def test_weights_config_json_errors(tmp_path):
    from rig2wave.diffusion.weights import load_models, read_state_dict, save_pretrained, tiny_models

    w = save_pretrained(tiny_models(), tmp_path / "w")
    meta = json.loads((w / "config.json").read_text())
    for content, match in ((b"\xff\xfe{}", "cannot be read as JSON"), (b"[1, 2]", "must hold a JSON object"),
                           (json.dumps(dict(meta, v_theta=None)).encode(), "v_theta must be a mapping")):
        (w / "config.json").write_bytes(content)
        with pytest.raises(WeightsError, match=match) as e:
            load_models(w)
        assert "\n" not in str(e.value)
    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    (tmp_path / "evil.pt").write_bytes(pickle.dumps({"w": Evil()}))
    with pytest.raises(WeightsError, match="holds Python objects other than tensors"):
        read_state_dict(tmp_path / "evil.pt")
    assert not marker.exists()


def test_dataset_merge_corrupt_shard_report(tmp_path, capsys):
    d = tmp_path / "ds"
    (d / "parts").mkdir(parents=True)
    (d / "dataset.json").write_text(json.dumps({"format_version": 1, "options": {}, "split": {"characters": {}}}))
    (d / "parts" / "shard-0-of-1.json").write_text('{"characters": {"a": ')
    assert main(["dataset", "merge", str(d)]) == 2
    assert "shard-0-of-1.json' is corrupt" in _error(capsys)
    (d / "parts" / "shard-0-of-1.json").write_text('{"characters": [1, 2]}')
    assert main(["dataset", "merge", str(d)]) == 2
    assert "is not a shard report" in _error(capsys)
    (d / "dataset.json").write_bytes(b"\xff")
    assert main(["dataset", "merge", str(d)]) == 2
    assert "not a dataset folder" in _error(capsys)


def test_disk_full_in_build_and_copy_error_in_animate_are_one_line(tmp_path, capsys, monkeypatch, drawing):
    """issue 9 tracebacks: 'disk full (shutil.Error in animate, OSError 28 in build: atomicity held but the
    message must be one line)'."""
    import rig2wave.build as build_mod

    char = tmp_path / "char"
    (tmp_path / "fast.yaml").write_text("reconstruct: {grid_resolution: 48}\n")  # a coarse, quick build
    args = ["build", str(drawing["drawing"]), "--joints", str(drawing["joints"]), "--build-config",
            str(tmp_path / "fast.yaml"), "--out", str(char), "--quiet"]
    assert main(args) == 0
    before = {p: p.read_bytes() for p in sorted(char.rglob("*")) if p.is_file()}

    def full(path, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    with monkeypatch.context() as m:
        m.setattr(build_mod, "write_image", full)
        assert main(args) == 2
    err = _error(capsys)
    assert "No space left on device" in err and "free some disk space" in err and "earlier ones are intact" in err
    assert {p: p.read_bytes() for p in sorted(char.rglob("*")) if p.is_file()} == before  # the earlier build
    assert sorted(p.name for p in tmp_path.iterdir()) == ["char", "fast.yaml"]  # no temporary folder left

    def recursive(src, dst, *a, **k):
        raise shutil.Error([(str(src) + "/a" * 5000, str(dst) + "/b" * 5000, "[Errno 28] No space left on device")])

    monkeypatch.setattr(shutil, "copytree", recursive)
    assert main(["animate", str(char), *ANIM, "--out", str(tmp_path / "anim")]) == 2
    assert len(_error(capsys)) < 700
    assert sorted(p.name for p in tmp_path.iterdir()) == ["char", "fast.yaml"]


@pytest.mark.parametrize("option", ["--config", "--build-config"])
def test_non_utf8_config_files_are_one_line_through_the_cli(tmp_path, capsys, drawing, option):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"size: \xff\xfe 64x64\n")
    assert main(["animate", str(drawing["drawing"]), *ANIM, option, str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "not UTF-8 text (byte 0xff at offset 6)" in _error(capsys)
    assert not (tmp_path / "o").exists()
