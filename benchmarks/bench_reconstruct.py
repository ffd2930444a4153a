"""Per-step times of rig2wave.reconstruct at 512 px (the bundled example, with hair layering,
and the shared AnimatedDrawings characters resized to 512 px on the long side).

    python benchmarks/bench_reconstruct.py [--repeat 3] [--resolution 96 128 160]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from rig2wave.domain import Drawing
from rig2wave.io.files import read_image, read_mask
from rig2wave.reconstruct import ReconstructConfig, reconstruct

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "animated_drawings" / "examples" / "characters"


def drawing(mask, image, **kw) -> Drawing:
    return Drawing(image=image, mask=mask, image_nc=image, contour_mask=np.zeros_like(mask), joints2d={}, **kw)


def to_512(mask, image):
    s = 512.0 / max(mask.shape)
    size = (round(mask.shape[1] * s), round(mask.shape[0] * s))
    m = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    return m, cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def cases():
    from rig2wave.assets import example_paths

    p = example_paths()
    rgba = read_image(p["drawing"], "RGBA")
    yield "example (hair)", drawing(rgba[..., 3] > 127, np.ascontiguousarray(rgba[..., :3]),
                                    hair_front=read_mask(p["hair_front"]), sdi_front=read_mask(p["sdi_front"]),
                                    sdi_back=read_mask(p["sdi_back"]))
    for name in ("char1", "char2", "char3"):
        d = SHARED / name
        if d.is_dir():
            yield name, drawing(*to_512(read_mask(d / "mask.png"), read_image(d / "texture.png", "RGB")))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--resolution", type=int, nargs="+", default=[96, 128, 160])
    args = ap.parse_args()
    print(f"{'case':16s} {'res':>4s} {'total s':>8s}  per step (median of {args.repeat}, s)   vertices")
    for name, d in cases():
        for res in args.resolution:
            cfg = ReconstructConfig(grid_resolution=res)
            runs = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                rec = reconstruct(d, cfg)
                runs.append((time.perf_counter() - t0, rec.meta["timings_s"]))
            total = float(np.median([r[0] for r in runs]))
            steps = {k: float(np.median([r[1][k] for r in runs])) for k in runs[0][1]}
            step_txt = "  ".join(f"{k} {v:.3f}" for k, v in steps.items())
            print(f"{name:16s} {res:4d} {total:8.3f}  {step_txt}   {rec.mesh.num_vertices}")


if __name__ == "__main__":
    main()
