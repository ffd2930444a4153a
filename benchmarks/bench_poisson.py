"""Poisson blending at tau_1: the multigrid solver against the exact sparse LU solve (the former implementation).

    python benchmarks/bench_poisson.py [--size 768 512] [--frames 4] [--repeats 3]

Scene: the bundled example drawing composited on a grey background at H x W; keep region K = the drawing's
silhouette minus its SDI mask, regenerate region M = everything else (SDI regions and the whole background,
as in `refine`); the estimate D = the coarse render shifted by 3 pixels plus a smooth colour drift and noise
(what a decoded x0 looks like next to C). Reports CPU seconds (time.process_time) and wall seconds per frame,
the speed-up, the largest difference to the exact solve in grey levels (uint8 units), and that the keep
region is bit-identical to C.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from rig2wave.diffusion.poisson import TOL, poisson_blend, poisson_blend_frames
from rig2wave.io.files import read_image, read_mask

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "diffusion"))
from test_poisson import _reference_blend  # noqa: E402  (the slow exact solver lives with the tests)

from timing import measure  # noqa: E402  (benchmarks/timing.py)

EXAMPLE = ROOT / "src" / "rig2wave" / "assets" / "example"


def scene(H: int, W: int, frame: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H, W, 3) coarse C, (H, W, 3) estimate D in [0, 1], (H, W) bool regenerate mask M."""
    from PIL import Image

    side = min(H, W)
    drawing = Image.fromarray(read_image(EXAMPLE / "drawing.png", "RGBA")).resize((side, side))
    rgba = np.asarray(drawing, np.float64) / 255
    sdi = np.asarray(Image.fromarray(read_mask(EXAMPLE / "sdi_front.png")).resize((side, side))) > 0
    top, left = (H - side) // 2, (W - side) // 2
    a = rgba[..., 3:]
    C = np.full((H, W, 3), 0.8)
    C[top:top + side, left:left + side] = a * rgba[..., :3] + (1 - a) * 0.8
    body = np.zeros((H, W), bool)
    body[top:top + side, left:left + side] = (rgba[..., 3] > 0.5) & ~sdi
    yy, xx = np.mgrid[0:H, 0:W] / H
    rng = np.random.default_rng(frame)
    drift = 0.08 * np.stack([np.sin(5 * yy + frame), np.cos(4 * xx), yy - xx], -1)
    D = np.clip(np.roll(C, 3 + frame, axis=0) + drift + 0.02 * rng.standard_normal((H, W, 3)), 0, 1)
    return C, D, ~body


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, nargs=2, default=(768, 512), metavar=("H", "W"))
    ap.add_argument("--frames", type=int, default=4, help="frames of the multi-frame runs (also solved all together)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    H, W = args.size
    C, D, M = scene(H, W)
    print(f"{H}x{W}, regenerate region {M.mean():.1%} of the frame, tol {TOL:g}")

    r = measure(lambda: _reference_blend(C, D, M), 1)
    ref, ref_cpu, ref_wall = r.result, r.cpu_min, r.wall_min
    r = measure(lambda: poisson_blend(C, D, M), args.repeats)
    out, cpu, wall = r.result, r.cpu_min, r.wall_min
    err = np.abs(out - ref).max() * 255
    print(f"exact sparse LU (before): {ref_cpu:6.3f} CPU-s {ref_wall:6.3f} wall-s per frame")
    print(f"multigrid, 1 frame:       {cpu:6.3f} CPU-s {wall:6.3f} wall-s per frame  "
          f"({ref_cpu / cpu:.1f}x CPU, {ref_wall / wall:.1f}x wall)")
    print(f"  max |multigrid - exact| = {err:.3f} grey levels; keep region bit-identical: "
          f"{np.array_equal(out[~M], C[~M])}")

    F = args.frames
    frames = [scene(H, W, f) for f in range(F)]
    Cs, Ds, Ms = (np.stack(a) for a in zip(*frames))
    for batch in (1, F):
        r = measure(lambda: poisson_blend_frames(Cs, Ds, Ms, batch=batch), args.repeats)
        outs, cpu_f, wall_f = r.result, r.cpu_min, r.wall_min
        print(f"multigrid, {F} frames, {batch} at a time: {cpu_f / F:6.3f} CPU-s {wall_f / F:6.3f} wall-s per frame "
              f"({ref_cpu * F / cpu_f:.1f}x CPU)")
    errs = [np.abs(outs[f] - _reference_blend(*frames[f])).max() * 255 for f in range(min(F, 2))]
    print(f"  max |multigrid - exact| on frames 0..{len(errs) - 1}: {max(errs):.3f} grey levels")


if __name__ == "__main__":
    main()
