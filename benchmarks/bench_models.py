"""Benchmark of the diffusion-stage models (issue 5, "Models").

1. Parameter counts of the full-size models, built on the meta device (no memory, no weights), against
   the official counts of ../shared/interfaces: u_theta 1,416,564,300, v_theta 1,416,564,588, the R2W
   trainable selection 273,642,952, the VAE 83,653,863, OpenCLIP ViT-H-14 986,109,441; and of the tiny configs.
2. Wall time of one tiny-model call (median of --repeat): UNet forward at F frames (+ the reference frame),
   with all conditions and unconditional, VAE encode/decode per frame, CLIP image + empty-text encodings.
3. With --full: one float32 CPU forward of the full-size v_theta with random weights at a small size
   (F=1, 64x64 pixels); needs ~6 GB of RAM and takes tens of seconds on 2 cores.

    python benchmarks/bench_models.py [--frames 4] [--size 64] [--repeat 5] [--threads 1] [--full]

On a shared, oversubscribed CPU, torch's default thread count makes these tiny ops 10-50x slower (OpenMP
threads wait on each other); ``--threads 1`` (default) gives stable figures.
"""

from __future__ import annotations

import argparse
import time

import torch

from rig2wave.diffusion.models import (
    AutoencoderKL, CLIPConfig, OpenCLIP, UNetConfig, VAEConfig, VideoUNet, parameter_count,
    spatial_trainable_parameter_names,
)
from rig2wave.diffusion.weights import tiny_models

from timing import measure  # benchmarks/timing.py

OFFICIAL = {"u_theta": 1_416_564_300, "v_theta": 1_416_564_588, "v_theta trainable": 273_642_952,
            "vae": 83_653_863, "clip": 986_109_441}


def _inputs(cfg: UNetConfig, variant: str, frames: int, size: int, g: torch.Generator) -> dict:
    lat = size // 8
    d = dict(image=torch.randn(1, 1, cfg.y_dim, generator=g),
             dwpose=torch.rand(1, 3, frames + 1, size, size, generator=g),
             randomref=torch.randn(1, 4, 1, lat, lat, generator=g))
    d["coarse_image" if variant == "r2w" else "local_image"] = torch.rand(1, 4 if variant == "r2w" else 3, frames,
                                                                          size, size, generator=g)
    return d


def counts() -> None:
    with torch.device("meta"):
        u, v = VideoUNet(UNetConfig.full(), "unianimate"), VideoUNet(UNetConfig.full(), "r2w")
        vae, clip = AutoencoderKL(VAEConfig.full()), OpenCLIP(CLIPConfig.full())
    sd = v.state_dict()
    got = {"u_theta": parameter_count(u), "v_theta": parameter_count(v),
           "v_theta trainable": sum(sd[k].numel() for k in spatial_trainable_parameter_names(v)),
           "vae": parameter_count(vae), "clip": parameter_count(clip)}
    tiny = tiny_models(0)
    tiny_counts = {"u_theta": parameter_count(tiny.u_theta), "v_theta": parameter_count(tiny.v_theta),
                   "v_theta trainable": sum(p.numel() for n, p in tiny.v_theta.named_parameters()
                                            if n in set(spatial_trainable_parameter_names(tiny.v_theta))),
                   "vae": parameter_count(tiny.vae), "clip": parameter_count(tiny.clip)}
    print(f"{'model':<18}{'full (ours)':>15}{'official':>15}{'match':>7}{'tiny':>11}{'full/tiny':>11}")
    for k in OFFICIAL:
        print(f"{k:<18}{got[k]:>15,}{OFFICIAL[k]:>15,}{str(got[k] == OFFICIAL[k]):>7}{tiny_counts[k]:>11,}"
              f"{got[k] / tiny_counts[k]:>11.0f}")


def timings(frames: int, size: int, repeat: int) -> None:
    m = tiny_models(0)
    g = torch.Generator().manual_seed(0)
    lat = size // 8
    x = torch.randn(1, 4, frames, lat, lat, generator=g)
    t = torch.tensor([500])
    print(f"\ntiny models, {frames} frames at {size}x{size} pixels (latent {lat}x{lat}), "
          f"{torch.get_num_threads()} threads, median of {repeat}:")
    with torch.no_grad():
        for name, unet in (("v_theta", m.v_theta), ("u_theta", m.u_theta)):
            cond = _inputs(unet.cfg, unet.variant, frames, size, g)
            tc = measure(lambda: unet(x, t, **cond), repeat, warmup=1).wall
            tu = measure(lambda: unet(x, t), repeat, warmup=1).wall
            print(f"  {name} forward: conditional {tc * 1e3:7.1f} ms, unconditional {tu * 1e3:7.1f} ms "
                  f"({tc / frames * 1e3:.1f} ms per frame)")
        img = torch.rand(frames, 3, size, size, generator=g) * 2 - 1
        te = measure(lambda: m.vae.encode(img), repeat, warmup=1).wall
        z = m.vae.encode(img)
        td = measure(lambda: m.vae.decode(z), repeat, warmup=1).wall
        print(f"  vae: encode {te / frames * 1e3:6.1f} ms/frame, decode {td / frames * 1e3:6.1f} ms/frame")
        ti = measure(lambda: m.encode_image(img[:1] * 0.5 + 0.5), repeat, warmup=1).wall
        tt = measure(lambda: m.clip.encode_empty_text(), repeat, warmup=1).wall
        print(f"  clip: image embedding {ti * 1e3:6.1f} ms, empty-text tokens {tt * 1e3:6.1f} ms")


def full_forward() -> None:
    print("\nfull-size v_theta, float32 CPU, random weights, F=1 at 64x64 pixels:")
    t0 = time.perf_counter()
    v = VideoUNet(UNetConfig.full(), "r2w").eval()
    t1 = time.perf_counter()
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        out = v(torch.randn(1, 4, 1, 8, 8, generator=g), torch.tensor([949]), **_inputs(v.cfg, "r2w", 1, 64, g))
    t2 = time.perf_counter()
    print(f"  build {t1 - t0:.1f} s, forward {t2 - t1:.1f} s, output {tuple(out.shape)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--size", type=int, default=64, help="pixel size (multiple of 8)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (0: torch's default)")
    ap.add_argument("--full", action="store_true", help="also run one full-size CPU forward (~6 GB RAM)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    counts()
    timings(args.frames, args.size, args.repeat)
    if args.full:
        full_forward()


if __name__ == "__main__":
    main()
