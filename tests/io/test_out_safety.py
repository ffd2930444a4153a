"""atomic_dir / atomic_path refuse to destroy what rig2wave did not write (QA data-loss findings)."""

import json

import pytest

from rig2wave.errors import InputError
from rig2wave.io.files import atomic_dir, atomic_path, is_rig2wave_output

RUN = {"format_version": 1, "rig2wave": "0.1", "command": "animate"}


def _output(d, files=("a.txt",)):
    d.mkdir(parents=True)
    (d / "run.json").write_text(json.dumps(RUN))
    for f in files:
        (d / f).write_text("old")
    return d


def test_refuses_foreign_folder(tmp_path):
    d = tmp_path / "photos"
    d.mkdir()
    (d / "holiday.jpg").write_text("precious")
    with pytest.raises(InputError, match="refusing to replace .*photos.*did not write"):
        with atomic_dir(d) as tmp:
            (tmp / "x").write_text("new")
    assert (d / "holiday.jpg").read_text() == "precious"
    (d / "run.json").write_text('{"command": "animate"}')  # no rig2wave markers: still foreign
    with pytest.raises(InputError, match="did not write"):
        with atomic_dir(d):
            pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos"]


def test_empty_and_previous_output_are_replaced(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with atomic_dir(empty) as tmp:
        (tmp / "x").write_text("new")
    assert (empty / "x").read_text() == "new"
    prev = _output(tmp_path / "prev")
    with atomic_dir(prev) as tmp:
        (tmp / "b.txt").write_text("new")
    assert sorted(p.name for p in prev.iterdir()) == ["b.txt"]
    char = tmp_path / "char"
    char.mkdir()
    (char / "character.json").write_text(json.dumps({"format_version": 1, "rig2wave": "0.1"}))
    assert is_rig2wave_output(char)
    with atomic_dir(char) as tmp:
        (tmp / "character.json").write_text("{}")
    assert (char / "character.json").read_text() == "{}"


def test_nested_results_are_kept(tmp_path):
    anim = _output(tmp_path / "anim")
    _output(anim / "refined", files=("video.mp4",))
    (anim / "scratch").mkdir()  # not a rig2wave output: replaced like any old content
    with atomic_dir(anim) as tmp:
        (tmp / "run.json").write_text(json.dumps(RUN))
    assert (anim / "refined" / "video.mp4").read_text() == "old"
    assert not (anim / "scratch").exists() and not (anim / "a.txt").exists()
    with atomic_dir(anim) as tmp:  # the new output has its own refined/: that one wins
        (tmp / "refined").mkdir()
    assert list((anim / "refined").iterdir()) == []


def test_protected_inputs(tmp_path):
    anim = _output(tmp_path / "anim")
    for out in (anim, tmp_path):
        with pytest.raises(InputError, match="holds the input"):
            with atomic_dir(out, protect=[anim]):
                pass
    assert (anim / "a.txt").read_text() == "old"
    with atomic_dir(anim / "refined", protect=[anim]) as tmp:  # beside/inside an input is fine
        (tmp / "v").write_text("1")
    assert (anim / "refined" / "v").exists()


def test_dot_and_dotdot(tmp_path, monkeypatch):
    work = _output(tmp_path / "work")
    monkeypatch.chdir(work)
    for out in (".", ".."):
        with pytest.raises(InputError, match="current folder"):
            with atomic_dir(out):
                pass
    with atomic_dir("sub/../res") as tmp:  # relative paths are resolved
        (tmp / "x").write_text("1")
    assert (work / "res" / "x").exists() and (work / "a.txt").exists()


def test_file_given_as_folder(tmp_path):
    f = tmp_path / "f.txt"
    f.write_text("keep")
    with pytest.raises(InputError, match="not a folder"):
        with atomic_dir(f):
            pass
    assert f.read_text() == "keep"


def test_atomic_path_errors(tmp_path):
    with pytest.raises(InputError, match=str(tmp_path)):
        with atomic_path(tmp_path) as tmp:
            tmp.write_text("x")
    with pytest.raises(InputError, match="/proc/x.json"):
        with atomic_path("/proc/x.json") as tmp:
            tmp.write_text("x")
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="file/x.json"):
        with atomic_path(tmp_path / "file" / "x.json"):
            pass
