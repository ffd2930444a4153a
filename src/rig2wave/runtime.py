"""Run bookkeeping shared by the commands: progress bars, seeded generators, stage timings, run.json."""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Iterator, TypeVar

import numpy as np

from rig2wave import FORMAT_VERSION, __version__

T = TypeVar("T")

#: Set by the CLI's --quiet; library callers pass ``quiet=`` explicitly.
QUIET = False


def progress(it: Iterable[T], desc: str, total: int | None = None, quiet: bool | None = None) -> Iterable[T]:
    """tqdm progress over ``it`` on stderr, silenced by --quiet."""
    from tqdm import tqdm

    q = QUIET if quiet is None else quiet
    return tqdm(it, desc=desc, total=total, disable=q, leave=False, file=sys.stderr, dynamic_ncols=True)


def info(msg: str, quiet: bool | None = None) -> None:
    if not (QUIET if quiet is None else quiet):
        print(msg, file=sys.stderr)


def rng(seed: int) -> np.random.Generator:
    """The one way to get randomness in the geometric half: a seeded numpy Generator."""
    return np.random.default_rng(seed)


class Timings:
    """Wall-clock seconds per named stage: ``with timings("reconstruct"): ...``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    def total(self) -> float:
        return float(sum(self.seconds.values()))


def run_record(command: str, config: dict[str, Any], timings: Timings, **extra: Any) -> dict[str, Any]:
    """The content of a run.json: command, config, versions, timings, and extra fields."""
    from rig2wave.commands.env import versions

    return {
        "format_version": FORMAT_VERSION,
        "rig2wave": __version__,
        "command": command,
        "argv": sys.argv,
        "config": config,
        "versions": versions(),
        "timings_s": {k: round(v, 4) for k, v in timings.seconds.items()},
        "total_s": round(timings.total(), 4),
        **extra,
    }


def write_run_json(out_dir: str | Path, record: dict[str, Any]) -> Path:
    from rig2wave.io.files import write_json

    return write_json(Path(out_dir) / "run.json", record)
