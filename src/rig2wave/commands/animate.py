"""``rig2wave animate DRAWING_OR_CHARACTER_DIR --motion NAME_OR_BVH --out DIR``: the 3D-guided
animation, its guidance sequences and videos (layout: docs/conventions.md). Given a drawing, the
character is built first with all of ``rig2wave build``'s options."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig2wave.commands.motions import add_motion_arguments, motion_overrides
from rig2wave.errors import InputError


def add_animate_arguments(parser: argparse.ArgumentParser, motion_default: str | None = None) -> None:
    """Motion, output and rendering options (shared with ``rig2wave demo``)."""
    g = parser.add_argument_group("animation")
    g.add_argument("--motion", required=motion_default is None, default=motion_default, metavar="NAME_OR_BVH",
                   help="a built-in motion name (see 'rig2wave motions'), a BVH file or an AnimatedDrawings "
                        "motion config (motion.yaml: its BVH, frame range and up axis)"
                        + (f" (default {motion_default})" if motion_default else ""))
    g.add_argument("--size", default=None, metavar="WxH", help="output size in pixels (default 512x512)")
    g.add_argument("--fps", type=float, default=None, help="output frame rate (default: the motion's)")
    g.add_argument("--start", type=int, default=None, help="first output frame (after resampling)")
    g.add_argument("--end", type=int, default=None, help="end output frame, exclusive")
    g.add_argument("--skinning", choices=["lbs", "dqs"], default=None, help="skinning method (default lbs)")
    g.add_argument("--format", default=None, metavar="LIST",
                   help="comma-separated outputs among mp4, gif, png (png = frames/ folder), sheet (sheet/: PNG "
                        "atlas + JSON frame table for game engines); default png,mp4,gif")
    g.add_argument("--sheet-max-size", type=int, default=None, metavar="PX",
                   help="largest sprite-sheet page side in pixels, 256..8192 (default 4096); more frames go to "
                        "further pages")
    g.add_argument("--transparent", action="store_true", help="transparent background in png/gif frames")
    g.add_argument("--projection", choices=["orthographic", "perspective"], default=None,
                   help="camera projection (default orthographic, the paper's)")
    g.add_argument("--orbit", type=float, default=None, metavar="DEG",
                   help="turn the camera this many degrees about the character over the clip")
    g.add_argument("--pose-channel-order", choices=["unianimate", "rgb"], default=None,
                   help="stored channel order of the OpenPose images (default unianimate: R/B swapped)")
    g.add_argument("--dynamics", choices=["auto", "on", "off"], default=None,
                   help="secondary dynamics of hair/skirt regions (default auto: on when regions exist; "
                        "off reproduces plain skinning exactly)")
    g.add_argument("--dynamics-preset", choices=["soft", "bouncy", "stiff"], default=None,
                   help="spring parameters of the dynamics (default soft)")
    g.add_argument("--no-contours", action="store_true",
                   help="frames without the re-drawn contour lines (the plain coarse render)")
    g.add_argument("--no-guidance", action="store_true", help="skip the guidance/ sequences")
    g.add_argument("--no-glb", action="store_true", help="skip the animated character.glb")
    g.add_argument("--glb-lines", action="store_true", help="the drawing's lines in the GLB's texture")
    g.add_argument("--glb-outline", type=float, default=None, metavar="SCALE", nargs="?", const=1.0,
                   help="an outline mesh (inverted hull, line colour) in the GLB, SCALE x the outer half of the "
                        "drawing's line width (default 1 when given)")
    g.add_argument("--export-bvh", metavar="FILE", default=None,
                   help="also write the retargeted motion as a BVH file (Blender and bvh parsers read it)")
    g.add_argument("--overwrite", action="store_true",
                   help="replace an existing --export-bvh file (--out folders: only earlier animations are replaced)")
    g.add_argument("--bone-names", choices=["rig2wave", "mixamo"], default=None,
                   help="joint names in the GLB and BVH: rig2wave (default) or mixamo (Mixamo / Unity Humanoid)")
    g.add_argument("--config", metavar="YAML", help="AnimateConfig YAML; command-line options override it")
    add_motion_arguments(parser.add_argument_group("motion source (BVH reading and retargeting)"))


#: value options (argparse dest -> AnimateConfig field path), applied when given
OPTION_FIELDS = {
    "size": "size", "fps": "fps", "skinning": "skinning", "dynamics": "dynamics.mode",
    "dynamics_preset": "dynamics.preset", "glb_outline": "glb_outline", "export_bvh": "export_bvh",
    "bone_names": "bone_names", "sheet_max_size": "sheet_max_size", "projection": "camera.projection", "orbit": "camera.orbit_deg",
    "pose_channel_order": "guidance.pose_channel_order",
}
#: switches (argparse dest -> (field path, value set when the switch is on))
SWITCH_FIELDS = {
    "transparent": ("transparent", True), "no_guidance": ("write_guidance", False),
    "no_contours": ("style.enabled", False), "no_glb": ("glb", False), "glb_lines": ("glb_lines", True),
    "overwrite": ("overwrite", True),
}


def _set(cfg, path: str, value) -> None:
    """Set the (dotted) field ``path`` of ``cfg``: ``_set(cfg, "camera.orbit_deg", 90.0)``."""
    *owners, name = path.split(".")
    for owner in owners:
        cfg = getattr(cfg, owner)
    setattr(cfg, name, value)


def config_from_args(args: argparse.Namespace):
    """A validated AnimateConfig from --config and the command-line options."""
    import dataclasses

    from rig2wave.animate import AnimateConfig
    from rig2wave.config import load_yaml, validate

    cfg = load_yaml(AnimateConfig, args.config) if args.config else AnimateConfig()
    for dest, path in OPTION_FIELDS.items():
        if getattr(args, dest) is not None:
            _set(cfg, path, getattr(args, dest))
    for dest, (path, value) in SWITCH_FIELDS.items():
        if getattr(args, dest):
            _set(cfg, path, value)
    if args.format is not None:
        cfg.formats = tuple(f.strip().lower() for f in args.format.split(",") if f.strip())
        if not cfg.formats:
            raise InputError(f"--format {args.format!r} names no output; give a comma list among mp4, gif, png, sheet")
    over = motion_overrides(args)
    over.update({k: getattr(args, k) for k in ("start", "end") if getattr(args, k) is not None})
    if over:
        cfg.motion = dataclasses.replace(cfg.motion, **over)
    return validate(cfg)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from rig2wave.commands.build import add_build_arguments

    parser.add_argument("input", metavar="DRAWING_OR_CHARACTER_DIR",
                        help="a drawing (built first) or a character folder written by 'rig2wave build'")
    parser.add_argument("--out", required=True, metavar="DIR", help="animation folder to write")
    add_animate_arguments(parser)
    add_build_arguments(parser)


#: build options (argparse dests) that only make sense with a drawing as input
BUILD_OPTIONS = ("mask", "joints", "hair_front", "hair_right", "sdi_front", "sdi_back", "build_config")


def run(args: argparse.Namespace) -> int:
    from rig2wave import animate, build, runtime
    from rig2wave.motion import list_motions, load_source
    from rig2wave.commands.build import build_config_from_args
    from rig2wave.io.files import check_out_dir, check_writable_dir

    runtime.QUIET = args.quiet
    cfg = config_from_args(args)  # bad options fail before any work
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out '{out}' exists and is not a folder; choose another --out")
    src = Path(args.input)
    protect = [src, args.motion if Path(args.motion).is_file() else None, args.config, args.mapping,
               *(getattr(args, k, None) for k in BUILD_OPTIONS)]
    check_out_dir(out, protect, sealed=[src] if src.is_dir() else [])  # inputs are never replaced
    check_writable_dir(out.resolve().parent)
    if not (Path(args.motion).is_file() or args.motion in dict(list_motions())):
        load_source(args.motion, cfg.motion)  # the clear unknown-motion error, before any build work
    timings = runtime.Timings()
    given = [f"--{k.replace('_', '-')}" for k in BUILD_OPTIONS if getattr(args, k, None)]
    if src.is_dir() and given:
        raise InputError(f"{', '.join(given)} only apply when building from a drawing, but '{src}' is a built "
                         f"character folder; rebuild it with 'rig2wave build' or pass the drawing instead")
    # the Python API's entry points; bars only on a terminal, --quiet silences
    ui = {"progress": None, "quiet": args.quiet, "timings": timings}
    if src.is_dir():
        character = src  # loaded and copied into OUT/character by rig2wave.animate
    elif src.is_file():
        character = build(build_config_from_args(args, drawing=src), **ui)
    else:
        raise InputError(f"'{src}' does not exist; give a drawing (PNG/JPEG) or a character folder")
    inputs = {"input": str(src), "motion_arg": str(args.motion),
              **{k: getattr(args, k) for k in BUILD_OPTIONS if getattr(args, k, None)}}
    animate(character, args.motion, out=out, config=cfg, record={"seed": args.seed, "inputs": inputs},
            protect=protect, **ui)
    print(f"animation written to {out} ({timings.total():.1f} s: "
          + ", ".join(f"{k} {v:.2f}" for k, v in timings.seconds.items()) + ")")
    return 0
