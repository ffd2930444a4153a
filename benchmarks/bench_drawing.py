"""Per-step wall time of the drawing stage on 512-px drawings (bundled example; shared char1..3 if present).

python benchmarks/bench_drawing.py [--repeat N]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from rig2wave.assets import example_paths
from rig2wave.drawing import DrawingConfig, prepare_drawing
from rig2wave.runtime import Timings

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "animated_drawings" / "examples" / "characters"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    p = example_paths()
    cases = {
        "example (alpha, char_cfg, masks)": DrawingConfig(image=str(p["drawing"]), joints=str(p["joints"]),
                                                          hair_front=str(p["hair_front"]),
                                                          sdi_front=str(p["sdi_front"]), sdi_back=str(p["sdi_back"])),
        "example (alpha, auto joints)": DrawingConfig(image=str(p["drawing"]), hair_front=str(p["hair_front"])),
    }
    for c in ("char1", "char2", "char3"):
        if (SHARED / c / "texture.png").is_file():
            cases[f"{c} (paper segmentation, auto joints)"] = DrawingConfig(image=str(SHARED / c / "texture.png"))
    prepare_drawing(next(iter(cases.values())))  # warm-up: imports, OpenCV/skimage initialisation
    for name, cfg in cases.items():
        runs = []
        for _ in range(args.repeat):
            t = Timings()
            t0 = time.perf_counter()
            d = prepare_drawing(cfg, t)
            t.seconds["total"] = time.perf_counter() - t0
            runs.append(t.seconds)
        med = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
        H, W = d.size
        steps = "  ".join(f"{k.removeprefix('drawing.')} {1000 * v:6.1f} ms" for k, v in med.items() if k != "total")
        print(f"{name:40s} {W}x{H}  {steps}  | total {1000 * med['total']:6.1f} ms")


if __name__ == "__main__":
    main()
