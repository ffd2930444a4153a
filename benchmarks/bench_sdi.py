"""SDI cost: UNet forward passes and seconds per stage with the tiny random models, and peak memory of
``refine`` against video length.

    python benchmarks/bench_sdi.py [--frames 4] [--size 64 128] [--lengths 6 18 36]

Part 1 samples one window with plain sampling (w/o SDI) and with SDI (Bld+RS+RD) for alpha = 0.95 and
beta in {0.7, 0.6, 0.5}, counting UNet calls with a wrapper and timing each stage. The theory (see
rig2wave.diffusion.sdi): SDI / plain = 2 + alpha - 2 beta per CFG branch (paper: 72/81/90 s vs 45 s on an
A100, i.e. 1.6/1.8/2.0x; the theory gives 1.55/1.75/1.95x plus the one decode + Poisson blend at tau_1).

Part 2 runs the whole ``refine`` (context 6, overlap 2, T = 4 to keep it short: memory does not depend on T)
on synthetic guidance of growing length, each in a fresh subprocess, and reports the peak resident memory (ru_maxrss): it must not grow with the length.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from rig2wave.diffusion.sdi import CountingModel, Reference, SDIConfig, SDIInputs, StagePlan, sample_sdi
from rig2wave.diffusion.weights import tiny_models
from rig2wave.runtime import Timings

HERE = Path(__file__).resolve().parent
CONTEXT, OVERLAP = 6, 2


def window_inputs(models, frames: int, W: int, H: int, seed: int = 0) -> SDIInputs:
    g = torch.Generator().manual_seed(seed)
    coarse = torch.rand(1, 3, frames, H, W, generator=g)
    mask = torch.zeros(1, 1, frames, H, W)
    mask[..., : H // 3, W // 4: 3 * W // 4] = 1.0

    def ref(img):
        return Reference(models.encode_image(img), models.vae.encode_video(img[:, :, None] * 2 - 1))

    with torch.no_grad():
        return SDIInputs(coarse=coarse, mask=mask, dwpose=torch.rand(1, 3, frames + 1, H, W, generator=g),
                         ref=ref(torch.rand(1, 3, H, W, generator=g)), ref_nc=ref(torch.rand(1, 3, H, W, generator=g)),
                         prior=models.vae.encode_video(coarse * 2 - 1))


def decoder(models):
    def decode(z):
        x = models.vae.decode_video(z)
        return ((x.float() + 1) / 2).clamp(0, 1)[0].permute(1, 2, 3, 0).numpy()

    return decode


def part1(frames: int, W: int, H: int) -> None:
    models = tiny_models(seed=0)
    inp = window_inputs(models, frames, W, H)
    print(f"# Part 1: one window, {frames} frames, model size {W}x{H} (latent {W // 8}x{H // 8}), tiny models, "
          f"T = 20, CFG on (2 calls per step and model), torch threads {torch.get_num_threads()}")
    print(f"{'variant':>10} {'alpha':>5} {'beta':>5} {'UNet calls':>10} {'theory':>6} {'ratio':>6} "
          f"{'theory':>6} {'time ratio':>10}  seconds per stage")
    base = None
    for beta in (None, 0.7, 0.6, 0.5):
        cfg = SDIConfig(alpha=0.95, beta=beta or 0.7, variant="wo_sdi" if beta is None else "bld_rs_rd")
        v, u = CountingModel(models.v_theta), CountingModel(models.u_theta)
        timings = Timings()
        t0 = time.perf_counter()
        with torch.no_grad():
            res = sample_sdi(v, u, inp, cfg, torch.Generator().manual_seed(0), decoder(models), timings=timings)
        wall = time.perf_counter() - t0
        calls = v.calls + u.calls
        theory = 2 * sum(StagePlan.of(cfg).forwards_per_branch(cfg.variant).values())
        assert calls == theory == sum(res.forwards.values()), (calls, theory, res.forwards)
        if base is None:
            base = (calls, wall)
        r_theory = 1.0 if beta is None else 2 + 0.95 - 2 * beta
        stages = ", ".join(f"{k} {s:.2f}" for k, s in timings.seconds.items())
        print(f"{cfg.variant:>10} {0.95:5.2f} {beta or 0:5.2f} {calls:10d} {theory:6d} {calls / base[0]:6.3f} "
              f"{r_theory:6.3f} {wall / base[1]:10.3f}  {stages}")


def child(length: int, W: int, H: int) -> None:
    """Run refine on synthetic guidance of ``length`` frames; print peak RSS (MiB) as JSON."""
    sys.path.insert(0, str(HERE.parent / "tests" / "diffusion"))
    from fakes import write_guidance

    from rig2wave.diffusion.pipeline import RefineConfig, refine, replace

    models = tiny_models(seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        anim = write_guidance(Path(tmp) / "anim", num_frames=length, size=(64, 64))
        cfg = replace(RefineConfig(), model_size=(W, H), context=CONTEXT, overlap=OVERLAP, steps=4, alpha=0.75,
                      beta=0.25)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t0 = time.perf_counter()
        refine(anim, None, cfg, seed=0, models=models)
        wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"length": length, "peak_mib": peak / 1024, "before_mib": before / 1024, "seconds": wall}))


def part2(lengths: list[int], W: int, H: int) -> None:
    print(f"\n# Part 2: refine peak memory vs video length (context {CONTEXT}, overlap {OVERLAP}, T = 4, "
          f"model {W}x{H}, fresh process each)")
    print(f"{'frames':>6} {'windows':>7} {'peak RSS MiB':>12} {'after model load MiB':>20} {'seconds':>8}")
    from rig2wave.diffusion.windows import plan_windows

    for n in lengths:
        out = subprocess.run([sys.executable, __file__, "--child", str(n), "--size", str(W), str(H)],
                             capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{n:6d} {len(plan_windows(n, CONTEXT, OVERLAP)):7d} {r['peak_mib']:12.1f} {r['before_mib']:20.1f} "
              f"{r['seconds']:8.2f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--size", type=int, nargs=2, default=(64, 128), metavar=("W", "H"))
    p.add_argument("--lengths", type=int, nargs="+", default=[6, 18, 36])
    p.add_argument("--child", type=int, help=argparse.SUPPRESS)
    a = p.parse_args()
    W, H = a.size
    if a.child:
        child(a.child, W, H)
        return
    part1(a.frames, W, H)
    part2(a.lengths, W, H)


if __name__ == "__main__":
    main()
