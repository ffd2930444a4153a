"""One output guard for every writing command (issue 9, "data lost or overwritten" 1-6): inputs inside
--out, folders of foreign files and existing files are refused; stale temp folders of dead processes go."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rig2wave.cli import main
from rig2wave.errors import InputError
from rig2wave.io.files import _host, atomic_dir, remove_stale_temps

RUN = {"format_version": 1, "rig2wave": "0.1", "command": "animate"}
SMALL = ["--size", "64x64", "--end", "2", "--quiet", "--no-glb", "--format", "png"]


def _tree(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _user_folder(d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    for n in ("summary.json", "preview.png", "manifest.jsonl", "notes.txt"):
        (d / n).write_text(f"user's {n}")
    return d


def pid_of_dead_child() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("rig2wave: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_dataset_build_refuses_a_folder_of_user_files(tmp_path, capsys):
    (tmp_path / "drawings").mkdir()
    out = _user_folder(tmp_path / "mine")
    before = _tree(tmp_path)
    assert main(["dataset", "build", "--drawings", str(tmp_path / "drawings"), "--motions", "wave",
                 "--out", str(out)]) == 2
    assert "did not write" in _error(capsys)
    assert _tree(tmp_path) == before
    anim = tmp_path / "anim"  # another command's output is not a dataset either
    anim.mkdir()
    (anim / "run.json").write_text(json.dumps(RUN))
    assert main(["dataset", "build", "--drawings", str(tmp_path / "drawings"), "--motions", "wave",
                 "--out", str(anim)]) == 2
    assert "another rig2wave command" in _error(capsys)
    assert main(["dataset", "build", "--drawings", str(tmp_path / "drawings"), "--motions", "wave",
                 "--out", str(tmp_path)]) == 2  # holds the drawings
    assert "holds the input" in _error(capsys)


def test_dataset_merge_refuses_a_folder_that_is_no_dataset(tmp_path, capsys):
    out = _user_folder(tmp_path / "mine")
    before = _tree(out)
    assert main(["dataset", "merge", str(out)]) == 2
    assert "not a dataset folder" in _error(capsys)
    assert _tree(out) == before


def test_animate_refuses_a_drawing_inside_out(tmp_path, capsys):
    from rig2wave.assets import example_paths

    out = tmp_path / "OUT"
    out.mkdir()
    (out / "run.json").write_text(json.dumps(RUN))  # an earlier output, replaceable as a whole ...
    shutil.copy(example_paths()["drawing"], out / "my_drawing.png")  # ... but it now holds the drawing
    before = _tree(tmp_path)
    assert main(["animate", str(out / "my_drawing.png"), "--motion", "wave", *SMALL, "--out", str(out)]) == 2
    assert "holds the input" in _error(capsys)
    assert _tree(tmp_path) == before


def test_animate_library_protects_its_inputs(tmp_path):
    sys.path.insert(0, str(Path(__file__).parents[1] / "render"))
    from synthetic import boxes_character

    from rig2wave.animate import AnimateConfig, animate
    from rig2wave.domain import rest_motion

    c = boxes_character()
    out = tmp_path / "OUT"
    out.mkdir()
    (out / "run.json").write_text(json.dumps(RUN))
    (out / "drawing.png").write_text("precious")
    with pytest.raises(InputError, match="holds the input"):
        animate(c, rest_motion(c.skeleton, 2, fps=8.0), AnimateConfig(size="32x32", glb=False), out,
                protect=[out / "drawing.png"])
    assert (out / "drawing.png").read_text() == "precious"


def test_animate_character_dir_into_itself_is_refused(tmp_path, capsys):
    char = tmp_path / "CHAR"
    char.mkdir()
    (char / "character.json").write_text(json.dumps({"format_version": 1, "rig2wave": "0.1"}))
    (char / "preview.png").write_text("the character's preview")
    before = _tree(tmp_path)
    assert main(["animate", str(char), "--motion", "wave", *SMALL, "--out", str(char)]) == 2
    assert "holds the input" in _error(capsys)
    assert main(["animate", str(char), "--motion", "wave", *SMALL, "--out", str(char / "anim")]) == 2
    assert "inside the input folder" in _error(capsys)
    assert _tree(tmp_path) == before and sorted(p.name for p in char.iterdir()) == ["character.json", "preview.png"]


def test_evaluate_does_not_overwrite_an_existing_file(tmp_path, capsys):
    run_json = tmp_path / "anim" / "run.json"
    run_json.parent.mkdir()
    run_json.write_text(json.dumps(RUN))
    assert main(["evaluate", str(tmp_path / "anim"), "--reference", str(tmp_path / "anim"),
                 "--out", str(run_json)]) == 2
    assert "exists; pass --overwrite" in _error(capsys)
    assert json.loads(run_json.read_text()) == RUN
    assert main(["evaluate", str(tmp_path / "anim"), "--reference", str(tmp_path / "anim"),
                 "--out", str(tmp_path / "anim")]) == 2
    assert "is a folder" in _error(capsys)


def test_motions_preview_and_export_guard(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("keep")
    assert main(["motions", "--preview", str(f)]) == 2
    assert "not a folder" in _error(capsys)
    mine = _user_folder(tmp_path / "mine")
    assert main(["motions", "--preview", str(mine)]) == 2
    assert "did not write" in _error(capsys)
    (tmp_path / "exp").mkdir()
    (tmp_path / "exp" / "wave.bvh").write_text("my own wave")
    assert main(["motions", "--export", str(tmp_path / "exp")]) == 2
    assert "--overwrite" in _error(capsys)
    assert [p.name for p in (tmp_path / "exp").iterdir()] == ["wave.bvh"]
    assert (tmp_path / "exp" / "wave.bvh").read_text() == "my own wave" and f.read_text() == "keep"
    assert main(["motions", "--export", str(tmp_path / "exp"), "--overwrite"]) == 0
    assert (tmp_path / "exp" / "wave.bvh").read_text().startswith("HIERARCHY")


def test_train_refuses_a_folder_of_user_files(tmp_path, capsys):
    (tmp_path / "ds").mkdir()
    out = _user_folder(tmp_path / "mine")
    before = _tree(tmp_path)
    assert main(["train", "--dataset", str(tmp_path / "ds"), "--out", str(out), "--quiet"]) == 2
    assert "did not write" in _error(capsys)
    assert main(["train", "--dataset", str(tmp_path / "ds"), "--out", str(tmp_path), "--quiet"]) == 2
    assert "holds the input" in _error(capsys)
    assert _tree(tmp_path) == before


def test_build_refuses_out_holding_its_build_config(tmp_path, capsys):
    from rig2wave.assets import example_paths

    out = tmp_path / "OUT"
    out.mkdir()
    (out / "character.json").write_text(json.dumps({"format_version": 1, "rig2wave": "0.1"}))
    (out / "b.yaml").write_text("rig: {}\n")
    assert main(["build", str(example_paths()["drawing"]), "--build-config", str(out / "b.yaml"),
                 "--out", str(out)]) == 2
    assert "holds the input" in _error(capsys)
    assert (out / "b.yaml").read_text() == "rig: {}\n"


def test_killed_run_leaves_a_temp_folder_the_next_run_removes(tmp_path):
    out = tmp_path / "anim"
    code = ("import os, sys\nfrom rig2wave.io.files import atomic_dir\n"
            "with atomic_dir(sys.argv[1]) as t:\n    (t / 'frame.png').write_bytes(b'x' * 1000)\n"
            "    os.kill(os.getpid(), 9)\n")
    r = subprocess.run([sys.executable, "-c", code, str(out)], env={**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(__file__).parents[2] / "src"), os.environ.get("PYTHONPATH", "")])})
    assert r.returncode == -9
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".anim.tmp.")]
    assert len(stale) == 1 and (stale[0] / "frame.png").exists()
    live = tmp_path / f".anim.tmp.{_host()}.{os.getpid()}.abc"  # a running process's: kept
    other = tmp_path / f".anim.tmp.otherhost.{pid_of_dead_child()}.abc"  # another machine's: kept
    live.mkdir()
    other.mkdir()
    with atomic_dir(out) as tmp:
        (tmp / "x").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["anim", live.name, other.name])
    assert (out / "x").read_text() == "new"


def test_a_dead_runs_moved_aside_output_is_restored(tmp_path):
    old = tmp_path / f".anim.old.{_host()}.{pid_of_dead_child()}.xyz"
    old.mkdir()
    (old / "run.json").write_text(json.dumps(RUN))
    remove_stale_temps(tmp_path / "anim")
    assert json.loads((tmp_path / "anim" / "run.json").read_text()) == RUN and not old.exists()


def test_killed_single_file_write_leaves_a_temp_the_next_write_removes(tmp_path):
    from rig2wave.io.files import write_json

    code = ("import os, sys\nfrom rig2wave.io.files import atomic_path\n"
            "with atomic_path(sys.argv[1]) as t:\n    t.write_bytes(b'x' * 1000)\n    os.kill(os.getpid(), 9)\n")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "report.json")], env={**os.environ, "PYTHONPATH":
                       os.pathsep.join([str(Path(__file__).parents[2] / "src"), os.environ.get("PYTHONPATH", "")])})
    assert r.returncode == -9
    stale = [p.name for p in tmp_path.iterdir()]
    assert len(stale) == 1 and stale[0].startswith(f".report.tmp.{_host()}.") and stale[0].endswith(".json")
    keep = [f".report.tmp.{_host()}.{os.getpid()}.abcdefgh.json",  # a running process's
            f".report.tmp.otherhost.{pid_of_dead_child()}.abcdefgh.json",  # another machine's
            ".report.json.tmp", ".notes.tmp.txt", "report.tmp.json"]  # not our naming: the user's
    for n in keep:
        (tmp_path / n).write_text("someone's")
    dead = pid_of_dead_child()
    (tmp_path / f".old.tmp.{_host()}.{dead}.abcdefgh").mkdir()  # a folder is not a temp file
    (tmp_path / f".link.tmp.{_host()}.{dead}.abcdefgh.json").symlink_to(tmp_path / "report.tmp.json")
    write_json(tmp_path / "other.json", {"a": 1})  # any write into the folder cleans it
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        keep + ["other.json", f".old.tmp.{_host()}.{dead}.abcdefgh", f".link.tmp.{_host()}.{dead}.abcdefgh.json"])
    assert all((tmp_path / n).read_text() == "someone's" for n in keep)


def test_old_named_temp_folders_are_removed_only_when_provably_ours(tmp_path):
    import time

    def old_temp(name: str, marker: bool, age_s: float) -> Path:
        d = tmp_path / name
        (d / "frames").mkdir(parents=True)
        (d / "frames" / "0000.png").write_bytes(b"x")
        if marker:
            (d / "character").mkdir()
            (d / "character" / "character.json").write_text(json.dumps({"format_version": 1, "rig2wave": "0.1"}))
        t = time.time() - age_s
        for p in [d, *d.rglob("*")]:
            os.utime(p, (t, t))
        return d

    day = 24 * 3600
    gone = old_temp(".anim.tmp.k3j_x9a2", True, 2 * day)  # an earlier version's kill -9 leftover
    kept = [old_temp(".anim.tmp.abcdefgh", False, 2 * day),  # no rig2wave marker: not provably ours
            old_temp(".anim.tmp.zzzzzzzz", True, 60),  # changed a minute ago: may be a live run
            old_temp(".other.tmp.abcdefgh", True, 2 * day),  # another output's
            old_temp(".anim.tmp.abcdefghi", True, 2 * day)]  # not tempfile's naming
    with atomic_dir(tmp_path / "anim") as tmp:
        (tmp / "run.json").write_text(json.dumps(RUN))
    assert not gone.exists() and all(d.is_dir() for d in kept)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["anim"] + [d.name for d in kept])


def test_video_and_sheet_writers_name_their_temp_folders_for_cleanup(tmp_path):
    import numpy as np

    from rig2wave.io.sheet import SheetWriter
    from rig2wave.io.video import VideoWriter

    w = VideoWriter(tmp_path / "v.gif", 10)
    s = SheetWriter(tmp_path / "sheet", 10)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert [n.split(".")[:5] for n in names] == [["", "sheet", "tmp", _host(), str(os.getpid())],
                                                 ["", "v", "gif", "tmp", _host()]]
    w.append(np.zeros((16, 16, 3), np.uint8))
    w.close()
    s.append(np.zeros((16, 16, 3), np.uint8))
    s.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet", "v.gif"]


def test_export_bvh_replaces_an_existing_file_only_with_overwrite(tmp_path):
    sys.path.insert(0, str(Path(__file__).parents[1] / "render"))
    from synthetic import boxes_character

    from rig2wave.animate import AnimateConfig, animate
    from rig2wave.domain import rest_motion

    c = boxes_character()
    bvh = tmp_path / "mine.bvh"
    bvh.write_text("my own motion")
    cfg = dict(size="32x32", glb=False, formats=("png",), write_guidance=False, export_bvh=str(bvh))
    with pytest.raises(InputError, match="--export-bvh '.*mine.bvh' exists; pass --overwrite to replace it"):
        animate(c, rest_motion(c.skeleton, 2, fps=8.0), AnimateConfig(**cfg), tmp_path / "a")
    assert bvh.read_text() == "my own motion" and not (tmp_path / "a").exists()
    animate(c, rest_motion(c.skeleton, 2, fps=8.0), AnimateConfig(**cfg, overwrite=True), tmp_path / "a")
    assert bvh.read_text().startswith("HIERARCHY")


def test_edit_refuses_a_folder_of_user_files_and_its_inputs(tmp_path, capsys):
    anim = tmp_path / "anim"
    (anim / "character").mkdir(parents=True)
    (anim / "run.json").write_text(json.dumps(dict(RUN, config={})))
    edited = anim / "edited.png"
    edited.write_text("the user's repainted drawing")
    mine = _user_folder(tmp_path / "mine")
    before = _tree(tmp_path)
    assert main(["edit", str(anim), "--drawing", str(edited), "--out", str(mine), "--quiet"]) == 2
    assert "did not write" in _error(capsys)
    assert main(["edit", str(anim), "--drawing", str(edited), "--out", str(anim), "--quiet"]) == 2
    assert "holds the input" in _error(capsys)
    assert _tree(tmp_path) == before
