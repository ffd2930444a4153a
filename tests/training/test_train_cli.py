"""rig2wave train: CLI/YAML config, export, validation video, bad input, out of memory, DDP."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rig2wave.cli import main  # noqa: E402
from rig2wave.errors import InputError, Rig2WaveError  # noqa: E402
from rig2wave.training import train as tr  # noqa: E402
from rig2wave.training.augment import AugmentConfig  # noqa: E402
from rig2wave.training.data import DataConfig  # noqa: E402

TINY = ["--num-frames", "2", "--size", "32x32", "--lr", "2e-3", "--warmup-steps", "1", "--device", "cpu",
        "--val-samples", "1", "--quiet"]


def small_cfg(dataset, out, steps, **kw):
    data = DataConfig(num_frames=2, augment=AugmentConfig(size=(32, 32), p_rotate=0.0))
    base = dict(dataset=str(dataset), out=str(out), steps=steps, lr=2e-3, warmup_steps=1, save_every=2,
                val_every=2, val_samples=1, log_every=1, device="cpu", data=data)
    base.update(kw)
    return tr.TrainConfig(**base)


def test_cli_yaml_and_options_export(tiny_dataset, tmp_path, capsys):
    yml = tmp_path / "train.yaml"
    yml.write_text("steps: 99\nsave_every: 2\nval_every: 2\ndata:\n  num_frames: 5\n  augment:\n    p_rotate: 0.0\n")
    out, exp = tmp_path / "run", tmp_path / "export"
    rc = main(["train", "--config", str(yml), "--dataset", str(tiny_dataset), "--out", str(out), "--steps", "2",
               *TINY, "--export", str(exp)])
    assert rc == 0
    printed = capsys.readouterr().out
    cfg = json.loads((out / "train_config.json").read_text())
    assert cfg["config"]["steps"] == 2 and cfg["config"]["data"]["num_frames"] == 2  # options beat YAML
    assert cfg["config"]["save_every"] == 2 and cfg["config"]["data"]["augment"]["size"] == [32, 32]
    assert f"trainable parameters: {cfg['trainable_parameters']:,}" in printed
    from rig2wave.diffusion.weights import load_models

    models = load_models(exp)  # the exported folder holds the trained v_theta
    from safetensors.torch import load_file

    trained = load_file(str(out / "checkpoints" / "step_00000002" / "trainable.safetensors"))
    params = dict(models.v_theta.named_parameters())
    assert all(torch.equal(params[n], t) for n, t in trained.items())
    yml.write_text("stepz: 3\n")
    assert main(["train", "--config", str(yml), "--dataset", str(tiny_dataset), "--out", str(out), "--quiet"]) == 2
    assert "unknown key(s) ['stepz']" in capsys.readouterr().err
    assert main(["train", "--dataset", str(tiny_dataset), "--quiet"]) == 2
    assert "--out" in capsys.readouterr().err


def test_validation_video_written(tiny_dataset, tmp_path):
    out = tmp_path / "v"
    tr.fit(small_cfg(tiny_dataset, out, 2, video_every=2, video_steps=2, video_frames=3))
    gif = out / "val" / "step_00000002.gif"
    assert gif.is_file()
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 3 and im.size == (128, 64)  # ground truth | sample, side by side
    assert not list(out.glob(".val.*"))  # the temporary sampling folder is gone


def _ckpt_bytes(out):
    return {p.relative_to(out): p.read_bytes() for p in sorted((out / "checkpoints").rglob("*")) if p.is_file()}


def test_out_of_memory_stops_cleanly_and_keeps_checkpoint(tiny_dataset, tmp_path, monkeypatch):
    out = tmp_path / "oom"
    tr.fit(small_cfg(tiny_dataset, out, 2))
    before = _ckpt_bytes(out)
    real = tr.diffusion_loss

    def flaky(*a, **k):
        raise torch.OutOfMemoryError("CUDA out of memory. Tried to allocate 2.00 GiB")

    monkeypatch.setattr(tr, "diffusion_loss", flaky)
    with pytest.raises(Rig2WaveError, match="out of memory at step 2.*--batch-size.*checkpoint.*intact"):
        tr.fit(small_cfg(tiny_dataset, out, 4))
    assert _ckpt_bytes(out) == before  # the last checkpoint is untouched, nothing half-written beside it
    assert not [p for p in (out / "checkpoints").iterdir() if p.name.startswith(".")]
    monkeypatch.setattr(tr, "diffusion_loss", real)
    assert tr.fit(small_cfg(tiny_dataset, out, 4))["start_step"] == 2  # resumes from it


def test_corrupt_clip_mid_run_and_checksums(tiny_dataset, tmp_path):
    out = tmp_path / "c"
    tr.fit(small_cfg(tiny_dataset, out, 2))
    before = _ckpt_bytes(out)
    for clip in ("red__wobble", "green__wobble"):
        for f in (tiny_dataset / "clips" / clip / "guidance" / "coarse").glob("*.png"):
            f.write_bytes(b"\x89PNG garbage")
    with pytest.raises(InputError, match="checksum"):
        tr.fit(small_cfg(tiny_dataset, out, 4, verify="checksums"))
    with pytest.raises(InputError, match="clip '(red|green)__wobble' is corrupt.*rebuild"):
        tr.fit(small_cfg(tiny_dataset, out, 4))  # found when the clip is first read, mid-run
    assert _ckpt_bytes(out) == before
    frame = tiny_dataset / "clips" / "red__wobble" / "frames" / "0000.png"
    frame.write_bytes(b"\x89PNG garbage")
    with pytest.raises(InputError, match="corrupt.*0000.png"):
        tr.fit(small_cfg(tiny_dataset, out, 4))  # found at the start


def test_mismatched_manifest(tiny_dataset):
    from rig2wave.training.data import ClipDataset

    man = tiny_dataset / "manifest.jsonl"
    recs = [json.loads(line) for line in man.read_text().splitlines()]
    good = man.read_text()
    recs[0]["num_frames"] = 9
    man.write_text("".join(json.dumps(r) + "\n" for r in recs))
    with pytest.raises(InputError, match="does not match clip 'red__wobble'.*num_frames 9"):
        ClipDataset(tiny_dataset, "train")
    recs[0]["num_frames"] = 6
    recs[0]["size"] = [32, 32]
    man.write_text("".join(json.dumps(r) + "\n" for r in recs))
    with pytest.raises(InputError, match="32x32.*64x64"):
        ClipDataset(tiny_dataset, "train")
    man.write_text(good)
    ClipDataset(tiny_dataset, "train")


def test_frozen_parameters_bit_identical(tiny_dataset, tmp_path):
    from rig2wave.diffusion.weights import tiny_models

    base = {n: p.detach().clone() for n, p in tiny_models(seed=0).v_theta.named_parameters()}
    models = {}
    real = tr.build_models

    def keep(cfg, device):
        models["m"] = real(cfg, device)
        return models["m"]

    import unittest.mock as um

    with um.patch.object(tr, "build_models", keep):
        s = tr.fit(small_cfg(tiny_dataset, tmp_path / "f", 3))
    unet = models["m"].v_theta
    trainable = set(tr.select_trainable(unet, "spatial", False))
    changed = {n for n, p in unet.named_parameters() if not torch.equal(p.detach(), base[n])}
    assert changed and changed <= trainable  # something trained, nothing frozen moved
    assert s["trainable_parameters"] == sum(base[n].numel() for n in trainable)


@pytest.mark.skipif(not torch.distributed.is_available(), reason="torch.distributed is not available")
def test_ddp_two_processes_gloo(tiny_dataset, tmp_path):
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", "-m", "rig2wave",
           "train", "--dataset", str(tiny_dataset), "--out", str(out), "--steps", "2", "--save-every", "2",
           "--val-every", "2", *TINY]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world_size"] == 2 and summary["ranks_identical"] is True
    # the second rank's data contributed: the averaged update differs from one process's
    single = tr.fit(small_cfg(tiny_dataset, tmp_path / "one", 2))
    assert single["trainable_sha256"] != summary["trainable_sha256"]
    assert np.isfinite(summary["last_loss"])


def test_ema_checkpointing_bf16_and_export_uses_ema(tiny_dataset, tmp_path):
    from safetensors.torch import load_file

    out = tmp_path / "e"
    cfg = small_cfg(tiny_dataset, out, 2, ema_decay=0.5, grad_checkpointing=True, precision="bf16")
    s = tr.fit(cfg)
    assert np.isfinite(s["last_loss"])
    ck = out / "checkpoints" / "step_00000002"
    ema, raw = load_file(str(ck / "ema.safetensors")), load_file(str(ck / "trainable.safetensors"))
    assert set(ema) == set(raw) and any(not torch.equal(ema[n], raw[n]) for n in raw)
    models = __import__("rig2wave.diffusion.weights", fromlist=["x"]).load_models(
        tr.export_trained(cfg, ck, tmp_path / "x"))
    params = dict(models.v_theta.named_parameters())
    assert all(torch.equal(params[n], ema[n]) for n in ema)
