"""``rig2wave dataset build|merge``: build the domain-adaptation dataset (rig2wave.training.dataset_build).

    rig2wave dataset build --drawings DIR --motions DIR_OR_NAMES --out DATASET [--shard i/n] [--workers N]
    rig2wave dataset merge DATASET        # after all shards of a cluster run finished
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    b = sub.add_parser("build", help="build (or resume) the dataset; merges the manifest at the end",
                       description="Build characters, motion clips and turntables with guidance and ground truth.")
    b.add_argument("--drawings", required=True, metavar="DIR",
                   help="character folders (texture.png/drawing.png + mask.png, char_cfg.yaml, hair_*.png, "
                        "sdi_*.png) or drawing images with <name>_mask.png ... siblings")
    b.add_argument("--motions", required=True, metavar="DIR_OR_NAMES",
                   help="folder of BVH files (recursive) or a comma list of built-in names / .bvh paths")
    b.add_argument("--out", required=True, metavar="DIR", help="dataset folder")
    b.add_argument("--shard", metavar="i/n", help="build only shard i of n (characters by a stable hash)")
    b.add_argument("--workers", type=int, default=1, metavar="N", help="parallel processes (default 1)")
    b.add_argument("--size", default="512x512", metavar="WxH", help="clip resolution (default 512x512)")
    b.add_argument("--fps", type=float, default=8.0, help="clip frame rate (default 8)")
    b.add_argument("--max-frames", type=int, metavar="N", help="trim every motion clip to N frames")
    b.add_argument("--turntable-frames", type=int, default=60, metavar="N",
                   help="frames of the rest-pose turntable per character (default 60; 0 = none)")
    b.add_argument("--eval-fraction", type=float, default=0.2, help="share of characters held out (default 0.2)")
    b.add_argument("--eval-characters", metavar="A,B", help="put exactly these characters in the eval split")
    b.add_argument("--dynamics", default="auto", choices=("auto", "on", "off"), help="secondary dynamics")
    b.add_argument("--no-contours", action="store_true", help="ground truth without drawing-style contours")
    b.add_argument("--build-config", metavar="YAML", help="BuildConfig overrides (drawing/reconstruct/rig)")
    m = sub.add_parser("merge", help="rebuild manifest.jsonl and summary.json from finished clips and shard parts")
    m.add_argument("dataset", metavar="DIR")
    for p in (b, m):
        p.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def _print_summary(summary: dict) -> None:
    cs = summary["clips_by_split"]
    print(f"{summary['clips']} clips (train {cs['train']}, eval {cs['eval']}); characters: train "
          f"{len(summary['characters_by_split']['train'])}, eval {len(summary['characters_by_split']['eval'])}")
    note = summary.get("split", {}).get("note")
    if note:
        print(f"  split: {note}")
    for name, reason in summary["failed_characters"].items():
        print(f"  failed character {name}: {reason}")
    for clip, status in summary["failed_clips"].items():
        print(f"  {clip}: {status}")


def run(args: argparse.Namespace) -> int:
    from rig2wave import runtime
    from rig2wave.config import validate
    from rig2wave.training.dataset_build import DatasetConfig, build_dataset, merge_dataset, parse_shard

    runtime.QUIET = args.quiet
    if args.action == "merge":
        summary = merge_dataset(args.dataset)
    else:
        cfg = validate(DatasetConfig(
            drawings=args.drawings, motions=args.motions, out=args.out, size=args.size, fps=args.fps,
            max_frames=args.max_frames, turntable_frames=args.turntable_frames, eval_fraction=args.eval_fraction,
            eval_characters=tuple(s.strip() for s in (args.eval_characters or "").split(",") if s.strip()),
            dynamics=args.dynamics, contours=not args.no_contours, workers=args.workers,
            shard=parse_shard(args.shard) if args.shard else None, build_config=args.build_config))
        from rig2wave.io.files import removed_if_left_empty

        with removed_if_left_empty(cfg.out):  # a failed first build leaves no empty --out behind
            summary = build_dataset(cfg)
    _print_summary(summary)
    return 0
