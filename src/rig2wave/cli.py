"""The ``rig2wave`` command: one entry point and a table of subcommands.

Each subcommand lives in ``rig2wave.commands.<module>`` and exposes
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported lazily, so
``rig2wave env`` works without torch and a broken optional stack affects only its command.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys

from rig2wave import __version__
from rig2wave.errors import Rig2WaveError, UsageError, one_line

#: name -> (module under rig2wave.commands, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "build": ("build", "turn one drawing into a rigged, layered 3D character"),
    "animate": ("animate", "animate a drawing or character with a motion; write guidance and video"),
    "edit": ("edit", "propagate an edit of the reference drawing to every frame of an animation"),
    "scene": ("scene", "render an AnimatedDrawings scene config (several characters, a background) as one video"),
    "demo": ("demo", "run the bundled example end to end"),
    "motions": ("motions", "list the built-in motions"),
    "refine": ("refine", "refine an animation with the diffusion stage (SDI)"),
    "dataset": ("dataset", "build a domain-adaptation dataset"),
    "train": ("train", "fine-tune the video model"),
    "evaluate": ("evaluate", "compute metrics on animations"),
    "ui": ("ui", "the local web app: drawing -> fixes -> motion -> animation in one page ([ui] extra)"),
    "env": ("env", "print versions and available backends"),
}


#: Worker threads of the libraries under the commands that render, as environment defaults set before numpy,
#: OpenCV and the GL context load (an exported value wins): llvmpipe rasterizes on the calling thread
#: (``LP_NUM_THREADS=0``), OpenBLAS and OpenCV run single-threaded. ``animate`` already overlaps its stages on
#: its own threads (render | lines | ffmpeg), and these libraries' extra workers spend CPU-s handing work over and
#: spin-waiting on an idle core (the AnimatedDrawings-equivalent job's figures before and after: README,
#: Performance). Export e.g. ``LP_NUM_THREADS=2`` for the libraries' own defaults. The Python API leaves the
#: environment alone; ``main`` removes what it set when the command returns.
THREAD_DEFAULTS = {"LP_NUM_THREADS": "0", "OPENBLAS_NUM_THREADS": "1", "OPENCV_FOR_THREADS_NUM": "1"}

#: The commands that get THREAD_DEFAULTS.
RENDER_COMMANDS = frozenset({"build", "animate", "edit", "scene", "demo"})


def thread_defaults(command: str | None, environ=os.environ) -> dict[str, str]:
    """The THREAD_DEFAULTS of ``command`` that ``environ`` does not set already ({} for other commands)."""
    if command not in RENDER_COMMANDS:
        return {}
    return {k: v for k, v in THREAD_DEFAULTS.items() if k not in environ}


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="no progress bars or info messages")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random step (default 0)")


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one 'rig2wave: error:' line (exit 2) instead of usage + message."""

    def error(self, message: str):
        # the CLI prints 'rig2wave: error: ' before it; a subcommand's own parser names the subcommand
        command = self.prog.partition(" ")[2]
        raise UsageError(f"{command + ': ' if command else ''}{message}; see '{self.prog} --help'")

    def parse_args(self, args=None, namespace=None):
        ns, extra = self.parse_known_args(args, namespace)
        if extra:  # name the subcommand whose options were given, not the top-level parser
            command = getattr(ns, "command", None)
            prog = f"{self.prog} {command}" if command else self.prog
            raise UsageError(f"{command + ': ' if command else ''}unrecognized arguments: {' '.join(extra)}; "
                             f"see '{prog} --help'")
        return ns


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rig2wave",
        description="One hand-drawn character + one 3D motion -> a natural animation (From Rigging to Waving).",
        epilog="Run 'rig2wave COMMAND --help' for a command's options; 'rig2wave demo' tries the bundled example.")
    parser.add_argument("--version", action="version", version=f"rig2wave {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        add_common_arguments(p)
        if only is None or only == name:
            mod = importlib.import_module(f"rig2wave.commands.{module}")
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    chosen = next((a for a in argv if a in COMMANDS), None)
    added = thread_defaults(chosen)
    os.environ.update(added)  # before any command module loads numpy, cv2 or GL; its child processes inherit them
    try:
        return _run(argv, chosen)
    finally:  # an in-process caller (the API, a test) gets its environment back: later child processes see no change
        for k in added:
            os.environ.pop(k, None)


def _run(argv: list[str], chosen: str | None) -> int:
    try:
        parser = build_parser(only=chosen)
        args = parser.parse_args(argv)
        if getattr(args, "_run", None) is None:  # no command given: a usage error
            parser.print_help(sys.stderr)
            return 2
        return int(args._run(args) or 0)
    except Rig2WaveError as exc:
        print(f"rig2wave: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except OSError as exc:  # disk full, permissions, a vanished file: the environment, not a bug
        name = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        what = exc.strerror or (exc.args[0] if exc.args else type(exc).__name__)
        hint = "; free some disk space and run again" if exc.errno == errno.ENOSPC else "; check the path and run again"
        print(f"rig2wave: error: {one_line(f'{type(exc).__name__}{name}: {what}', 400)}{hint} "
              "(outputs are written atomically: earlier ones are intact)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rig2wave: interrupted; outputs written so far are complete files", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
