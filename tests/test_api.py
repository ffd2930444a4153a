"""The Python API: rig2wave.build(...) -> Character, rig2wave.animate(...) -> Animation, and the CLI
calling the same entry points (same files)."""

from __future__ import annotations

import gc
import json

import numpy as np
import pytest

import rig2wave
from rig2wave.errors import ConfigError, InputError

SMALL = dict(size="48x48", motion={"end": 3}, formats=("png",), glb=False)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    from rig2wave.assets import example_paths

    p = example_paths()
    out = tmp_path_factory.mktemp("api") / "char"
    ch = rig2wave.build(p["drawing"], joints=p["joints"], hair_front=p["hair_front"], sdi_front=p["sdi_front"],
                        out=out)
    return ch, out


def test_build_returns_the_character_it_saves(built, capsys):
    ch, out = built
    assert isinstance(ch, rig2wave.Character)
    back = rig2wave.load_character(out)
    assert np.array_equal(back.mesh.vertices, ch.mesh.vertices) and np.array_equal(back.skin_weights, ch.skin_weights)
    run = json.loads((out / "run.json").read_text())
    assert run["command"] == "build" and set(run["timings_s"]) >= {"drawing", "reconstruct", "weights", "save"}
    assert capsys.readouterr().err == ""  # no bars and no info lines unless asked


def test_animate_round_trip_and_cli_writes_the_same_frames(built, tmp_path, capsys):
    from rig2wave.cli import main

    ch, char_dir = built
    anim = rig2wave.animate(ch, "wave", out=tmp_path / "a", **SMALL)
    assert capsys.readouterr().err == ""
    assert isinstance(anim, rig2wave.Animation) and anim.character is ch
    assert (anim.num_frames, anim.size, len(anim.frames)) == (3, (48, 48), 3)
    frames = anim.frames.array()
    assert frames.shape == (3, 48, 48, 3) and frames.dtype == np.uint8
    assert np.array_equal(np.asarray(anim.frames)[2], anim.frames[-1])
    assert anim.guidance["depth"][1].dtype == np.uint16 and anim.guidance["pose"][0].shape == (48, 48, 3)
    assert anim.mp4 is None and anim.glb is None and "render" in anim.timings_s
    assert anim.record["config"]["motion"]["end"] == 3 and anim.record["num_frames"] == 3
    # reopening the folder reads the same animation
    again = rig2wave.open_animation(anim.path)
    assert np.array_equal(again.frames.array(), frames)
    assert again.load_character().mesh.num_vertices == ch.mesh.num_vertices
    # the CLI runs the same entry point: identical frames from the saved character folder
    rc = main(["animate", str(char_dir), "--motion", "wave", "--size", "48x48", "--end", "3", "--format", "png",
               "--no-glb", "--quiet", "--out", str(tmp_path / "b")])
    assert rc == 0
    cli = rig2wave.open_animation(tmp_path / "b")
    assert all(p.read_bytes() == q.read_bytes() for p, q in zip(cli.frames.paths, anim.frames.paths))
    assert cli.record["config"] == anim.record["config"]


def test_temporary_animation_lives_as_long_as_its_object(built, tmp_path):
    ch, char_dir = built
    anim = rig2wave.animate(char_dir, "idle", size="32x32", motion={"end": 2}, formats=("png",), glb=False,
                            write_guidance=False)
    path = anim.path
    assert anim.frames[0].shape == (32, 32, 3) and (path / "character" / "character.json").is_file()
    kept = rig2wave.animate(ch, "idle", size="32x32", motion={"end": 2}, formats=("png",), glb=False,
                            write_guidance=False)
    kept.keep_temporary(tmp_path / "kept")
    del anim, kept
    gc.collect()
    assert not path.exists() and (tmp_path / "kept" / "frames" / "0001.png").is_file()


def test_bad_options_are_config_errors_before_any_work(built, tmp_path):
    ch, _ = built
    with pytest.raises(ConfigError, match="unknown key"):
        rig2wave.animate(ch, "wave", out=tmp_path / "x", sizes="48x48")
    with pytest.raises(ConfigError, match="size"):
        rig2wave.animate(ch, "wave", out=tmp_path / "x", size="huge")
    with pytest.raises(InputError, match="not an animation folder"):
        rig2wave.open_animation(tmp_path)
    assert not (tmp_path / "x").exists()


def test_entry_points_are_the_modules_and_show_their_signatures():
    import inspect

    import rig2wave.animate as animate_module
    import rig2wave.build as build_module

    assert rig2wave.build is build_module and rig2wave.animate is animate_module  # callable modules
    assert "drawing" in inspect.signature(rig2wave.build).parameters
    assert list(inspect.signature(rig2wave.animate).parameters)[:2] == ["character", "motion"]


def test_the_notebook_style_example_runs(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    import os

    repo = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(repo / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, str(repo / "docs" / "examples" / "api.py"), str(tmp_path / "ex")],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""  # quiet by default
    assert "12 frames at 30.0 fps" in r.stdout and (tmp_path / "ex" / "wave" / "video.mp4").is_file()


def test_sprite_sheet_through_the_api_and_the_cli(built, tmp_path, capsys):
    """format "sheet": the atlas holds the frames exactly (JSON table -> rectangles), the CLI writes the same
    bytes, and a page smaller than a frame is refused before any work, naming the value and the fix."""
    from PIL import Image

    from rig2wave.cli import main

    ch, char_dir = built
    anim = rig2wave.animate(ch, "wave", out=tmp_path / "a", **dict(SMALL, formats=("png", "sheet")))
    (table,) = anim.sheet
    t = json.loads(table.read_text())
    page = np.asarray(Image.open(table.with_suffix(".png")))
    for key, v in t["frames"].items():
        r = v["frame"]
        assert np.array_equal(page[r["y"]:r["y"] + r["h"], r["x"]:r["x"] + r["w"]], anim.frames[v["index"]])
    assert t["meta"]["frame_count"] == 3 and t["meta"]["frameTags"][0]["name"] == "wave"
    rc = main(["animate", str(char_dir), "--motion", "wave", "--size", "48x48", "--end", "3", "--format", "sheet",
               "--sheet-max-size", "256", "--no-glb", "--quiet", "--out", str(tmp_path / "b")])
    assert rc == 0 and (tmp_path / "b" / "sheet" / "sheet.png").read_bytes() == table.with_suffix(".png").read_bytes()
    capsys.readouterr()
    rc = main(["animate", str(char_dir), "--motion", "wave", "--size", "300x300", "--end", "3", "--format", "sheet",
               "--sheet-max-size", "256", "--no-glb", "--quiet", "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert rc == 2 and "sheet_max_size = 256 is smaller than a 300x300 frame; raise --sheet-max-size" in err
    assert not (tmp_path / "c").exists()
    with pytest.raises(ConfigError, match="sheet_max_size"):
        rig2wave.animate(ch, "wave", out=tmp_path / "d", sheet_max_size=100)
