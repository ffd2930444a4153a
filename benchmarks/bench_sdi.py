"""SDI cost: UNet forward passes and seconds per stage with the tiny random models, and peak memory of
``refine`` against video length.

    python benchmarks/bench_sdi.py [--frames 4] [--size 64 128] [--lengths 6 18 36] [--memory-size 256 384]

Part 1 samples one window with plain sampling (w/o SDI) and with SDI (Bld+RS+RD) for alpha = 0.95 and
beta in {0.7, 0.6, 0.5}, counting UNet calls with a wrapper and timing each stage. The theory (see
rig2wave.diffusion.sdi): SDI / plain = 2 + alpha - 2 beta per CFG branch (paper: 72/81/90 s vs 45 s on an
A100, i.e. 1.6/1.8/2.0x; the theory gives 1.55/1.75/1.95x plus the one decode + Poisson blend at tau_1).
With one torch thread the process CPU time measures the work; wall time also shows the machine's load.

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


def part1(frames: int, W: int, H: int, repeats: int) -> None:
    models = tiny_models(seed=0)
    inp = window_inputs(models, frames, W, H)
    with torch.no_grad():  # warm-up
        sample_sdi(models.v_theta, models.u_theta, inp, SDIConfig(steps=4, alpha=0.75, beta=0.25),
                   torch.Generator().manual_seed(0), decoder(models))
    print(f"# Part 1: one window, {frames} frames, model size {W}x{H} (latent {W // 8}x{H // 8}), tiny models, "
          f"T = 20, CFG on (2 calls per step and model), torch threads {torch.get_num_threads()}; "
          f"configurations interleaved, best of {repeats} by CPU time (wall time on a shared CPU is noisy; "
          f"counts are exact)")
    configs = [SDIConfig(alpha=0.95, variant="wo_sdi")] + [SDIConfig(alpha=0.95, beta=b) for b in (0.7, 0.6, 0.5)]
    best: dict[int, tuple] = {}
    for _ in range(repeats):
        for k, cfg in enumerate(configs):
            v, u = CountingModel(models.v_theta), CountingModel(models.u_theta)
            timings = Timings()
            t0, c0 = time.perf_counter(), time.process_time()
            with torch.no_grad():
                res = sample_sdi(v, u, inp, cfg, torch.Generator().manual_seed(0), decoder(models), timings=timings)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            calls = v.calls + u.calls
            theory = 2 * sum(StagePlan.of(cfg).forwards_per_branch(cfg.variant).values())
            assert calls == theory == sum(res.forwards.values()), (calls, theory, res.forwards)
            if k not in best or cpu < best[k][1]:  # least CPU time: 1 thread, so CPU time = work
                best[k] = (wall, cpu, timings, calls, res.forwards)
    print(f"{'variant':>10} {'alpha':>5} {'beta':>5} {'UNet calls':>10} {'ratio':>6} {'theory':>6} "
          f"{'wall ratio':>10} {'CPU ratio':>9} {'ms/call':>7}  wall seconds per stage")
    base = best[0]
    for k, cfg in enumerate(configs):
        wall, cpu, timings, calls, fw = best[k]
        r_theory = 1.0 if cfg.variant == "wo_sdi" else 2 + cfg.alpha - 2 * cfg.beta
        unet_s = sum(timings.seconds.get(st, 0.0) for st in ("stage1", "stage2", "stage3"))
        stages = ", ".join(f"{n} {sec:.2f}" for n, sec in timings.seconds.items())
        beta = 0.0 if cfg.variant == "wo_sdi" else cfg.beta
        print(f"{cfg.variant:>10} {cfg.alpha:5.2f} {beta:5.2f} {calls:10d} {calls / base[3]:6.3f} {r_theory:6.3f} "
              f"{wall / base[0]:10.3f} {cpu / base[1]:9.3f} {1000 * unet_s / calls:7.1f}  {stages}")


def child(length: int, W: int, H: int) -> None:
    """Run refine on synthetic guidance of ``length`` frames; print peak RSS (MiB) as JSON."""
    sys.path.insert(0, str(HERE.parent / "tests" / "diffusion"))
    from fakes import write_guidance

    from rig2wave.diffusion.pipeline import RefineConfig, refine, replace

    models = tiny_models(seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        anim = write_guidance(Path(tmp) / "anim", num_frames=length, size=(W // 2, H // 2))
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
    per_frame = (3 + 1 + 3 + 3) * W * H * 4 / 2**20  # coarse, mask, pose, C_inpainted as float32
    print(f"(holding every frame's model-size condition tensors would add {per_frame:.1f} MiB per frame)")
    print(f"{'frames':>6} {'windows':>7} {'peak RSS MiB':>12} {'after model load MiB':>20} {'seconds':>8}")
    from rig2wave.diffusion.windows import plan_windows

    for n in lengths:
        out = subprocess.run([sys.executable, __file__, "--child", str(n), "--size", str(W), str(H),
                              "--threads", str(torch.get_num_threads())],
                             capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{n:6d} {len(plan_windows(n, CONTEXT, OVERLAP)):7d} {r['peak_mib']:12.1f} {r['before_mib']:20.1f} "
              f"{r['seconds']:8.2f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--size", type=int, nargs=2, default=(64, 128), metavar=("W", "H"))
    p.add_argument("--lengths", type=int, nargs="*", default=[6, 18, 36], help="part 2 lengths (none: skip)")
    p.add_argument("--memory-size", type=int, nargs=2, default=(256, 384), metavar=("W", "H"),
                   help="model size of part 2 (large enough that per-frame buffers would show)")
    p.add_argument("--repeats", type=int, default=3, help="part 1: best of N runs per configuration")
    p.add_argument("--threads", type=int, default=1,
                   help="torch intra-op threads (default 1: tiny models are overhead-bound)")
    p.add_argument("--child", type=int, help=argparse.SUPPRESS)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    W, H = a.size
    if a.child:
        child(a.child, W, H)
        return
    part1(a.frames, W, H, a.repeats)
    if a.lengths:
        part2(a.lengths, *a.memory_size)


if __name__ == "__main__":
    main()
