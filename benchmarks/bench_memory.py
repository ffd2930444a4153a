"""Peak memory of ``animate`` against clip length, with secondary dynamics on and off (issue 14 item 6).

Each run is a fresh process (ru_maxrss is a per-process high-water mark): the bundled example character,
the built-in "dance" clip looped to F frames, a small frame size (``--size``, 64x64) so that the frames
themselves do not matter (what is measured is what grows with F). Jobs:

* default: the default ``animate``, every output: png frames, mp4, gif, guidance sequences, the animated GLB
  with its spring bones;
* equivalent: the AnimatedDrawings-equivalent job of bench_animate.py: one mp4, no guidance, no GLB;
* mp4glb: one mp4 and the animated GLB (the job this benchmark measured before session 4).

"Flat" is taken as: the peak at the longest clip within 10 % of the shortest's, with dynamics on and off.

    python benchmarks/bench_memory.py [--frames 300,3000,10000] [--jobs default,equivalent]
                                      [--dynamics on,off] [--size 64x64] [--src DIR]

Prints one row per (job, dynamics, F): peak RSS (MiB), RSS after the build, CPU seconds (user + sys) of the
child, and the peak over the shortest clip's. ``--src``: measure another checkout's ``src`` (a before/after).
Measured (2-core dev machine, shared, load 6-9), peak RSS MiB at 300 / 3,000 / 10,000 frames:

* session 4 (main 7544b2a: chain joints spooled to unnamed temp files, drivers per frame window, world
  and skinning transforms per frame chunk), load 11-15: dynamics on, default 343 / 346 / 355 (+3.6 %),
  equivalent 326 / 333 / 339 (+4.0 %); dynamics off, default 279 / 284 / 290 (+3.9 %), equivalent 266 / 266 /
  273 (+2.9 %); mp4glb on 355 / 366 / 377 (+6.2 %, at d55eedd). What still grows is the motion (~0.9 KB a frame).
* main 17a352b, equivalent on 364 / 477 and off 262 / 301 at 300 / 10,000 (+31 %, +15 %);
  mp4glb dynamics on: 363 / 402 / 475 (+31 %): the chain joints (F, C, D+1, 3) float64 x 2
  (C = 38 chains on the example), the full-clip chain anchors, float64 skinning transforms, world and
  skinning transforms (F, J, 4, 4), a 4M-sample secondary-motion figure.
* before session 3's last steps: 398 / 540 / 1009 MiB (the GLB's keyframes in memory, a camera leak);
  before streaming the displacement: 589 / 4418 MiB at 300 / 3,000 (~14 GB at 10,000).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
import numpy as np
import rig2wave
from rig2wave.animate import AnimateConfig, load_motion
from rig2wave.assets import example_paths
from rig2wave.domain import Motion

F, size, job, dynamics, out = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5]
p = example_paths()
ch = rig2wave.build(p["drawing"], joints=p["joints"], hair_front=p["hair_front"], sdi_front=p["sdi_front"],
                    sdi_back=p["sdi_back"])
cfg = {"default": AnimateConfig(size=size),
       "equivalent": AnimateConfig(size=size, formats=("mp4",), write_guidance=False, glb=False),
       "mp4glb": AnimateConfig(size=size, formats=("mp4",), write_guidance=False)}[job]
cfg.dynamics.mode = dynamics
base = load_motion("dance", ch, cfg)
reps = -(-F // base.num_frames)
m = Motion(np.concatenate([base.rotations] * reps)[:F], np.concatenate([base.root_positions] * reps)[:F],
           base.fps, dict(base.meta, source=f"dance looped to {F} frames"))
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
anim = rig2wave.animate(ch, m, out=out, config=cfg)
r = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"frames": F, "peak_mib": r.ru_maxrss / 1024, "after_build_mib": before / 1024,
                  "cpu_s": r.ru_utime + r.ru_stime, "timings_s": anim.timings_s}))
"""


JOBS = ("default", "equivalent", "mp4glb")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="300,3000,10000")
    ap.add_argument("--jobs", default="default,equivalent", help=f"comma-separated, of {', '.join(JOBS)}")
    ap.add_argument("--dynamics", default="on,off", help="comma-separated dynamics modes")
    ap.add_argument("--size", default="64x64")
    ap.add_argument("--src", default=str(Path(__file__).resolve().parents[1] / "src"),
                    help="the rig2wave sources to measure (default: this checkout's)")
    args = ap.parse_args()
    jobs = [j for j in args.jobs.split(",") if j]
    if any(j not in JOBS for j in jobs):
        sys.exit(f"bench_memory: error: --jobs {args.jobs!r}; choose from {', '.join(JOBS)}")
    frames = [int(f) for f in args.frames.split(",")]
    print(f"{'job':>10} {'dynamics':>8} {'frames':>7} {'peak MiB':>9} {'after build':>12} {'CPU s':>8} "
          f"{'vs first':>9}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for job in jobs:
            for dyn in (d for d in args.dynamics.split(",") if d):
                first = None
                for F in frames:
                    r = subprocess.run([sys.executable, "-c", CHILD, str(F), args.size, job, dyn,
                                        str(Path(tmp) / f"{job}_{dyn}_{F}")], capture_output=True, text=True,
                                       env={"PYTHONPATH": args.src, "PATH": "/usr/bin:/bin", "HF_HUB_OFFLINE": "1"})
                    if r.returncode:
                        sys.exit(r.stderr)
                    row = json.loads(r.stdout.strip().splitlines()[-1])
                    first = first or row["peak_mib"]
                    print(f"{job:>10} {dyn:>8} {F:>7} {row['peak_mib']:>9.0f} {row['after_build_mib']:>12.0f} "
                          f"{row['cpu_s']:>8.1f} {100 * (row['peak_mib'] / first - 1):>+8.1f}%", flush=True)


if __name__ == "__main__":
    main()
