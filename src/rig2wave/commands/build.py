"""``rig2wave build DRAWING --out DIR``: turn one drawing into a rigged, layered 3D character.

``add_build_arguments`` / ``build_config_from_args`` are shared with ``rig2wave animate``, which
builds the character first when it is given a drawing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rig2wave.errors import ConfigError, InputError


def add_build_arguments(parser: argparse.ArgumentParser) -> None:
    """The drawing's companion files and the config file (everything but DRAWING and --out)."""
    g = parser.add_argument_group("character building")
    g.add_argument("--mask", metavar="M", help="foreground mask PNG (255 = character); default: alpha or automatic")
    g.add_argument("--joints", metavar="CHAR_CFG", help="AnimatedDrawings char_cfg.yaml (joints beyond its 16, e.g. "
                   "right_shoulder2/right_elbow2/right_hand2, become extra limbs); default: automatic joints")
    g.add_argument("--hair-front", metavar="S_FRONT", help="front-view hair mask PNG (Hair Layering Modeling)")
    g.add_argument("--hair-right", metavar="S_RIGHT", help="right-view hair mask PNG (same framing)")
    g.add_argument("--sdi-front", metavar="M_FRONT", help="front SDI mask PNG (255 = regenerate / dynamic)")
    g.add_argument("--sdi-back", metavar="M_BACK", help="back SDI mask PNG (255 = regenerate / dynamic)")
    g.add_argument("--build-config", metavar="YAML",
                   help="YAML with keys drawing/reconstruct/rig overriding the build parameters")


def build_config_from_args(args: argparse.Namespace, drawing: str | Path | None = None):
    """A validated BuildConfig from the parsed arguments (``drawing`` defaults to args.drawing)."""
    from rig2wave.build import BuildConfig
    from rig2wave.config import from_dict, read_yaml_mapping

    data: dict = {}
    if getattr(args, "build_config", None):
        data = read_yaml_mapping(args.build_config, "build config")
    files = {"image": str(drawing if drawing is not None else args.drawing), "mask": args.mask,
             "joints": args.joints, "hair_front": args.hair_front, "hair_right": args.hair_right,
             "sdi_front": args.sdi_front, "sdi_back": args.sdi_back}
    drawing_cfg = data.setdefault("drawing", {})
    if not isinstance(drawing_cfg, dict):
        raise InputError(f"build config '{args.build_config}': 'drawing' must be a mapping")
    drawing_cfg.update({k: v for k, v in files.items() if v is not None})  # the command line wins
    if not getattr(args, "build_config", None):
        return from_dict(BuildConfig, data, where="build")
    try:
        return from_dict(BuildConfig, data, where=str(args.build_config))
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if str(args.build_config) in msg else f"build config '{args.build_config}': {msg}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("drawing", metavar="DRAWING", help="the character drawing (PNG/JPEG)")
    parser.add_argument("--out", required=True, metavar="DIR", help="character folder to write")
    add_build_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from rig2wave import build, runtime

    runtime.QUIET = args.quiet
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out '{out}' exists and is not a folder; choose another --out")
    timings = runtime.Timings()
    # the Python API's entry point; bars only on a terminal, --quiet silences
    character = build(build_config_from_args(args), out=out, progress=None, quiet=args.quiet, timings=timings,
                      record={"seed": args.seed}, protect=(args.build_config,))
    m, s = character.mesh, character.skeleton
    stages = ", ".join(f"{k} {v:.2f}" for k, v in timings.seconds.items())
    print(f"built {out}: {m.num_vertices} vertices, {len(m.faces)} faces, {int((m.part == 1).sum())} hair vertices, "
          f"{s.num_joints} joints in {timings.total():.2f} s ({stages})")
    from rig2wave.drawing.char_cfg import describe_roles

    for line in describe_roles(character.drawing.meta if character.drawing is not None else {}):
        runtime.info(f"  joint {line}")
    return 0
