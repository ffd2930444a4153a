"""Typed dataclass configs: one per component, validated once, shared by CLI, YAML and Python.

A component config is a ``@dataclass`` with a ``validate()`` method that raises ConfigError.
``from_dict`` refuses unknown keys (naming them and the valid ones), ``to_dict`` gives plain
JSON/YAML data, and saved artifacts embed it together with ``FORMAT_VERSION``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from rig2wave.errors import ConfigError, one_line, shorten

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
    unknown = sorted(set(data) - set(names), key=str)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {shorten(unknown, 200)}; valid keys are {sorted(names)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        tp = hints.get(name)
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, (dict, type(None))):
                raise ConfigError(f"{where}.{name} = {shorten(value)} must be a mapping of its keys "
                                  f"{sorted(f.name for f in dataclasses.fields(tp))}")
            value = from_dict(tp, value, f"{where}.{name}")
        elif _is_tuple_type(tp) and isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    cfg = cls(**kwargs)
    try:
        validate(cfg)
    except (TypeError, ValueError, AttributeError, KeyError, IndexError) as exc:  # a value of the wrong type
        raise ConfigError(f"{where}: a value has the wrong type or shape ({one_line(str(exc), 160)}); "
                          f"values given: {shorten(data, 200)}") from None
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
                raise ConfigError(f"{where}.{f.name} = {shorten(v)} is not a finite number")
    check = getattr(cfg, "validate", None)
    if callable(check):
        check()
    return cfg


#: Largest YAML input file read (configs, char_cfg.yaml and mappings are a few KB).
MAX_YAML_BYTES = 1 << 20


def read_yaml_file(path: str | Path, what: str = "config file", error: type[Exception] = ConfigError,
                   fix: str = "give a YAML file") -> Any:
    """The data of a small YAML input file, read safely: at most MAX_YAML_BYTES, UTF-8, safe_load
    with anchors/aliases refused (no alias bombs), nesting bounded; any failure is one ``error``
    line naming the file, the place and ``fix``. A missing file says so."""
    import yaml

    path = Path(path)
    if path.is_dir():
        raise error(f"{what} '{path}' is a folder; give the path of a YAML file")
    if not path.is_file():
        raise error(f"{what} '{path}' does not exist; check the path")
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise error(f"{what} '{path}' is {size / 1e6:.1f} MB, larger than the {MAX_YAML_BYTES >> 20} MB "
                        f"limit for YAML inputs; {fix}")
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{what} '{path}' cannot be read ({exc.strerror or exc}); {fix}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{what} '{path}' is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
                    f"{fix}") from None
    try:
        return yaml.load(text, Loader=_no_alias_loader())  # noqa: S506 - a SafeLoader subclass
    except _AliasRefused as exc:
        raise error(f"{what} '{path}' uses a YAML anchor/alias ('&'/'*') at {exc}; write the values out "
                    f"in full (aliases are refused in inputs)") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise error(f"{what} '{path}' cannot be read as YAML{where} ({one_line(exc.problem or exc.context or '', 200)}); "
                    f"{fix}") from None
    except yaml.YAMLError as exc:
        raise error(f"{what} '{path}' cannot be read as YAML ({one_line(str(exc), 200)}); {fix}") from None
    except RecursionError:
        raise error(f"{what} '{path}' nests too deeply; {fix}") from None


class _AliasRefused(Exception):
    pass


@functools.lru_cache(maxsize=1)
def _no_alias_loader():
    import yaml

    class NoAliasLoader(yaml.SafeLoader):
        """SafeLoader refusing anchors and aliases (``&a`` / ``*a``), so no input expands beyond its size."""

        def compose_node(self, parent, index):
            event = self.peek_event()
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
                m = event.start_mark
                raise _AliasRefused(f"line {m.line + 1}, column {m.column + 1}")
            return super().compose_node(parent, index)

    # AnimatedDrawings writes its bone pairs as !!python/tuple: read as lists (no other Python tag, no code)
    NoAliasLoader.add_constructor("tag:yaml.org,2002:python/tuple",
                                  lambda loader, node: list(loader.construct_sequence(node)))
    return NoAliasLoader


def read_yaml_mapping(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """The mapping in a YAML file (an empty file gives {}), or a ConfigError naming the file."""
    data = read_yaml_file(path, what) or {}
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
        raise ConfigError(f"{where}.{name} = {shorten(value)} is not a number") from None
    if not finite:
        raise ConfigError(f"{where}.{name} = {shorten(value)} is not a finite number")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        raise ConfigError(f"{where}.{name} = {shorten(value)} is outside {rng}")
