"""Build time per stage for 512-px drawings (target: whole build < 5 s on a 2-core CPU).

    python benchmarks/bench_build.py [--repeat 3] [--no-save] [--shared ../shared/data/animated_drawings/examples]

Builds the bundled example (512 x 512, with hair and SDI masks) and, when present, the shared
AnimatedDrawings characters (about 500 x 600) with their masks and char_cfg.yaml; prints the median
seconds per stage over ``--repeat`` runs, the mesh size and the total against the 5 s target.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STAGES = ("drawing", "reconstruct", "skeleton", "weights", "save")
TARGET_S = 5.0


def cases(shared: Path) -> list[tuple[str, dict]]:
    from rig2wave.assets import example_paths

    ex = example_paths()
    out = [("example (512x512)", {"image": str(ex["drawing"]), "joints": str(ex["joints"]),
                                  "hair_front": str(ex["hair_front"]), "sdi_front": str(ex["sdi_front"]),
                                  "sdi_back": str(ex["sdi_back"])})]
    out.append(("example, auto joints", {"image": str(ex["drawing"]), "hair_front": str(ex["hair_front"])}))
    for name in ("char1", "char2", "char3"):
        d = shared / "characters" / name
        if d.is_dir():
            out.append((name, {"image": str(d / "texture.png"), "mask": str(d / "mask.png"),
                               "joints": str(d / "char_cfg.yaml")}))
    return out


def main(argv: list[str] | None = None) -> int:
    from rig2wave import runtime
    from rig2wave.build import BuildConfig, build_character, save_character
    from rig2wave.config import from_dict

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-save", action="store_true", help="skip writing the character folder")
    ap.add_argument("--shared", type=Path, default=REPO.parent / "shared" / "data" / "animated_drawings" / "examples")
    args = ap.parse_args(argv)
    runtime.QUIET = True
    rows = []
    for label, files in cases(args.shared):
        cfg = from_dict(BuildConfig, {"drawing": files})
        runs = []
        for _ in range(args.repeat):
            t = runtime.Timings()
            ch = build_character(cfg, t)
            if not args.no_save:
                with tempfile.TemporaryDirectory() as tmp, t("save"):
                    save_character(ch, Path(tmp) / "character")
            runs.append(t.seconds)
        med = {s: statistics.median(r.get(s, 0.0) for r in runs) for s in STAGES}
        rows.append((label, ch.drawing.size, ch.mesh.num_vertices, int((ch.mesh.part == 1).sum()), med))
    head = f"{'drawing':<22}{'size':>10}{'verts':>8}{'hair':>7}" + "".join(f"{s:>12}" for s in STAGES) + \
        f"{'total':>9}{'vs 5 s':>8}"
    print(head)
    print("-" * len(head))
    for label, (h, w), nv, nh, med in rows:
        total = sum(med.values())
        print(f"{label:<22}{f'{w}x{h}':>10}{nv:>8}{nh:>7}" + "".join(f"{med[s]:>12.3f}" for s in STAGES) +
              f"{total:>9.2f}{total / TARGET_S:>7.2f}x")
    print(f"(median of {args.repeat} runs, seconds; 'vs 5 s' is total / target, below 1.00x meets it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
