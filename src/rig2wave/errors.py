"""Exception types. Every user-facing failure is a ``Rig2WaveError``: the CLI prints its
message (which names the file, the bad value and the fix) and exits non-zero, with no
traceback."""

from __future__ import annotations


def shorten(value, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters (messages never echo a whole hostile value)."""
    try:
        r = repr(value)
    except Exception:  # noqa: BLE001 - a broken __repr__ must not hide the real error
        r = f"<{type(value).__name__}>"
    return r if len(r) <= limit else f"{r[:limit - 12]}... ({len(r)} chars)"


def one_line(message: str, limit: int = 1000) -> str:
    """A message on one line of at most ``limit`` characters (the CLI prints every error so)."""
    s = " ".join(str(message).split())
    return s if len(s) <= limit else f"{s[:limit - 40]}... (message cut, {len(s)} chars)"


class Rig2WaveError(Exception):
    """A failure caused by the user's input or environment, with a message that says how to fix it."""


class InputError(Rig2WaveError):
    """Bad input file or value (unreadable image, malformed BVH, mask of the wrong size, ...)."""


class UsageError(Rig2WaveError):
    """A command line argparse refuses (unknown option, missing or malformed value)."""


class ConfigError(Rig2WaveError):
    """A configuration value outside its valid range."""


class WeightsError(Rig2WaveError):
    """Missing or mismatching model weights."""


class MissingDependencyError(Rig2WaveError):
    """An optional dependency is not installed."""


def require(module: str, extra: str):
    """Import an optional dependency or fail with a message naming the extra that provides it.

    >>> torch = require("torch", "diffusion")
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            f"'{module}' is not installed; it is needed here. Install it with: pip install -e '.[{extra}]'"
        ) from exc
