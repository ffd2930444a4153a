"""``rig2wave edit ANIMATION_DIR --drawing EDITED.png [--mask PAINTED.png] [--out DIR]``: propagate an
edit of the reference drawing to every frame (rig2wave.edit): the same geometry, rig and motion
re-rendered with the edited textures, and the mask sequence M = SDI ∪ edit for ``refine``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("animation", metavar="ANIMATION_DIR", help="an animation folder written by 'rig2wave animate'")
    parser.add_argument("--drawing", required=True, metavar="EDITED.png",
                        help="the edited reference drawing: ANIMATION_DIR/character/image.png repainted")
    parser.add_argument("--mask", metavar="PAINTED.png", help="an extra painted edit mask (255 = edited), "
                        "same size as the drawing; united with the difference to the reference")
    parser.add_argument("--out", metavar="DIR", help="edited animation folder (default ANIMATION_DIR-edit)")
    parser.add_argument("--motion", metavar="NAME_OR_BVH",
                        help="the animation's motion, when its recorded source is no longer there")
    parser.add_argument("--tolerance", type=int, default=None,
                        help="largest per-channel difference (0..255) counted as unchanged (default 24)")


def run(args: argparse.Namespace) -> int:
    from rig2wave import runtime
    from rig2wave.edit import EditConfig, edit_animation

    runtime.QUIET = args.quiet
    cfg = EditConfig()
    if args.tolerance is not None:
        cfg.tolerance = args.tolerance
    anim = Path(args.animation)
    out = Path(args.out) if args.out else anim.parent / f"{anim.resolve().name}-edit"
    timings = runtime.Timings()
    out, report = edit_animation(anim, args.drawing, out, painted=args.mask, cfg=cfg, motion=args.motion,
                                 timings=timings)
    print(f"edited animation written to {out}: {report['edited_px']} edited pixels, "
          f"{report['edit_vertices']} surface vertices in the edit mask ({timings.total():.1f} s)")
    for item in report["needs_refine"]:
        print(f"needs refine: {item['what']}: {item['pixels']} pixels, bbox {item['bbox']}; "
              f"run 'rig2wave refine {out} --weights ...' to regenerate it")
    return 0
