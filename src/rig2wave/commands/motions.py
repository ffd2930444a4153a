"""``rig2wave motions``: list the built-in motions, inspect BVH files, export the clips as BVH."""

from __future__ import annotations

import argparse
from pathlib import Path

import rig2wave.runtime as runtime


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bvh", nargs="*", help="BVH files to inspect (frames, fps, axes, joint mapping)")
    parser.add_argument("--mapping", help="joint mapping YAML (canonical_name: source_joint) used with BVH files")
    parser.add_argument("--up-axis", default="auto", choices=["auto", "y", "z"], help="source up axis")
    parser.add_argument("--export", metavar="DIR", help="write every built-in motion as DIR/<name>.bvh (cm, Y-up)")
    parser.add_argument("--preview", metavar="DIR", help="write stick-figure previews (DIR/<name>.gif and "
                        "DIR/motions.png) of the built-in motions, or of the given BVH files, on the reference "
                        "skeleton")


def run(args: argparse.Namespace) -> int:
    from rig2wave.motion import MotionConfig, export_builtin, list_motions, load_source

    runtime.QUIET = args.quiet
    if args.preview:
        from rig2wave.motion import reference_skeleton, retarget
        from rig2wave.motion.preview import write_previews

        cfg = MotionConfig(mapping=args.mapping, up_axis=args.up_axis).validate()
        sk = reference_skeleton()
        names = args.bvh or [n for n, _ in list_motions()]
        items = [(Path(n).stem, retarget(load_source(n, cfg), sk, cfg))
                 for n in runtime.progress(names, "retarget")]
        for p in write_previews(args.preview, items, sk):
            runtime.info(f"wrote {p}")
        return 0
    if args.bvh:
        cfg = MotionConfig(mapping=args.mapping, up_axis=args.up_axis).validate()
        for path in args.bvh:
            s = load_source(path, cfg)
            m = s.meta
            print(f"{path}: {s.num_frames} frames, {s.fps:g} fps, {s.duration_s:.2f} s, {len(s.names)} joints, "
                  f"up axis {m['up_axis']}, {m['metres_per_unit']:.4g} m per unit, names '{m['mapping_profile']}'")
            for k, v in s.joint_map.items():
                print(f"  {k:15s} <- {v}")
        return 0
    if args.export:
        for p in export_builtin(args.export):
            runtime.info(f"wrote {p}")
        return 0
    rows = []
    for name, desc in list_motions():
        s = load_source(name)
        rows.append((name, str(s.num_frames), f"{s.duration_s:.1f}", desc))
    head = ("name", "frames", "seconds", "description")
    w = [max(len(r[i]) for r in rows + [head]) for i in range(3)]
    print(f"{head[0]:{w[0]}}  {head[1]:>{w[1]}}  {head[2]:>{w[2]}}  {head[3]}")
    for r in rows:
        print(f"{r[0]:{w[0]}}  {r[1]:>{w[1]}}  {r[2]:>{w[2]}}  {r[3]}")
    print("(any .bvh file works too: rig2wave animate ... --motion FILE.bvh)")
    return 0
