"""Callable modules: ``rig2wave.build(...)`` and ``rig2wave.animate(...)`` are the modules
``rig2wave/build.py`` and ``rig2wave/animate.py`` themselves, made callable.

A package attribute named like a submodule is replaced by the submodule as soon as anything imports
it (``import rig2wave.build`` sets ``rig2wave.build``), so a plain function ``rig2wave.build`` could
not survive. Instead the module's class is swapped for a ``ModuleType`` subclass whose ``__call__``
runs the module's entry point (supported since Python 3.5), and ``inspect.signature`` sees the entry
point's signature. Nothing else about the module changes.
"""

from __future__ import annotations

import inspect
import sys
import types
from typing import Any, Callable


def install(module_name: str, entry: Callable[..., Any]) -> None:
    """Make ``sys.modules[module_name]`` callable: calling it calls ``entry``."""

    class EntryPointModule(types.ModuleType):
        def __call__(self, *args: Any, **kwargs: Any) -> Any:
            return entry(*args, **kwargs)

    module = sys.modules[module_name]
    module.__class__ = EntryPointModule
    module.__signature__ = inspect.signature(entry)  # type: ignore[attr-defined]
