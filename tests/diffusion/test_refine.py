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


def seeded_runs(argv, tmp_path):
    """Run ``argv`` into tmp_path/a and /b with --seed 5 and into /c with --seed 6: a and b must be the same
    frames, c different ones. -> a's frames."""
    for name, seed in (("a", "5"), ("b", "5"), ("c", "6")):
        assert main(argv + ["--seed", seed, "--out", str(tmp_path / name)]) == 0
    a, b, c = (frames(tmp_path / n) for n in "abc")
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    return a


def test_refine_cli_end_to_end_deterministic(tmp_path, tiny_weights):
    anim = write_guidance(tmp_path / "anim", num_frames=6)
    argv = ["refine", str(anim), "--weights", str(tiny_weights), "--context", "4", "--overlap", "2", *ARGS]
    a = seeded_runs(argv, tmp_path)
    assert len(a) == 6 and a[0].shape == (64, 64, 3)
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


FAST = ["--model-size", "64", "64", "--steps", "4", "--quiet"]


def test_refine_released_preset_end_to_end_deterministic(tmp_path, tiny_weights):
    """--preset released: one pass over every 2nd guidance frame, seamless-clone Poisson, sampled VAE
    posterior, 512x512 frames; the same seed gives the same files; the Python config is the same. (8 frames
    instead of the preset's 32 to keep the test small; select_frames' 32-frame rule is tested on its own.)"""
    from rig2wave.config import to_dict
    from rig2wave.diffusion.pipeline import RefineConfig

    anim = write_guidance(tmp_path / "anim", num_frames=20, size=(48, 48), fps=16.0)
    argv = ["refine", str(anim), "--weights", str(tiny_weights), "--preset", "released", "--max-frames", "8", *FAST]
    a = seeded_runs(argv, tmp_path)
    assert len(a) == 8 and a[0].shape == (512, 512, 3)
    rec = json.loads((tmp_path / "a" / "run.json").read_text())
    assert rec["guidance_frames"] == list(range(0, 15, 2)) and rec["fps"] == 8.0
    assert [w["frames"] for w in rec["windows"]] == [[0, 8]]  # one pass
    want = to_dict(RefineConfig.released(model_size=(64, 64), steps=4, max_frames=8))
    assert rec["config"]["refine"] == want
    sdi = want["sdi"]
    assert (sdi["alpha"], sdi["beta"], sdi["poisson"]) == (0.8, 0.6, "seamless-clone")
    assert (want["vae_posterior"], want["resample"], want["pose_resize"]) == ("sample", "released", "nearest")
    assert len(list((tmp_path / "a" / "inpainted").glob("*.png"))) == 8
    assert RefineConfig.released().max_frames == 32 and RefineConfig.released().context == 32


def test_refine_default_and_released_differ_and_flags_override_the_preset(tmp_path, tiny_weights):
    anim = write_guidance(tmp_path / "anim", num_frames=3)
    base = ["refine", str(anim), "--weights", str(tiny_weights), *FAST, "--seed", "1"]
    assert main(base + ["--out", str(tmp_path / "d")]) == 0
    assert main(base + ["--preset", "released", "--output-size", "64", "64", "--poisson", "keep-coarse",
                        "--out", str(tmp_path / "r")]) == 0
    rec = json.loads((tmp_path / "r" / "run.json").read_text())["config"]["refine"]
    assert rec["sdi"]["poisson"] == "keep-coarse" and rec["output_size"] == [64, 64] and rec["frame_interval"] == 2
    d, r = frames(tmp_path / "d"), frames(tmp_path / "r")
    assert len(d) == len(r) == 3 and not all(np.array_equal(x, y) for x, y in zip(d, r))


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_refine_precision_on_the_cpu(tmp_path, tiny_weights, precision, capsys):
    """The whole path (weights loaded in the precision, UNets and VAE decode under autocast) in fp32 and
    bf16 on the CPU, deterministic; the estimated peak memory is printed before the run."""
    anim = write_guidance(tmp_path / "anim", num_frames=2)
    argv = ["refine", str(anim), "--weights", str(tiny_weights), "--model-size", "64", "64", "--steps", "4",
            "--precision", precision, "--seed", "2"]
    assert main(argv + ["--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "estimated peak" in err and precision in err
    assert main(argv + ["--out", str(tmp_path / "b"), "--quiet"]) == 0
    a, b = frames(tmp_path / "a"), frames(tmp_path / "b")
    assert len(a) == 2 and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert json.loads((tmp_path / "a" / "run.json").read_text())["config"]["refine"]["precision"] == precision


def test_refine_device_errors_are_one_line(tmp_path, tiny_weights, capsys):
    anim = write_guidance(tmp_path / "anim", num_frames=2)
    base = ["refine", str(anim), "--weights", str(tiny_weights), *FAST]
    if not torch.cuda.is_available():
        assert main(base + ["--device", "cuda"]) == 2
        err = capsys.readouterr().err.strip()
        assert "no CUDA device" in err and "--device cpu" in err and len(err.splitlines()) == 1
    assert main(base + ["--precision", "fp16"]) == 2  # on the CPU
    err = capsys.readouterr().err.strip()
    assert "fp16" in err and "bf16" in err and len(err.splitlines()) == 1
    assert main(base + ["--device", "gpu0"]) == 2
    assert "cuda:N" in capsys.readouterr().err
    assert not (anim / "refined").exists()


def test_refine_refuses_when_the_estimate_does_not_fit(tmp_path, tiny_weights, monkeypatch):
    import rig2wave.diffusion.pipeline as pipeline
    from rig2wave.errors import ConfigError

    anim = write_guidance(tmp_path / "anim", num_frames=2)
    monkeypatch.setattr(pipeline, "available_bytes", lambda device: 1000)
    cfg = pipeline.replace(pipeline.RefineConfig(), model_size=(64, 64), steps=4)
    with pytest.raises(ConfigError, match="needs an estimated .* GiB .*bf16"):
        pipeline.refine(anim, tiny_weights, cfg)
    assert not (anim / "refined").exists()
