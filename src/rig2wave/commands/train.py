"""``rig2wave train``: placeholder until its stage lands (see the open issues)."""

from __future__ import annotations

import argparse

from rig2wave.errors import Rig2WaveError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    raise Rig2WaveError("'rig2wave train' is not available in this version yet")
