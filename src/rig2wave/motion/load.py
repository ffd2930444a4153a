"""Where a motion comes from: a built-in clip by name, a BVH file or an AnimatedDrawings motion config (the one entry the commands use)."""

from __future__ import annotations

from pathlib import Path

from rig2wave.errors import InputError
from rig2wave.motion.config import MotionConfig
from rig2wave.motion.library import BUILTIN, builtin_source
from rig2wave.motion.source import SourceMotion, source_from_ad_motion, source_from_bvh


def load_source(name_or_path: str | Path, cfg: MotionConfig | None = None) -> SourceMotion:
    """A built-in clip by name (see ``list_motions``), a ``.bvh`` file path or an AnimatedDrawings
    motion config (``.yaml``, :func:`rig2wave.motion.source.source_from_ad_motion`)."""
    s = str(name_or_path)
    if not s.strip():
        raise InputError(f"the motion is empty; give a built-in motion name ({', '.join(BUILTIN)}) or a .bvh file")
    if s in BUILTIN:
        return builtin_source(s)
    p = Path(s)
    if p.suffix.lower() in (".yaml", ".yml"):
        return source_from_ad_motion(p, cfg)
    if p.suffix.lower() == ".bvh" or p.exists():
        if p.is_dir():
            raise InputError(f"motion '{p}' is a folder; give a .bvh file (or a built-in motion name)")
        if not p.is_file():
            raise InputError(f"motion file '{p}' does not exist")
        return source_from_bvh(p, cfg)
    raise InputError(f"unknown motion '{s}': give a .bvh file or one of the built-in motions: "
                     f"{', '.join(BUILTIN)}")
