"""Bundled example character, drawn procedurally by :mod:`rig2wave.assets.make_example`."""

from __future__ import annotations

from pathlib import Path

EXAMPLE_DIR = Path(__file__).resolve().parent / "example"

_FILES = {
    "drawing": "drawing.png",
    "hair_front": "hair_front.png",
    "sdi_front": "sdi_front.png",
    "sdi_back": "sdi_back.png",
    "joints": "char_cfg.yaml",
}


def example_paths() -> dict[str, Path]:
    """Paths of the bundled example: keys drawing (RGBA PNG), hair_front, sdi_front, sdi_back
    (mask PNGs, 255 = selected) and joints (AnimatedDrawings char_cfg.yaml)."""
    paths = {key: EXAMPLE_DIR / name for key, name in _FILES.items()}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        from rig2wave.errors import InputError

        raise InputError(f"bundled example files are missing ({', '.join(missing)}); regenerate them with "
                         f"'python -m rig2wave.assets.make_example' or reinstall rig2wave")
    return paths
