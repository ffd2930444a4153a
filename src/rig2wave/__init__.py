"""rig2wave: one hand-drawn character + one 3D motion -> a natural animation.

The Python API (stable; the CLI calls the same entry points)::

    import rig2wave
    character = rig2wave.build("drawing.png", joints="char_cfg.yaml")        # -> rig2wave.Character
    anim = rig2wave.animate(character, "wave", out="anim", size="256x256")  # -> rig2wave.Animation
    anim.frames[0], anim.frames.array(), anim.guidance["pose"][3], anim.mp4, anim.timings_s

``rig2wave.build`` and ``rig2wave.animate`` are the modules rig2wave/build.py and rig2wave/animate.py,
callable (rig2wave._entry). Everything here is imported lazily: ``import rig2wave`` stays instant.
The geometric half (drawing, reconstruct, rig, motion, render, dynamics) imports without torch; the
diffusion and training halves need the ``[diffusion]`` extra.
"""

import importlib

__version__ = "0.1.0"
FORMAT_VERSION = 1

#: public name -> (module, attribute or None for the module itself)
_LAZY = {
    "build": ("rig2wave.build", None),
    "animate": ("rig2wave.animate", None),
    "load_character": ("rig2wave.build", "load_character"),
    "save_character": ("rig2wave.build", "save_character"),
    "open_animation": ("rig2wave.animation", "Animation.open"),
    "Animation": ("rig2wave.animation", "Animation"),
    "Character": ("rig2wave.domain", "Character"),
    "BuildConfig": ("rig2wave.build", "BuildConfig"),
    "AnimateConfig": ("rig2wave.animate", "AnimateConfig"),
}

__all__ = ["__version__", "FORMAT_VERSION", *_LAZY]


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'rig2wave' has no attribute {name!r}")
    module, attr = _LAZY[name]
    obj = importlib.import_module(module)
    for part in (attr.split(".") if attr else ()):
        obj = getattr(obj, part)
    return obj


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
