"""Build time per stage for 512-px drawings (target: whole build < 5 s on a 2-core CPU).

    python benchmarks/bench_build.py [--repeat 3] [--no-save] [--shared ../shared/data/animated_drawings/examples]

Builds the bundled example (512 x 512, with hair and SDI masks) and, when present, the shared
AnimatedDrawings characters (about 500 x 600) with their masks and char_cfg.yaml; prints the median
seconds per stage over ``--repeat`` runs, the mesh size and the total against the 5 s target.
Last, the bone-heat solve of the example's body on its own (CPU seconds, one factorisation for all
bones): SuperLU's per-column solve (before) against ``rig.weights.lu_solve_many`` (now).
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
    bench_heat_solve(args.repeat)
    return 0


def bench_heat_solve(repeat: int) -> None:
    """CPU seconds of the bone-heat system of the example's body: factorise once, solve all bones."""
    import time

    import numpy as np
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    from rig2wave.assets import example_paths
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.config import from_dict
    from rig2wave.rig import weights as rw
    from rig2wave.rig.geometry import cotan_laplacian

    ex = example_paths()
    ch = build_character(from_dict(BuildConfig, {"drawing": {"image": str(ex["drawing"]),
                                                             "joints": str(ex["joints"])}}))
    seen = []
    solve = rw._heat_solve
    rw._heat_solve = lambda v, f, H, P: seen.append((v, f, H, P)) or solve(v, f, H, P)
    try:
        rw.compute_skin_weights(ch.mesh, ch.skeleton)
    finally:
        rw._heat_solve = solve
    v, f, H, P = max(seen, key=lambda s: len(s[0]) * s[3].any(axis=0).sum())
    K, mass = cotan_laplacian(v, f)
    A = (K + sp.diags(mass * H)).tocsc()
    cols = np.nonzero(P.any(axis=0))[0][:-1]
    R = (mass * H)[:, None] * P[:, cols]
    runs: dict[str, list[float]] = {"factorise": [], "superlu solve (before)": [], "lu_solve_many (now)": []}
    for _ in range(max(repeat, 9)):  # interleaved, median: the machine is shared
        t0 = time.process_time()
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        t1 = time.process_time()
        lu.solve(R)
        t2 = time.process_time()
        rw.lu_solve_many(lu, R)
        t3 = time.process_time()
        for k, dt in zip(runs, (t1 - t0, t2 - t1, t3 - t2)):
            runs[k].append(dt)
    med = {k: float(np.median(v)) for k, v in runs.items()}
    print(f"bone heat, body component ({len(v)} vertices, {len(cols) + 1} bones), median CPU s: " +
          ", ".join(f"{k} {s:.3f}" for k, s in med.items()) +
          f"; solve speed-up {med['superlu solve (before)'] / med['lu_solve_many (now)']:.1f}x")


if __name__ == "__main__":
    sys.exit(main())
