"""Regenerate the README's pictures from the bundled example (everything here is produced by rig2wave).

    python docs/figures/make_figures.py        # writes docs/figures/*.png and demo.gif
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from rig2wave.cli import main

HERE = Path(__file__).resolve().parent


def _save_png(arr: np.ndarray, name: str, width: int) -> None:
    im = Image.fromarray(arr)
    h = round(im.height * width / im.width)
    im.resize((width, h), Image.LANCZOS).save(HERE / name, optimize=True)


def main_() -> None:
    from rig2wave.assets import example_paths
    from rig2wave.build import load_character
    from rig2wave.drawing.preview import drawing_preview

    ex = example_paths()
    tmp = Path(tempfile.mkdtemp())
    try:
        anim = tmp / "anim"
        assert main(["demo", "--out", str(anim), "--motion", "dance", "--end", "60", "--quiet", "--no-glb",
                     "--format", "png"]) == 0
        character = load_character(anim / "character")
        _save_png(drawing_preview(character.drawing), "drawing_stage.png", 900)
        _save_png(np.asarray(Image.open(anim / "character" / "preview.png").convert("RGB")), "character.png", 900)
        _save_png(np.asarray(Image.open(anim / "preview.png").convert("RGB")), "guidance.png", 900)
        frames = [Image.open(p).convert("RGB").resize((256, 256), Image.LANCZOS)
                  for p in sorted((anim / "frames").glob("*.png"))[::2]]
        frames = [f.quantize(colors=64, method=Image.Quantize.FASTOCTREE) for f in frames]
        frames[0].save(HERE / "demo.gif", save_all=True, append_images=frames[1:], duration=66, loop=0, optimize=True)
        print("wrote", sorted(p.name for p in HERE.glob("*.png")) + ["demo.gif"], "from", ex["drawing"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main_()
