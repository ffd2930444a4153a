"""`rig2wave refine` CLI: end to end with the tiny random models saved by save_pretrained, and its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
weights = pytest.importorskip("rig2wave.diffusion.weights")

from fakes import write_guidance  # noqa: E402

from rig2wave.cli import main  # noqa: E402
from rig2wave.io.files import read_image  # noqa: E402

ARGS = ["--model-size", "64", "64", "--steps", "4", "--alpha", "0.75", "--beta", "0.25", "--quiet"]


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory):
    return weights.save_pretrained(weights.tiny_models(seed=0), tmp_path_factory.mktemp("w") / "tiny")


def frames(out):
    return [read_image(p) for p in sorted((out / "frames").glob("*.png"))]


def test_refine_cli_end_to_end_deterministic(tmp_path, tiny_weights):
    anim = write_guidance(tmp_path / "anim", num_frames=6)
    argv = ["refine", str(anim), "--weights", str(tiny_weights), "--context", "4", "--overlap", "2", *ARGS]
    assert main(argv + ["--seed", "5", "--out", str(tmp_path / "a")]) == 0
    assert main(argv + ["--seed", "5", "--out", str(tmp_path / "b")]) == 0
    assert main(argv + ["--seed", "6", "--out", str(tmp_path / "c")]) == 0
    a, b, c = (frames(tmp_path / n) for n in "abc")
    assert len(a) == 6 and a[0].shape == (64, 64, 3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    assert len(list((tmp_path / "a" / "inpainted").glob("*.png"))) == 6
    rec = json.loads((tmp_path / "a" / "run.json").read_text())
    assert rec["command"] == "refine" and rec["variant"] == "bld_rs_rd"
    assert [w["frames"] for w in rec["windows"]] == [[0, 4], [2, 6]]
    assert rec["forwards_total"] == 2 * 2 * (2 * 4 + 3 - 2 * 1)  # 2 windows, CFG, 2T + k_a - 2 k_b
    assert rec["config"]["refine"]["sdi"]["alpha"] == 0.75


def test_refine_cli_errors(tmp_path, tiny_weights, capsys):
    anim = write_guidance(tmp_path / "anim", num_frames=2)
    assert main(["refine", str(anim), "--weights", str(tmp_path / "nope"), *ARGS]) == 2
    assert "nope" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["refine", str(anim), "--weights", str(empty), *ARGS]) == 2
    err = capsys.readouterr().err
    assert "rigging2waving_non_ema_00040000.pth" in err and "unianimate_16f_32f_non_ema_223000.pth" in err
    assert main(["refine", str(anim), "--weights", str(tiny_weights), "--variant", "blend", *ARGS]) == 2
    assert "variant" in capsys.readouterr().err
    assert main(["refine", str(tmp_path), "--weights", str(tiny_weights), *ARGS]) == 2
    assert "not an animation folder" in capsys.readouterr().err
    assert not (anim / "refined").exists()  # nothing half-written


def test_refine_cli_mismatching_weights(tmp_path, tiny_weights, capsys):
    import shutil

    from safetensors.torch import load_file, save_file

    bad = tmp_path / "bad"
    shutil.copytree(tiny_weights, bad)
    state = load_file(str(bad / "v_theta.safetensors"))
    dropped = sorted(state)[0]
    del state[dropped]
    save_file(state, str(bad / "v_theta.safetensors"))
    anim = write_guidance(tmp_path / "anim", num_frames=2)
    assert main(["refine", str(anim), "--weights", str(bad), *ARGS]) == 2
    err = capsys.readouterr().err
    assert "v_theta.safetensors" in err and dropped in err


@pytest.mark.slow
def test_refine_bundled_example_guidance(tmp_path, tiny_weights):
    """The real `animate` output of the bundled example (rig2wave demo) refines deterministically."""
    pytest.importorskip("rig2wave.assets")
    anim = tmp_path / "demo"
    assert main(["demo", "--out", str(anim), "--size", "64x64", "--end", "4", "--no-glb", "--quiet"]) == 0
    argv = ["refine", str(anim), "--weights", str(tiny_weights), *ARGS, "--seed", "1"]
    assert main(argv + ["--out", str(tmp_path / "a")]) == 0
    assert main(argv + ["--out", str(tmp_path / "b")]) == 0
    a, b = frames(tmp_path / "a"), frames(tmp_path / "b")
    assert len(a) == 4 and a[0].shape == (64, 64, 3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    rec = json.loads((tmp_path / "a" / "run.json").read_text())
    assert rec["forwards_total"] == 2 * (2 * 4 + 3 - 2 * 1)


def test_refine_cli_yaml_config_with_flag_override(tmp_path, tiny_weights):
    anim = write_guidance(tmp_path / "anim", num_frames=2)
    yml = tmp_path / "refine.yaml"
    yml.write_text("model_size: [64, 64]\nsdi:\n  alpha: 0.75\n  beta: 0.25\n  steps: 4\n  variant: bld_rs\n")
    assert main(["refine", str(anim), "--weights", str(tiny_weights), "--config", str(yml), "--beta", "0.5",
                 "--no-mask-background", "--quiet"]) == 0
    rec = json.loads((anim / "refined" / "run.json").read_text())
    sdi = rec["config"]["refine"]["sdi"]
    assert (sdi["alpha"], sdi["beta"], sdi["steps"], sdi["variant"]) == (0.75, 0.5, 4, "bld_rs")
    assert rec["mask"] == "M = SDI" and rec["forwards_total"] == 2 * (4 + 3 - 2)  # Bld+RS: T + k_a - k_b
    assert not (anim / "refined" / "inpainted").exists()
