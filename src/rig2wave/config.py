"""Typed dataclass configs: one per component, validated once, shared by CLI, YAML and Python.

A component config is a ``@dataclass`` with a ``validate()`` method that raises ConfigError.
``from_dict`` refuses unknown keys (naming them and the valid ones), ``to_dict`` gives plain
JSON/YAML data, and saved artifacts embed it together with ``FORMAT_VERSION``.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from rig2wave.errors import ConfigError

T = TypeVar("T")


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain-data dict of a (nested) dataclass config."""
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            v = to_dict(v)
        elif isinstance(v, tuple):
            v = list(v)
        elif isinstance(v, Path):
            v = str(v)
        out[f.name] = v
    return out


def from_dict(cls: type[T], data: dict[str, Any] | None, where: str = "config") -> T:
    """Build ``cls`` from a dict, recursing into nested dataclass fields, then validate."""
    data = dict(data or {})
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid keys are {sorted(names)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        tp = hints.get(name)
        if dataclasses.is_dataclass(tp) and isinstance(value, dict):
            value = from_dict(tp, value, f"{where}.{name}")
        elif _is_tuple_type(tp) and isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    cfg = cls(**kwargs)
    validate(cfg)
    return cfg


def _is_tuple_type(tp: Any) -> bool:
    origin = typing.get_origin(tp)
    if origin is tuple:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(typing.get_origin(a) is tuple for a in typing.get_args(tp))
    return False


def validate(cfg: Any, where: str | None = None) -> Any:
    """Run ``validate()`` on a config and on its nested dataclass configs, after refusing any
    float field (or float in a tuple/list field) that is NaN or infinite."""
    where = where or type(cfg).__name__.removesuffix("Config").lower()
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            validate(v, f"{where}.{f.name}")
            continue
        for x in v if isinstance(v, (tuple, list)) else (v,):
            if isinstance(x, float) and not math.isfinite(x):
                raise ConfigError(f"{where}.{f.name} = {v!r} is not a finite number")
    check = getattr(cfg, "validate", None)
    if callable(check):
        check()
    return cfg


def read_yaml_mapping(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """The mapping in a YAML file (an empty file gives {}), or a ConfigError naming the file."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{what} '{path}' cannot be read ({exc}); give a YAML file") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{what} '{path}' must hold a mapping of keys to values")
    return data


def load_yaml(cls: type[T], path: str | Path) -> T:
    return from_dict(cls, read_yaml_mapping(path), where=str(path))


def check_range(where: str, name: str, value: float, lo: float | None = None, hi: float | None = None) -> None:
    """Raise ConfigError unless ``value`` is a finite number with lo <= value <= hi."""
    try:
        finite = math.isfinite(value)
    except TypeError:
        raise ConfigError(f"{where}.{name} = {value!r} is not a number") from None
    if not finite:
        raise ConfigError(f"{where}.{name} = {value!r} is not a finite number")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        raise ConfigError(f"{where}.{name} = {value!r} is outside {rng}")
