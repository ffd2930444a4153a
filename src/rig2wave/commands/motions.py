"""``rig2wave motions``: list the built-in motions, inspect BVH files, export the clips as BVH."""

from __future__ import annotations

import argparse
from pathlib import Path

import rig2wave.runtime as runtime
from rig2wave.errors import InputError


def add_motion_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """How a BVH source is read and retargeted (MotionConfig fields); reusable by animate/demo
    together with ``motion_overrides``. Every default is None = keep the config's value."""
    parser.add_argument("--mapping", metavar="YAML", help="joint mapping file, 'canonical_name: source_joint' per "
                        "line, for BVH skeletons rig2wave does not recognise, or an AnimatedDrawings retarget config")
    parser.add_argument("--up-axis", choices=["auto", "y", "z", "x", "-y", "-z", "-x", "+y", "+z", "+x"],
                        help="the BVH's up axis, the axis its head points along (default auto)")
    parser.add_argument("--unit", help="metres per BVH unit: auto (default), m, cm, mm, inch, ft or a number")
    parser.add_argument("--heading", choices=["first_frame", "source"],
                        help="first_frame (default): face the camera at the first frame; source: keep the file's")
    parser.add_argument("--no-foot-cleanup", action="store_true", help="do not pin planted feet")


def motion_overrides(args: argparse.Namespace) -> dict:
    """MotionConfig fields given on the command line (for dataclasses.replace)."""
    out: dict = {}
    for k in ("mapping", "up_axis", "heading"):
        if getattr(args, k, None) is not None:
            out[k] = getattr(args, k)
    unit = getattr(args, "unit", None)
    if unit is not None:
        try:
            out["unit"] = float(unit)
        except ValueError:
            out["unit"] = unit
    if getattr(args, "no_foot_cleanup", False):
        out["foot_cleanup"] = False
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bvh", nargs="*", help="BVH files to inspect (frames, fps, axes, joint mapping)")
    add_motion_arguments(parser)
    parser.add_argument("--export", metavar="DIR", help="write every built-in motion as DIR/<name>.bvh (cm, Y-up)")
    parser.add_argument("--preview", metavar="DIR", help="write stick-figure previews (DIR/<name>.gif and "
                        "DIR/motions.png) of the built-in motions, or of the given BVH files, on the reference "
                        "skeleton")
    parser.add_argument("--overwrite", action="store_true", help="--export: replace existing DIR/<name>.bvh files")


def run(args: argparse.Namespace) -> int:
    from rig2wave.motion import MotionConfig, export_builtin, list_motions, load_source

    runtime.QUIET = args.quiet
    cfg = MotionConfig(**motion_overrides(args)).validate()
    if args.preview:
        from rig2wave.io.files import atomic_dir, check_out_dir, write_run_json
        from rig2wave.motion import reference_skeleton, retarget
        from rig2wave.motion.preview import write_previews

        check_out_dir(args.preview, args.bvh)  # before the work: never the inputs' folder or foreign files
        timings = runtime.Timings()
        sk = reference_skeleton()
        names = args.bvh or [n for n, _ in list_motions()]
        with timings("retarget"):
            items = [(Path(n).stem, retarget(load_source(n, cfg), sk, cfg))
                     for n in runtime.progress(names, "retarget")]
        with atomic_dir(args.preview, args.bvh) as stage:
            with timings("preview"):
                paths = write_previews(stage, items, sk)
            write_run_json(stage, runtime.run_record("motions --preview", {"motions": names}, timings))
        for p in paths:
            runtime.info(f"wrote {Path(args.preview) / p.name}")
        return 0
    if args.bvh:
        import dataclasses

        for path in args.bvh:  # the header, hierarchy and first frames are enough: any length is inspected fast
            s = load_source(path, dataclasses.replace(cfg, start=0, end=1, fps=None))
            m = s.meta
            n = m.get("frames_in_file", s.num_frames)
            print(f"{path}: {n} frames, {s.fps:g} fps, {n / s.fps:.2f} s, {len(s.names)} joints, "
                  f"up axis {m['up_axis']}, {m['metres_per_unit']:.4g} m per unit, names '{m['mapping_profile']}'")
            for k, v in s.joint_map.items():
                print(f"  {k:15s} <- {v}")
        return 0
    if args.export:
        from rig2wave.io.files import check_out_file

        if Path(args.export).exists() and not Path(args.export).is_dir():
            raise InputError(f"--export '{args.export}' is a file; give a folder")
        for name, _ in list_motions():  # every file first: a refusal writes nothing
            check_out_file(Path(args.export) / f"{name}.bvh", overwrite=args.overwrite, what="exported file")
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
