"""Peak memory of ``animate`` against clip length, with secondary dynamics on (issue 14 item 6).

Each clip length runs in a fresh process (ru_maxrss is a per-process high-water mark): the bundled
example character, the built-in "dance" clip looped to F frames, dynamics on, a small frame size so that
the frames themselves do not matter. With the displacement streamed in frame chunks
(rig2wave.dynamics.simulate.Offsets) the peak is flat in F; before, two (F, V, 3) float32 arrays
(plain and simulated vertices) were held, ~F x V x 24 bytes (V = 31k: 2.2 GB at 3,000 frames).

    python benchmarks/bench_memory.py [--frames 300,3000,10000] [--size 64x64] [--no-glb]

Prints one row per F: peak RSS (MiB), CPU seconds (user + sys) of the child.
Measured (2-core dev machine, shared), peak RSS at 300 / 3,000 / 10,000 frames:

* now (main at ba30880, with the cloth sheet of issue 11): 369 MiB at 300 and 472 at 10,000 frames; at the
  GLB-streaming commit 397 / 447 / 558 MiB at 300 / 3,000 / 10,000. What still grows is O(F x joints), about 16 KB a frame: the simulated and rigid
  chain joints (F, C, D+1, 3) float64 x 2 (C = 38 chains on the example: 104 MB at 10,000 frames), the world
  and skinning transforms (F, J, 4, 4) and the motion; no (F, V, ...) array is held any more.
* before issue 14's last steps: 398 / 540 / 1009 MiB: the animated GLB's keyframes assembled in memory
  (~570 joints: (F, J + B, 7) float32 several times over; now streamed into the file: 398 / 439 / 713), and
  rig2wave.render.camera.extreme_points keeping a view of every 64-frame chunk of clip points (now copies).
* before streaming the displacement: 589 / 4418 MiB at 300 / 3,000 (~14 GB at 10,000).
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

F, size, glb, out = int(sys.argv[1]), sys.argv[2], sys.argv[3] == "1", sys.argv[4]
p = example_paths()
ch = rig2wave.build(p["drawing"], joints=p["joints"], hair_front=p["hair_front"], sdi_front=p["sdi_front"],
                    sdi_back=p["sdi_back"])
cfg = AnimateConfig(size=size, formats=("mp4",), write_guidance=False, glb=glb)
cfg.dynamics.mode = "on"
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="300,3000,10000")
    ap.add_argument("--size", default="64x64")
    ap.add_argument("--no-glb", action="store_true", help="skip the animated GLB (its animation grows with F)")
    args = ap.parse_args()
    src = str(Path(__file__).resolve().parents[1] / "src")
    print(f"{'frames':>7} {'peak MiB':>9} {'after build':>12} {'CPU s':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for F in (int(f) for f in args.frames.split(",")):
            r = subprocess.run([sys.executable, "-c", CHILD, str(F), args.size, "0" if args.no_glb else "1",
                                str(Path(tmp) / f"a{F}")], capture_output=True, text=True,
                               env={"PYTHONPATH": src, "PATH": "/usr/bin:/bin", "HF_HUB_OFFLINE": "1"})
            if r.returncode:
                sys.exit(r.stderr)
            row = json.loads(r.stdout.strip().splitlines()[-1])
            print(f"{F:>7} {row['peak_mib']:>9.0f} {row['after_build_mib']:>12.0f} {row['cpu_s']:>8.1f}", flush=True)


if __name__ == "__main__":
    main()
