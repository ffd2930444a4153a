"""Device memory of ``refine`` at full size, from the model definitions alone (meta device, nothing allocated).

    python benchmarks/bench_refine_memory.py [--frames 32] [--size 512 768] [--vae-chunk 1] [--json OUT]

For each precision (fp32, fp16, bf16) it reports, in GiB:

- parameters: one UNet (u_theta and v_theta are the same size, 1.4 B parameters each), the SD 2.1 VAE and
  OpenCLIP ViT-H-14 (these two stay float32, as in the released code);
- activations: the peak of one UNet call (B = 1, F frames + the reference frame; classifier-free guidance
  runs its two branches one after the other) and of one VAE decode call of ``--vae-chunk`` frames, measured
  by running the forward on meta tensors and tracking the bytes alive after every op
  (:mod:`rig2wave.diffusion.memory`; attention counted as a memory-efficient kernel, without the score
  matrix);
- the estimated peak of one refine window on the device, with all models resident and with ``--offload``
  (one UNet at a time, CLIP on the CPU), including the window's pixel-space conditions and a x1.2 margin.

The figures are what ``rig2wave refine`` prints before it starts and checks against the free GPU memory.
The default is the paper's setting: 32 frames at 768x512 (W 512, H 768).
"""

from __future__ import annotations

import argparse
import json
import resource
import time

import torch

from rig2wave.diffusion.memory import GIB, estimate_refine_peak
from rig2wave.diffusion.models import UNetConfig
from rig2wave.diffusion.models.clip import CLIPConfig
from rig2wave.diffusion.models.vae import VAEConfig

PRECISIONS = {"fp32": torch.float32, "fp16": torch.float16, "bf16": torch.bfloat16}


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=32)
    ap.add_argument("--size", type=int, nargs=2, default=(512, 768), metavar=("W", "H"))
    ap.add_argument("--vae-chunk", type=int, default=1)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args(argv)
    rows = {}
    t0 = cpu_seconds()
    for name, dtype in PRECISIONS.items():
        m = estimate_refine_peak(UNetConfig.full(), VAEConfig.full(), CLIPConfig.full(), args.frames,
                                 tuple(args.size), dtype, vae_chunk=args.vae_chunk, offload=False)
        resident = m.peak
        m.offload = True
        rows[name] = {"unet_params_gib": m.unet_params / GIB, "vae_params_gib": m.vae_params / GIB,
                      "clip_params_gib": m.clip_params / GIB, "unet_activations_gib": m.unet_activations / GIB,
                      "vae_decode_activations_gib": m.vae_decode_activations / GIB,
                      "conditions_gib": m.conditions / GIB, "peak_resident_gib": resident / GIB,
                      "peak_offload_gib": m.peak / GIB}
    W, H = args.size
    print(f"refine memory, {args.frames} frames at {H}x{W} (H x W), VAE decode {args.vae_chunk} frame(s) per call, GiB")
    cols = ["unet_params_gib", "unet_activations_gib", "vae_params_gib", "vae_decode_activations_gib",
            "clip_params_gib", "peak_resident_gib", "peak_offload_gib"]
    heads = ["UNet params (each)", "UNet activations", "VAE params", "VAE decode act.", "CLIP params",
             "peak, all resident", "peak, --offload"]
    print("| precision | " + " | ".join(heads) + " |")
    print("|---" * (len(heads) + 1) + "|")
    for name, r in rows.items():
        print(f"| {name} | " + " | ".join(f"{r[c]:.2f}" for c in cols) + " |")
    print(f"({cpu_seconds() - t0:.1f} CPU-s on the meta device)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"frames": args.frames, "size": list(args.size), "vae_chunk": args.vae_chunk,
                       "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "precisions": rows}, fh, indent=2)
    return rows


if __name__ == "__main__":
    main()
