"""Benchmark of the secondary dynamics (issue 4) on the bundled example character.

1. Secondary-motion figure per built-in motion: the displacement of the dynamic run against plain
   skinning, projected to the pixels of a 512x512 animation (the paper's orthographic framing),
   inside the SDI mask: mean / p95 in px, plus simulate() seconds and leakage outside the regions.
2. Cost: ``animate`` of a 200-frame clip at 512x512 (all outputs) with dynamics auto vs off:
   simulate()'s share of the animate wall time and the extra wall time (target: under 20 %).
3. ``--fixed`` (issue 12): the CPU seconds (user + sys, median of ``--repeat``) of each piece of animate's
   dynamics path on char1 of ../shared (no dynamic region since 4feba90: the skirt suggestion had made 12
   chains and 3,233 driven vertices of its thighs and belly; 0.35 CPU-s in all then, load 10) and bench_animate's
   779-frame clip: retargeting, the rig, the chains (pre-roll + 3,281 steps), one pass of the driven
   vertices' displacements (what the renderer reads) and the camera's clip points, next to the figures
   measured before issue 12's fixed-cost work (FIXED_BEFORE).

    python benchmarks/bench_dynamics.py [--motions walk,wave] [--frames 200] [--size 512x512]
    python benchmarks/bench_dynamics.py --fixed [--shared ../shared] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def example_character():
    from rig2wave.assets import example_paths
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig

    p = example_paths()
    return build_character(BuildConfig(drawing=DrawingConfig(
        image=str(p["drawing"]), hair_front=str(p["hair_front"]), sdi_front=str(p["sdi_front"]),
        sdi_back=str(p["sdi_back"]), joints=str(p["joints"]) if "joints" in p else None)))


def secondary_table(character, names, size):
    from rig2wave.domain import forward_kinematics, skinning_transforms
    from rig2wave.dynamics import DynamicsConfig, simulate_detailed
    from rig2wave.dynamics.metrics import secondary_motion
    from rig2wave.motion import MotionConfig, load_source, retarget
    from rig2wave.render.camera import Camera
    from rig2wave.render.skinning import lbs

    W, H = size
    print(f"{'motion':8s} {'frames':>6s} {'mean px':>8s} {'p95 px':>8s} {'max px':>8s} {'leak m':>7s} {'sim s':>6s} {'ms/frame':>8s}")
    for name in names:
        m = retarget(load_source(name), character.skeleton, MotionConfig())
        world = forward_kinematics(character.skeleton, m)
        skinned = lbs(character.mesh.vertices, character.skin_joints, character.skin_weights,
                      skinning_transforms(character.skeleton, world))
        t0 = time.perf_counter()
        res = simulate_detailed(character, world, skinned, m.fps, DynamicsConfig())
        dt = time.perf_counter() - t0
        cam = Camera.fit(W, H, character.mesh.vertices, res.vertices)
        sm = secondary_motion(res.vertices, skinned, character.sdi_weight, camera=cam)
        print(f"{name:8s} {m.num_frames:6d} {sm['mean_px']:8.2f} {sm['p95_px']:8.2f} {sm['max_px']:8.1f} "
              f"{sm['leak_max_m']:7.1g} {dt:6.2f} {1000 * dt / m.num_frames:8.1f}")


def cost(character, motion_name, frames, size):
    from rig2wave.animate import AnimateConfig, animate
    from rig2wave.config import from_dict
    from rig2wave.runtime import Timings

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("off", "auto"):
            cfg = from_dict(AnimateConfig, {"size": size, "dynamics": {"mode": mode},
                                            "motion": {"end": frames}})
            t = Timings()
            t0 = time.perf_counter()
            d = animate(character, motion_name, cfg, Path(tmp) / mode, timings=t)
            out[mode] = time.perf_counter() - t0
            if mode == "auto":
                import json

                rec = json.loads((d / "run.json").read_text())
                sim_s = rec["dynamics"].get("seconds", 0.0)
                n = rec["num_frames"]
    print(f"animate {n} frames of '{Path(motion_name).name}' at {size}: dynamics off {out['off']:.2f} s, "
          f"auto {out['auto']:.2f} s")
    print(f"simulate(): {sim_s:.2f} s = {100 * sim_s / out['auto']:.1f} % of animate's wall time "
          f"(target < 20 %); extra wall time auto vs off: {100 * (out['auto'] / out['off'] - 1):+.1f} % "
          "(off also skins on the GPU)")


#: --fixed before issue 12's fixed-cost work (this script on commit 1083e78): CPU-s, median of 3, load average 13.5,
#: 2 cores, 2026-12-17 (the displacements were then computed twice per animate: once more for run.json's figure)
FIXED_BEFORE = {"motion": 0.10, "rig": 0.07, "chains": 3.01, "displacements": 5.62, "clip_points": 0.90}
#: one displacement pass once the cloth sheet (smoothing, sheet push-out, strain limit; b9a3cd1) came in, before
#: Sheet.limit went sparse: CPU-s, load average ~12, OPENBLAS_NUM_THREADS=1
CLOTH_SHEET_DISPLACEMENTS_BEFORE = 33.8


def fixed_cost(shared: Path, repeat: int) -> dict:
    """CPU-s of the dynamics path's pieces for char1 + the 779-frame clip (module doc, item 3)."""
    import sys

    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_animate import write_clip
    from timing import measure

    from rig2wave.animate import AnimateConfig, clip_points, load_motion
    from rig2wave.build import build
    from rig2wave.domain import forward_kinematics, skinning_transforms
    from rig2wave.dynamics.simulate import Offsets, build_rig, simulate_streamed
    from rig2wave.render.camera import extreme_points
    from rig2wave.render.skinning import SKINNING

    c = shared / "data" / "animated_drawings" / "examples" / "characters" / "char1"
    if not c.is_dir():
        raise SystemExit(f"bench: {c} not found; give --shared (the folder holding data/animated_drawings)")
    ch = build(c / "texture.png", mask=c / "mask.png", joints=c / "char_cfg.yaml")
    cfg = AnimateConfig(size="500x500")
    with tempfile.TemporaryDirectory() as tmp:
        clip = write_clip(shared / "data" / "animated_drawings" / "examples" / "bvh" / "fair1" / "dab.bvh",
                          Path(tmp) / "clip779.bvh")
        got = {"motion": measure(lambda: load_motion(str(clip), ch, cfg), repeat)}
    m = got["motion"].result
    world = forward_kinematics(ch.skeleton, m)
    S = skinning_transforms(ch.skeleton, world)

    def skin(idx, w):
        return SKINNING[cfg.skinning](ch.mesh.vertices[idx], ch.skin_joints[idx], ch.skin_weights[idx],
                                      skinning_transforms(ch.skeleton, w))

    got["rig"] = measure(lambda: build_rig(ch, cfg.dynamics), repeat)
    rig = got["rig"].result
    got["chains"] = measure(lambda: simulate_streamed(ch, world, m.fps, cfg.dynamics, skin, rig=rig), repeat)
    res = got["chains"].result
    got["displacements"] = measure(lambda: sum(float(np.abs(d).sum()) for _, d in Offsets(res).chunks()), repeat)
    got["clip_points"] = measure(lambda: extreme_points(lambda sl: clip_points(ch, S[sl], cfg), len(S)), repeat)
    print(f"dynamics path, char1 + {m.num_frames} frames ({rig.chains.num_chains} chains, {len(res.vertex)} driven "
          f"vertices), CPU-s median of {repeat} (before issue 12's fixed-cost work -> now), load average "
          f"{os.getloadavg()[0]:.1f}:")
    for k, v in got.items():
        print(f"  {k:14s} {FIXED_BEFORE[k]:6.2f} -> {v.cpu:6.2f}")
    print(f"  {'total':14s} {sum(FIXED_BEFORE.values()):6.2f} -> {sum(v.cpu for v in got.values()):6.2f}  "
          f"(the displacements were computed twice before: add {FIXED_BEFORE['displacements']:.2f} to 'before')")
    if res.rig is not None and res.rig.__dict__.get("sheet") is not None:
        print(f"  with the cloth sheet, one displacement pass was {CLOTH_SHEET_DISPLACEMENTS_BEFORE:.1f} CPU-s before "
              f"Sheet.limit went sparse")
    return {k: v.cpu for k, v in got.items()}


def main() -> None:
    from rig2wave import runtime
    from rig2wave.motion import list_motions

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--motions", default=None, help="comma-separated built-in motions (default: all)")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--cost-motion", default=None,
                    help="motion of the cost run (default: ../shared fair1/dab.bvh, 339 frames, else 'dance')")
    ap.add_argument("--skip-table", action="store_true", help="only the cost run")
    ap.add_argument("--fixed", action="store_true", help="only the fixed cost of the dynamics path (issue 12)")
    ap.add_argument("--shared", default=str(REPO.parent / "shared"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    runtime.QUIET = True
    if args.fixed:
        fixed_cost(Path(args.shared), args.repeat)
        return
    size = tuple(int(s) for s in args.size.split("x"))
    t0 = time.perf_counter()
    ch = example_character()
    print(f"bundled example: {ch.mesh.num_vertices} vertices, built in {time.perf_counter() - t0:.1f} s; "
          f"SDI vertices {int((np.asarray(ch.sdi_weight) > 0).sum())}")
    names = args.motions.split(",") if args.motions else [n for n, _ in list_motions()]
    if not args.skip_table:
        secondary_table(ch, names, size)
    dab = REPO.parent / "shared" / "data" / "animated_drawings" / "examples" / "bvh" / "fair1" / "dab.bvh"
    motion = args.cost_motion or (str(dab) if dab.is_file() else "dance")
    cost(ch, motion, args.frames, args.size)


if __name__ == "__main__":
    main()
