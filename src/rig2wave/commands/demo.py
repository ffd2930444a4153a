"""``rig2wave demo [--out DIR]``: build the bundled example character and animate it end to end
(accepts every option of ``rig2wave animate``)."""

from __future__ import annotations

import argparse

DEFAULT_MOTION = "dance"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from rig2wave.commands.animate import add_animate_arguments

    parser.add_argument("--out", default="rig2wave-demo", metavar="DIR",
                        help="animation folder to write (default ./rig2wave-demo)")
    add_animate_arguments(parser, motion_default=DEFAULT_MOTION)


def run(args: argparse.Namespace) -> int:
    from rig2wave.assets import example_paths
    from rig2wave.commands import animate as animate_cmd

    paths = example_paths()
    args.input = str(paths["drawing"])
    args.mask = None
    args.joints = str(paths["joints"]) if "joints" in paths else None
    args.hair_front = str(paths["hair_front"])
    args.hair_right = None
    args.sdi_front = str(paths["sdi_front"])
    args.sdi_back = str(paths["sdi_back"])
    args.build_config = None
    return animate_cmd.run(args)
