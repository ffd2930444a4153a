"""Benchmark of ``animate`` against AnimatedDrawings (issue 12), as whole processes.

Input: char1 of ../shared/data (built from its drawing in every run: the build is part of the job) and a
779-frame clip at 30 fps, the length of AnimatedDrawings' zombie.bvh (which is not in ../shared/data):
fair1/dab.bvh (339 frames) played forwards, backwards, forwards and cut at 779 frames, written at
benchmark time (continuous at the joins, deterministic).

Jobs, each one ``rig2wave animate`` process, timed by CPU seconds (user + sys of the process, its threads
and its children, ffmpeg included: wall time is noisy on the shared machine) and wall:

* equivalent: the AnimatedDrawings-equivalent job, the drawing-style frames (drawn lines on), dynamics
  auto, one mp4, 500x500, no guidance, no GLB. Goal <= 20 CPU-s.
* nodynamics: the equivalent job with ``--dynamics off`` (what the frames, lines and encoding cost alone).
* default: the full default ``animate`` (guidance, png + mp4 + gif, GLB, lines, dynamics auto), 500x500.
  Goal <= 70 CPU-s.
* scaling: the equivalent job on the first 195 frames at 500x500 and 1024x1024; per-frame cost = the CPU
  of the per-frame stages (motion, skinning/dynamics, render) / frames. Goal: 1024 <= 1.5x 500, and the
  per-frame cost of 195 frames within 10 % of 779 frames' (flat in clip length). Also the marginal per-frame
  cost, (whole-process CPU at 195 frames - at 65) / 130, at each size, with dynamics auto and off (the
  fixed costs, the build included, cancel out), and (with the equivalent job) the marginal cost of frames
  195-779 beside that of frames 65-195 (flat in clip length without the fixed costs).

Per stage (the CLI's own Timings: drawing ... weights = the build, motion, skinning = skinning + dynamics,
character, render = rasterize + lines + encoding, glb) the wall and CPU seconds are printed.
The AnimatedDrawings figures are those measured side by side on this machine kind in issue 12.

    python benchmarks/bench_animate.py [--shared ../shared] [--jobs equivalent,nodynamics,default,scaling]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: issue 12: char1 + zombie.bvh (779 frames), 500x500 mp4, 2 cores, median of three interleaved runs
AD_REFERENCE = {"wall_s": 116.9, "cpu_s": 204.0, "frames_per_s": 6.7, "fixed_cpu_s": 25.0, "cpu_per_frame_s": 0.14,
                "scaling_1024_over_500": 1.39}
CLIP_FRAMES = 779
SHORT_FRAMES = 195
#: The shorter clip of the marginal per-frame cost (SHORT_FRAMES - MARGINAL_FRAMES apart).
MARGINAL_FRAMES = 65
GOALS = {"equivalent": 20.0, "nodynamics": 20.0, "default": 70.0}
PER_FRAME_STAGES = ("motion", "skinning", "render")


def write_clip(src: Path, dst: Path, frames: int = CLIP_FRAMES) -> Path:
    """dst: the BVH ``src`` played forwards, backwards, forwards ... cut at ``frames`` frames."""
    lines = src.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if line.strip().lower().startswith("frames:"))
    rows = [line for line in lines[i + 2:] if line.strip()]
    seq: list[str] = []
    while len(seq) < frames:
        seq += rows if (len(seq) // len(rows)) % 2 == 0 else rows[::-1]
    dst.write_text("\n".join(lines[:i] + [f"Frames: {frames}", lines[i + 1]] + seq[:frames]) + "\n")
    return dst


def _child(argv: list[str]) -> None:
    """Run ``rig2wave`` in this process with CPU-timed stages; print them as one JSON line."""
    from rig2wave.cli import thread_defaults

    os.environ.update(thread_defaults(argv[0]))  # as the CLI does, before runtime loads numpy
    import rig2wave.runtime as rt

    cpu_of: dict[str, float] = {}
    made: list = []

    class CpuTimings(rt.Timings):
        def __init__(self) -> None:
            super().__init__()
            made.append(self)

        @contextlib.contextmanager
        def __call__(self, name: str):
            c0 = _cpu()
            with super().__call__(name):
                try:
                    yield
                finally:
                    cpu_of[name] = cpu_of.get(name, 0.0) + _cpu() - c0

    rt.Timings = CpuTimings
    from rig2wave.cli import main

    rc = main(argv)
    wall = made[0].seconds if made else {}
    print("BENCH " + json.dumps({"rc": rc, "wall": wall, "cpu": cpu_of}))


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run_job(args: list[str]) -> dict:
    """One whole ``rig2wave animate`` process: its CPU (user + sys incl. children), wall, and stages."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, __file__, "--child", "animate", *args, "--quiet"], capture_output=True,
                       text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    line = next((ln for ln in p.stdout.splitlines() if ln.startswith("BENCH ")), None)
    if p.returncode != 0 or line is None:
        raise SystemExit(f"bench: the job failed (exit {p.returncode}):\n{p.stderr[-2000:]}")
    out = json.loads(line[6:])
    out["cpu_s"] = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    out["wall_s"] = wall
    return out


def _stages(res: dict) -> str:
    return ", ".join(f"{k} {res['cpu'].get(k, 0):.2f}/{v:.2f}" for k, v in res["wall"].items())


def per_frame_cpu(res: dict, frames: int) -> float:
    return sum(res["cpu"].get(k, 0.0) for k in PER_FRAME_STAGES) / frames


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(REPO.parent / "shared"))
    ap.add_argument("--jobs", default="equivalent,nodynamics,default,scaling")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    a = ap.parse_args()
    ex = Path(a.shared) / "data" / "animated_drawings" / "examples"
    c = ex / "characters" / "char1"
    if not c.is_dir():
        raise SystemExit(f"bench: {c} not found; give --shared (the folder holding data/animated_drawings)")
    jobs = [j.strip() for j in a.jobs.split(",") if j.strip()]
    ref = AD_REFERENCE
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}; {time.strftime('%Y-%m-%d', time.gmtime())}")
    from rig2wave.cli import THREAD_DEFAULTS, thread_defaults

    threads = {**THREAD_DEFAULTS, **{k: os.environ[k] for k in THREAD_DEFAULTS if k in os.environ}}
    print("threads: " + ", ".join(f"{k}={v}" for k, v in threads.items())
          + ("" if not set(THREAD_DEFAULTS) - set(thread_defaults("animate")) else " (exported)"))
    print(f"input: char1 (built in every job) + {CLIP_FRAMES}-frame clip (dab.bvh forwards/backwards, 30 fps)")
    print(f"AnimatedDrawings (issue 12, same machine kind, quiet): {ref['wall_s']} s wall, {ref['cpu_s']} CPU-s, "
          f"{ref['frames_per_s']} frames/s; about {ref['fixed_cpu_s']} CPU-s fixed + {ref['cpu_per_frame_s']} per frame; "
          f"1024/500 per-frame cost {ref['scaling_1024_over_500']}x")
    print("stages: CPU-s/wall-s")
    figures: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        clip = write_clip(ex / "bvh" / "fair1" / "dab.bvh", Path(tmp) / "clip779.bvh")
        base = [str(c / "texture.png"), "--mask", str(c / "mask.png"), "--joints", str(c / "char_cfg.yaml"),
                "--motion", str(clip)]
        equiv = ["--format", "mp4", "--no-guidance", "--no-glb"]
        n = 0

        def job(name: str, extra: list[str], frames: int) -> dict:
            nonlocal n
            n += 1
            res = run_job(base + extra + ["--out", str(Path(tmp) / f"out{n}")])
            res["frames"] = frames
            figures[name] = res
            return res

        extra = {"equivalent": equiv, "nodynamics": equiv + ["--dynamics", "off"], "default": []}
        for name in ("equivalent", "nodynamics", "default"):
            if name in jobs:
                res = job(name, ["--size", "500x500"] + extra[name], CLIP_FRAMES)
                print(f"[{name} 500x500, {CLIP_FRAMES} frames] {res['cpu_s']:.1f} CPU-s whole process "
                      f"(goal <= {GOALS[name]:.0f}; AnimatedDrawings {ref['cpu_s']:.0f}: "
                      f"{ref['cpu_s'] / res['cpu_s']:.1f}x less), {res['wall_s']:.1f} s wall "
                      f"({CLIP_FRAMES / res['wall_s']:.1f} frames/s); per-frame "
                      f"{1000 * per_frame_cpu(res, CLIP_FRAMES):.1f} CPU-ms")
                print(f"  stages: {_stages(res)}")
        if "scaling" in jobs:
            short = ["--end", str(SHORT_FRAMES)] + equiv
            pf = {}
            for size in ("500x500", "1024x1024"):
                res = job(f"equivalent_{size}_{SHORT_FRAMES}", ["--size", size] + short, SHORT_FRAMES)
                pf[size] = per_frame_cpu(res, SHORT_FRAMES)
                print(f"[equivalent {size}, {SHORT_FRAMES} frames] {res['cpu_s']:.1f} CPU-s, per-frame "
                      f"{1000 * pf[size]:.1f} CPU-ms; stages: {_stages(res)}")
            print(f"  1024/500 per-frame cost: {pf['1024x1024'] / pf['500x500']:.2f}x (goal <= 1.5; "
                  f"AnimatedDrawings {ref['scaling_1024_over_500']}x)")
            marginal: dict = {}
            for dyn in ("auto", "off"):
                for size in ("500x500", "1024x1024"):
                    cpu = {}
                    for frames in (MARGINAL_FRAMES, SHORT_FRAMES):
                        key = f"equivalent_{size}_{frames}" + ("" if dyn == "auto" else "_nodynamics")
                        res = figures.get(key) or job(key, ["--size", size, "--end", str(frames), "--dynamics", dyn]
                                                      + equiv, frames)
                        cpu[frames] = res["cpu_s"]
                    marginal[(dyn, size)] = (cpu[SHORT_FRAMES] - cpu[MARGINAL_FRAMES]) / (SHORT_FRAMES - MARGINAL_FRAMES)
                m5, m10 = marginal[(dyn, "500x500")], marginal[(dyn, "1024x1024")]
                print(f"  marginal per-frame cost, dynamics {dyn} (whole process, {SHORT_FRAMES} - {MARGINAL_FRAMES} "
                      f"frames): 500x500 {1000 * m5:.1f}, 1024x1024 {1000 * m10:.1f} CPU-ms: {m10 / m5:.2f}x")
            figures["marginal_per_frame_cpu_s"] = {f"{d}_{s}": v for (d, s), v in marginal.items()}
            if "equivalent" in figures:
                long = per_frame_cpu(figures["equivalent"], CLIP_FRAMES)
                print(f"  per-frame cost {SHORT_FRAMES} vs {CLIP_FRAMES} frames at 500x500: {1000 * pf['500x500']:.1f} "
                      f"vs {1000 * long:.1f} CPU-ms ({pf['500x500'] / long:.2f}x; flat = 1; includes the render "
                      f"stage's set-up, spread over fewer frames in the short clip)")
                tail = (figures["equivalent"]["cpu_s"] - figures[f"equivalent_500x500_{SHORT_FRAMES}"]["cpu_s"]) / (
                    CLIP_FRAMES - SHORT_FRAMES)
                head = marginal[("auto", "500x500")]
                figures["marginal_per_frame_cpu_s"][f"auto_500x500_{SHORT_FRAMES}_{CLIP_FRAMES}"] = tail
                print(f"  marginal per-frame cost vs clip length (whole process, fixed costs cancel), 500x500: frames "
                      f"{MARGINAL_FRAMES}-{SHORT_FRAMES} {1000 * head:.1f}, {SHORT_FRAMES}-{CLIP_FRAMES} {1000 * tail:.1f} "
                      f"CPU-ms ({tail / head:.2f}x; flat = 1)")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    if a.json:
        Path(a.json).write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        _child(sys.argv[2:])
    else:
        main()
