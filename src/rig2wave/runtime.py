"""Run bookkeeping shared by the commands: progress bars, seeded generators, stage timings, run.json."""

from __future__ import annotations

import contextlib
import contextvars
import importlib.metadata
import platform
import sys
import time
from typing import Any, Callable, Iterable, Iterator, Sequence, TypeVar

import numpy as np

from rig2wave import FORMAT_VERSION, __version__

T = TypeVar("T")

#: distributions whose versions run.json and ``rig2wave env`` record (read from package metadata: nothing is imported)
PACKAGES = ["numpy", "scipy", "opencv-python-headless", "scikit-image", "pillow", "trimesh", "pygltflib",
            "fast-simplification", "isal", "moderngl", "imageio", "imageio-ffmpeg", "pyyaml", "tqdm", "torch",
            "safetensors"]

#: Set by the CLI's --quiet; library callers pass ``quiet=`` explicitly or use :func:`output`.
QUIET = False

#: Per-call output settings (progress bars, info messages) set by :func:`output`, e.g. by the Python API;
#: a context variable, so concurrent API calls in different threads do not see each other's settings.
_OUTPUT: contextvars.ContextVar[tuple[bool | None, bool | None]] = contextvars.ContextVar(
    "rig2wave_output", default=(None, None))


@contextlib.contextmanager
def output(progress: bool | None = None, quiet: bool | None = None) -> Iterator[None]:
    """Within the block: ``progress`` True draws bars always, False never, None only when stderr is a
    terminal (the CLI's default); ``quiet`` True silences bars and info messages, None defers to QUIET."""
    token = _OUTPUT.set((progress, quiet))
    try:
        yield
    finally:
        _OUTPUT.reset(token)


def _quiet(quiet: bool | None) -> bool:
    if quiet is not None:
        return quiet
    ctx = _OUTPUT.get()[1]
    return QUIET if ctx is None else ctx


#: A callback ``(desc, n, total)`` told of every step of :func:`progress` in this context (the web app's
#: live progress); set by :func:`observe`.
_OBSERVER: contextvars.ContextVar[Callable[[str, int, int | None], None] | None] = contextvars.ContextVar(
    "rig2wave_observer", default=None)


@contextlib.contextmanager
def observe(callback: Callable[[str, int, int | None], None]) -> Iterator[None]:
    """Within the block, every :func:`progress` loop calls ``callback(desc, n_done, total)`` before each step
    and once at its end (independent of the bars and of --quiet)."""
    token = _OBSERVER.set(callback)
    try:
        yield
    finally:
        _OBSERVER.reset(token)


def _observed(it: Iterable[T], desc: str, total: int | None, cb) -> Iterator[T]:
    if total is None and hasattr(it, "__len__"):
        total = len(it)  # type: ignore[arg-type]
    n = 0
    for x in it:
        cb(desc, n, total)
        yield x
        n += 1
    cb(desc, n, total)


def progress(it: Iterable[T], desc: str, total: int | None = None, quiet: bool | None = None) -> Iterable[T]:
    """tqdm progress over ``it`` on stderr: drawn only when stderr is a terminal (so logs and pipes get no
    bars) unless :func:`output` says otherwise; silenced by --quiet. An :func:`observe` callback is told
    of every step either way."""
    cb = _OBSERVER.get()
    if cb is not None:
        it = _observed(it, desc, total, cb)
    if _quiet(quiet):
        return it
    bars = _OUTPUT.get()[0]
    if bars is False:
        return it
    from tqdm import tqdm

    # disable=None is tqdm's "disable when the file is not a TTY"
    return tqdm(it, desc=desc, total=total, disable=None if bars is None else False, leave=False,
                file=sys.stderr, dynamic_ncols=True)


def info(msg: str, quiet: bool | None = None) -> None:
    if not _quiet(quiet):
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


def versions(packages: Sequence[str] = tuple(PACKAGES)) -> dict[str, str]:
    """rig2wave's, Python's and each of ``packages``' version, read without importing them ("not installed"
    where absent)."""
    out = {"rig2wave": __version__, "python": platform.python_version()}
    for name in packages:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def run_record(command: str, config: dict[str, Any], timings: Timings, **extra: Any) -> dict[str, Any]:
    """The content of a run.json: command, config, versions, timings, and extra fields."""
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
