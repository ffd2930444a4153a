"""`rig2wave refine ANIM --out ANIM` (or the weights folder) is refused before anything is loaded."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

from fakes import write_guidance  # noqa: E402

from rig2wave.cli import main  # noqa: E402


def test_refine_refuses_out_over_its_inputs(tmp_path, capsys):
    anim = write_guidance(tmp_path / "anim", num_frames=2)
    weights = tmp_path / "w"
    weights.mkdir()
    (weights / "x.pth").write_text("not loaded")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    for out in (anim, tmp_path, weights):
        assert main(["refine", str(anim), "--weights", str(weights), "--out", str(out), "--quiet"]) == 2
        assert "holds the input" in capsys.readouterr().err
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
