"""`rig2wave build --out` never replaces the folder holding its inputs or foreign files."""

import shutil

from rig2wave.assets import example_paths
from rig2wave.cli import main


def test_build_refuses_out_holding_inputs(tmp_path, capsys):
    src = tmp_path / "art"
    src.mkdir()
    drawing = shutil.copy(example_paths()["drawing"], src / "drawing.png")
    for out in (src, tmp_path):
        assert main(["build", str(drawing), "--out", str(out), "--quiet"]) == 2
        assert "holds the input" in capsys.readouterr().err
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    assert main(["build", str(drawing), "--out", str(tmp_path / "foreign"), "--quiet"]) == 2
    assert "did not write" in capsys.readouterr().err
    assert sorted(p.name for p in src.iterdir()) == ["drawing.png"]
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "mine"
