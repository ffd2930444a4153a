"""Motion benchmark: parse + retarget time for dab.bvh (and every built-in clip).

    python benchmarks/bench_motion.py [--bvh PATH] [--repeat N]

Prints per-stage wall time (best of N), frames per second, and the retargeting accuracy
(bone-direction error against the source, before and after foot cleanup). The target is the
reference A-pose skeleton (rig2wave.motion.reference_skeleton); a built character has the same
joint count, so the cost carries over.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from rig2wave.domain import forward_kinematics
from rig2wave.motion import MotionConfig, list_motions, load_source, reference_skeleton, retarget
from rig2wave.motion.bvh import parse_bvh
from rig2wave.motion.retarget import BONE_CHILD, heading_rotation, prepare_source

DEFAULT_BVH = Path(__file__).resolve().parents[2] / "shared/data/animated_drawings/examples/bvh/fair1/dab.bvh"


def best(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def direction_error_deg(src, sk, motion, cfg, skip=()):
    s = prepare_source(src, cfg)
    _, P = s.fk()
    sj = {k: s.index(v) for k, v in s.joint_map.items()}
    P = P @ heading_rotation(P[0], sj).T
    X = forward_kinematics(sk, motion)[:, :, :3, 3].astype(np.float64)
    errs = []
    for j, c in BONE_CHILD.items():
        if j in skip or j not in sj or c not in sj:
            continue
        dt = X[:, sk.index(c)] - X[:, sk.index(j)]
        ds = P[:, sj[c]] - P[:, sj[j]]
        cos = np.sum(dt * ds, -1) / np.linalg.norm(dt, axis=-1) / np.linalg.norm(ds, axis=-1)
        errs.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    e = np.concatenate(errs)
    return float(e.mean()), float(e.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bvh", default=str(DEFAULT_BVH))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    sk = reference_skeleton()
    legs = {f"{s}_{p}" for s in ("left", "right") for p in ("up_leg", "leg")}
    print(f"motion benchmark, target: reference skeleton ({sk.num_joints} joints), best of {args.repeat}")
    if Path(args.bvh).is_file():
        t_parse, data = best(lambda: parse_bvh(args.bvh), args.repeat)
        t_load, src = best(lambda: load_source(args.bvh), args.repeat)
        raw_cfg = MotionConfig(foot_cleanup=False)
        t_raw, raw = best(lambda: retarget(src, sk, raw_cfg), args.repeat)
        t_full, full = best(lambda: retarget(src, sk, MotionConfig()), args.repeat)
        F = src.num_frames
        print(f"\n{Path(args.bvh).name}: {F} frames at {src.fps:g} fps, {len(src.names)} source joints")
        print(f"  parse BVH text                 {t_parse * 1e3:8.1f} ms")
        print(f"  load (parse + map + axes)      {t_load * 1e3:8.1f} ms")
        print(f"  retarget, no foot cleanup      {t_raw * 1e3:8.1f} ms  ({F / t_raw:,.0f} frames/s)")
        print(f"  retarget with foot cleanup     {t_full * 1e3:8.1f} ms  ({F / t_full:,.0f} frames/s)")
        print(f"  parse + retarget total         {(t_load + t_full) * 1e3:8.1f} ms  "
              f"({(t_load + t_full) / F * 1e3:.3f} ms per frame)")
        m, x = direction_error_deg(src, sk, raw, raw_cfg)
        print(f"  bone-direction error, all bones, before cleanup: mean {m:.2e} deg, max {x:.2e} deg")
        m, x = direction_error_deg(src, sk, full, MotionConfig(), skip=legs)
        print(f"  after cleanup, bones other than the IK legs:     mean {m:.2e} deg, max {x:.2e} deg")
        m, x = direction_error_deg(src, sk, full, MotionConfig())
        print(f"  after cleanup, all bones:                        mean {m:.2f} deg, max {x:.2f} deg")
        planted = sum(b - a for segs in full.meta["contacts"].values() for a, b in segs)
        print(f"  planted foot-frames: {planted} of {2 * F}; root lifted in {full.meta['root_lift_frames']} frames")
    else:
        print(f"(no {args.bvh}; skipping the BVH part)")
    print("\nbuilt-in clips (generate + retarget with foot cleanup):")
    for name, _ in list_motions():
        t_gen, src = best(lambda: load_source(name), args.repeat)
        t_ret, _ = best(lambda: retarget(src, sk), args.repeat)
        print(f"  {name:6s} {src.num_frames:4d} frames  generate {t_gen * 1e3:6.1f} ms  retarget {t_ret * 1e3:6.1f} ms")


if __name__ == "__main__":
    main()
