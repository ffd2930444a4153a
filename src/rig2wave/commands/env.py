"""``rig2wave env``: versions of rig2wave and its dependencies, and which backends work."""

from __future__ import annotations

import argparse

from rig2wave.runtime import versions


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def backends() -> dict[str, str]:
    out = {}
    try:
        import moderngl

        ctx = moderngl.create_standalone_context(backend="egl")
        out["rasterizer"] = f"moderngl/EGL ({ctx.info.get('GL_RENDERER', '?')})"
        ctx.release()
    except Exception as exc:  # noqa: BLE001
        out["rasterizer"] = f"unavailable ({type(exc).__name__}: {exc})"
    try:
        import imageio_ffmpeg

        out["ffmpeg"] = imageio_ffmpeg.get_ffmpeg_exe()
    except Exception as exc:  # noqa: BLE001
        out["ffmpeg"] = f"unavailable ({exc})"
    try:
        import torch

        out["torch_devices"] = "cpu" + (", cuda" if torch.cuda.is_available() else "")
    except Exception:  # noqa: BLE001
        out["torch_devices"] = "torch not installed (pip install -e '.[diffusion]')"
    return out


def run(args: argparse.Namespace) -> int:
    for k, v in {**versions(), **backends()}.items():
        print(f"{k:16s} {v}")
    return 0
