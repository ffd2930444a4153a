"""The issue's required check: a tiny CPU configuration trains on a dataset built from the bundled
example and ../shared/data, and its validation loss on held-out clips (a character it never saw)
falls measurably below the untrained model's."""

import json
import shutil

import pytest

pytest.importorskip("torch")

from rig2wave.cli import main  # noqa: E402
from rig2wave.training.manifest import read_manifest  # noqa: E402
from rig2wave.training.train import read_csv  # noqa: E402


def test_tiny_training_on_built_dataset_lowers_heldout_loss(shared_data, tmp_path):
    from rig2wave.assets import example_paths

    drawings = tmp_path / "drawings"
    shutil.copytree(example_paths()["drawing"].parent, drawings / "example")
    shutil.copytree(shared_data / "characters" / "char1", drawings / "char1")
    ds, run = tmp_path / "ds", tmp_path / "run"
    assert main(["dataset", "build", "--drawings", str(drawings), "--motions", "wave", "--out", str(ds),
                 "--size", "64x64", "--fps", "8", "--max-frames", "8", "--turntable-frames", "8",
                 "--eval-characters", "char1", "--quiet"]) == 0
    recs = read_manifest(ds)
    assert {(r["character"], r["split"]) for r in recs} == {("example", "train"), ("char1", "eval")}
    assert len(recs) == 4
    assert main(["train", "--dataset", str(ds), "--out", str(run), "--steps", "60", "--lr", "3e-3",
                 "--warmup-steps", "2", "--num-frames", "4", "--size", "64x64", "--val-every", "20",
                 "--val-samples", "4", "--save-every", "60", "--device", "cpu", "--verify", "checksums",
                 "--quiet"]) == 0
    vals = [float(r["val_loss"]) for r in read_csv(run / "loss.csv") if r["val_loss"]]
    assert len(vals) == 4  # step 0 (untrained), 20, 40, 60
    assert vals[-1] < 0.95 * vals[0], vals  # measured here: 0.694 -> 0.606
    summary = json.loads((run / "summary.json").read_text())
    assert summary["val_loss_initial"] == pytest.approx(vals[0], abs=1e-6)
