"""Training-loop cost with the tiny models on the CPU (synthetic dataset of tests/training/conftest.py).

Measures, per training step: data (PNG decode + augmentation + masks), input encoding (VAE of the
frames, VAE + CLIP of the reference), forward + backward + AdamW; each with and without the caches
fit() uses (decoded clips kept in memory, reference encodings once per clip, validation inputs once),
all on one thread, and whole fit() runs with 1 and 2 torch threads. Prints seconds and ratios.

    python benchmarks/bench_train.py [--size 32] [--frames 2] [--steps 8] [--repeat 6]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "training"))
from conftest import make_dataset  # noqa: E402

from rig2wave.diffusion.schedule import DDIMSchedule  # noqa: E402
from rig2wave.training.augment import AugmentConfig  # noqa: E402
from rig2wave.training.data import ClipDataset, DataConfig  # noqa: E402
from rig2wave.training.train import (TrainConfig, build_models, diffusion_loss, fit, select_trainable,  # noqa: E402
                                     to_model_inputs, validation_inputs, validation_loss)

from timing import measure  # benchmarks/timing.py


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--frames", type=int, default=2)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=6)
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_train."))
    ds = make_dataset(tmp / "ds", size=64, n_frames=6)
    data = DataConfig(num_frames=a.frames, augment=AugmentConfig(size=(a.size, a.size), p_rotate=0.0))
    cfg = TrainConfig(dataset=str(ds), device="cpu", data=data, val_samples=2)
    dev = torch.device("cpu")
    torch.set_num_threads(1)  # the per-part figures: one thread (steadier on a shared machine)
    models = build_models(cfg, dev)
    unet = models.v_theta
    select_trainable(unet, "spatial", False)
    abar = torch.from_numpy(DDIMSchedule().abar).float()
    print(f"tiny models, {a.frames} frames at {a.size}x{a.size}, torch threads {torch.get_num_threads()}, "
          f"median of {a.repeat}")

    rng = np.random.default_rng(0)
    no_cache = ClipDataset(ds, "train", data, cache_mb=0)
    cached = ClipDataset(ds, "train", data)
    cached.sample(0, rng), cached.sample(1, rng)
    t_data0 = measure(lambda: no_cache.sample(0, rng), a.repeat).wall
    t_data1 = measure(lambda: cached.sample(0, rng), a.repeat).wall
    s = [cached.sample(0, rng)]
    ref_cache: dict = {}
    to_model_inputs(s, models, dev, ref_cache)
    t_enc0 = measure(lambda: to_model_inputs(s, models, dev), a.repeat).wall
    t_enc1 = measure(lambda: to_model_inputs(s, models, dev, ref_cache), a.repeat).wall
    z0, conds = to_model_inputs(s, models, dev, ref_cache)
    gen = torch.Generator().manual_seed(0)
    unet.train()

    def step():
        loss = diffusion_loss(unet, z0, conds, abar, gen, 0.1)
        loss.backward()

    t_step = measure(step, a.repeat).wall
    val_set = ClipDataset(ds, "eval", data)
    inputs = validation_inputs(models, val_set, cfg, dev)
    t_val0 = measure(lambda: validation_loss(unet, validation_inputs(models, val_set, cfg, dev), cfg, abar, dev),
                         a.repeat).wall
    t_val1 = measure(lambda: validation_loss(unet, inputs, cfg, abar, dev), a.repeat).wall
    rows = [("data: sample (decode PNGs, augment, mask)", t_data0, t_data1),
            ("encode: VAE frames + reference VAE/CLIP", t_enc0, t_enc1),
            ("validation loss (2 samples)", t_val0, t_val1)]
    for name, before, after in rows:
        print(f"{name:45s} {before * 1e3:8.1f} ms -> {after * 1e3:8.1f} ms  ({before / after:4.1f}x)")
    print(f"{'forward + backward':45s} {t_step * 1e3:8.1f} ms")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        out = tmp / f"run_{threads}"
        run = TrainConfig(dataset=str(ds), out=str(out), steps=a.steps, save_every=a.steps, val_every=a.steps,
                          val_samples=2, device="cpu", data=data, threads=threads)
        t0 = time.perf_counter()
        summ = fit(run)
        total = time.perf_counter() - t0
        parts = ", ".join(f"{k} {v:.2f}" for k, v in summ["timings_s"].items())
        print(f"fit {a.steps} steps, {threads} thread(s): {total:.2f} s ({total / a.steps:.3f} s/step; {parts})")


if __name__ == "__main__":
    main()
