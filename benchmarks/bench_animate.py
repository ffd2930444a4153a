"""Benchmark of ``animate`` (issue 3).

1. AnimatedDrawings-equivalent run: char1 of ../shared/data built from its drawing, every frame of
   fair1/dab.bvh retargeted onto it, rendered at 500x500 into an mp4 (no guidance, no GLB): setup
   (build + retarget) and render times, frames per second, end-to-end wall time, and the ratio to
   AnimatedDrawings (~6-9 frames/s after a 25-60 s setup on a 2-core machine).
   The full ``animate`` output (guidance sequences + frames + mp4 + gif) is timed too.
2. Guidance rendering (C, M, P, depth) of 32 frames at 768x512 as ``animate`` does it (GPU skinning,
   PNGs encoded while rendering; target < 2 s).
3. The CPU cost of one 500x500 frame by step (rasterizer by render-target count, contours, pose,
   guidance images, PNG encoding). The machine may be shared: compare CPU-seconds and ratios.

When the build or motion stage is not installed, a proxy is used instead (boxes subdivided to about
20k vertices, a 339-frame synthetic motion) and the printout says so.

    python benchmarks/bench_animate.py [--shared ../shared]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
AD_FPS = (6.0, 9.0)
AD_SETUP_S = (25.0, 60.0)


def _real_inputs(shared: Path):
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.config import from_dict
    from rig2wave.motion import load_source, retarget
    from rig2wave.motion.config import MotionConfig

    ex = shared / "data" / "animated_drawings" / "examples"
    c = ex / "characters" / "char1"
    t0 = time.perf_counter()
    cfg = from_dict(BuildConfig, {"drawing": {"image": str(c / "texture.png"), "mask": str(c / "mask.png"),
                                              "joints": str(c / "char_cfg.yaml")}})
    character = build_character(cfg)
    t1 = time.perf_counter()
    motion = retarget(load_source(str(ex / "bvh" / "fair1" / "dab.bvh")), character.skeleton, MotionConfig())
    t2 = time.perf_counter()
    return character, motion, {"build": t1 - t0, "retarget": t2 - t1}, "char1 + fair1/dab.bvh"


def _proxy_inputs():
    from scipy.spatial.transform import Rotation

    sys.path.insert(0, str(REPO / "tests" / "render"))
    from synthetic import boxes_character

    from rig2wave.domain import Mesh, rest_motion

    c = boxes_character(texture_px=256)
    v, f = c.mesh.vertices, c.mesh.faces
    attrs = np.concatenate([c.mesh.part[:, None], c.skin_joints[:, :1], c.sdi_weight[:, None]], 1).astype(float)
    while len(v) < 20000:
        v, f, attrs = _subdivide(v, f, attrs)
    c.mesh = Mesh(v, f, attrs[:, 0].round())
    c.skin_joints = np.zeros((len(v), 4), np.int32)
    c.skin_joints[:, 0] = attrs[:, 1].round()
    c.skin_weights = np.zeros((len(v), 4), np.float32)
    c.skin_weights[:, 0] = 1
    c.sdi_weight = attrs[:, 2].astype(np.float32)
    F = 339
    m = rest_motion(c.skeleton, F)
    t = np.linspace(0, 2 * np.pi, F)[:, None]
    m.rotations[:, 0] = Rotation.from_euler("y", 0.6 * np.sin(t)).as_matrix()
    for name in ("left_forearm", "right_forearm", "left_leg"):
        m.rotations[:, c.skeleton.index(name)] = Rotation.from_euler("z", 0.8 * np.sin(2 * t)).as_matrix()
    return c, m, {"build": 0.0, "retarget": 0.0}, f"PROXY boxes character ({len(v)} vertices), {F} frames"


def _subdivide(v, f, attrs):
    """Midpoint subdivision carrying per-vertex attributes (proxy only)."""
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(edges, axis=0, return_inverse=True)
    mid = len(v) + inv.reshape(3, -1).T
    v2 = np.concatenate([v, v[uniq].mean(1)])
    a2 = np.concatenate([attrs, attrs[uniq].max(1)])
    a, b, c = f.T
    ab, bc, ca = mid.T
    f2 = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1), np.stack([ca, bc, c], 1),
                         np.stack([ab, bc, ca], 1)])
    return v2.astype(np.float32), f2.astype(np.int32), a2


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(REPO.parent / "shared"))
    args = ap.parse_args()

    from rig2wave import runtime
    from rig2wave.animate import AnimateConfig, animate
    from rig2wave.runtime import Timings

    runtime.QUIET = True
    have_stages = all(importlib.util.find_spec(m) for m in ("rig2wave.build", "rig2wave.motion"))
    try:
        if not have_stages:
            raise ImportError("build/motion stage not installed")
        character, motion, setup, what = _real_inputs(Path(args.shared))
    except Exception as exc:  # noqa: BLE001 - the benchmark falls back to the proxy and says why
        print(f"note: real inputs unavailable ({type(exc).__name__}: {exc}); using the proxy")
        character, motion, setup, what = _proxy_inputs()
    F = motion.num_frames
    print(f"input: {what}; {character.mesh.num_vertices} vertices, {len(character.mesh.faces)} faces, {F} frames")
    print(f"setup: build {setup['build']:.2f} s, retarget {setup['retarget']:.2f} s")

    with tempfile.TemporaryDirectory() as tmp:
        # 1. AnimatedDrawings-equivalent: 500x500, every frame, mp4 only, no secondary dynamics (AD has none);
        #    once with our drawing-style contours (the default look) and once as a plain textured render (AD's)
        for contours in (False, True):
            t = Timings()
            cfg = AnimateConfig(size="500x500", formats=("mp4",), write_guidance=False, glb=False)
            cfg.dynamics.mode = "off"
            cfg.style.enabled = contours
            t0, c0 = time.perf_counter(), _cpu()
            animate(character, motion, cfg, Path(tmp) / f"ad{int(contours)}", timings=t)
            wall, cpu = time.perf_counter() - t0, _cpu() - c0
            fps = F / wall
            e2e = sum(setup.values()) + wall
            ad_e2e = [F / (s + F / r) for s, r in ((AD_SETUP_S[1], AD_FPS[0]), (AD_SETUP_S[0], AD_FPS[1]))]
            ours_e2e = F / e2e
            label = "with contours" if contours else "plain render"
            print(f"[AD-equivalent 500x500 mp4, {label}] animate {wall:.2f} s wall = {fps:.1f} frames/s; "
                  f"{cpu:.2f} CPU-s incl. ffmpeg = {F / cpu:.1f} frames per CPU-s "
                  f"(stages: {', '.join(f'{k} {v:.2f}' for k, v in t.seconds.items())})")
            print(f"  end to end incl. setup: {e2e:.2f} s = {ours_e2e:.1f} frames/s; AnimatedDrawings "
                  f"{ad_e2e[0]:.1f}-{ad_e2e[1]:.1f} frames/s end to end for {F} frames -> "
                  f"{ours_e2e / ad_e2e[1]:.1f}x-{ours_e2e / ad_e2e[0]:.1f}x (target >= 10x)")
        # full output
        t = Timings()
        t0, c0 = time.perf_counter(), _cpu()
        animate(character, motion, AnimateConfig(size="500x500"), Path(tmp) / "full", timings=t)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        print(f"[full animate 500x500, default dynamics: guidance + frames + mp4 + gif + glb] {wall:.2f} s wall = "
              f"{F / wall:.1f} frames/s; {cpu:.2f} CPU-s ({', '.join(f'{k} {v:.2f}' for k, v in t.seconds.items())})")

        # 2. guidance C, M, P, depth of 32 frames at 768x512
        bench_guidance(character, motion, Path(tmp) / "g")
    # 3. what one 500x500 frame costs, by step
    bench_frame_costs(character, motion)


def _cpu() -> float:
    """CPU seconds of this process (all threads) and its finished children (ffmpeg)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def bench_guidance(character, motion, out: Path, n: int = 32, size=(768, 512)) -> None:
    """Guidance C, M, P, depth of ``n`` frames as ``animate`` makes them (GPU skinning when the
    skeleton allows, PNGs encoded on the pool's threads while the next frame renders)."""
    from rig2wave.animate import AnimateConfig, clip_points, deform, gpu_skinning
    from rig2wave.domain import Motion, forward_kinematics, skinning_transforms
    from rig2wave.render.camera import Camera
    from rig2wave.io.png import PngPool
    from rig2wave.render.guidance import GUIDANCE_BUFFERS, GuidanceConfig, frame_guidance
    from rig2wave.render.openpose import draw_openpose, keypoints_from_world
    from rig2wave.render.raster import Rasterizer

    seqs = ("coarse", "mask", "pose", "depth")
    m = Motion(motion.rotations[:n], motion.root_positions[:n], motion.fps)
    W, H = size
    cfg = GuidanceConfig()
    acfg = AnimateConfig()
    acfg.dynamics.mode = "off"
    for s in seqs:
        (out / s).mkdir(parents=True)
    t0, c0 = time.perf_counter(), _cpu()
    gpu = gpu_skinning(character, acfg)
    if gpu:
        world = forward_kinematics(character.skeleton, m)
        S = skinning_transforms(character.skeleton, world)
        pts = clip_points(character, S, acfg)
    else:
        world, pts = deform(character, m, acfg)
    cam = Camera.fit(W, H, character.mesh.vertices, pts, num_frames=n)
    t1 = time.perf_counter()
    pool = PngPool()
    with Rasterizer(W, H, cull_back_faces=True) as r:
        r.set_character(character)
        t2, c2 = time.perf_counter(), _cpu()
        for f in range(n):
            b = (r.render_skinned(S[f], cam, f, "lbs", GUIDANCE_BUFFERS) if gpu
                 else r.render(pts[f], cam, f, GUIDANCE_BUFFERS))
            kp, d, valid = keypoints_from_world(character.skeleton.names, world[f, :, :3, 3], cam, f)
            g = frame_guidance(b, draw_openpose(kp, d, valid, (W, H)), cam.near, cam.far, cfg)
            for s in seqs:
                pool.submit(out / s / f"{f:04d}.png", g[s])
        t3 = time.perf_counter()
        pool.close()
    t4, c4 = time.perf_counter(), _cpu()
    print(f"[guidance C, M, P, depth: {n} frames at {W}x{H}, {'GPU' if gpu else 'CPU'} skinning] total "
          f"{t4 - t0:.2f} s wall, {c4 - c0:.2f} CPU-s (target < 2 s): skinning+camera {t1 - t0:.2f} s, "
          f"GL setup {t2 - t1:.2f} s, render+pose+PNG {t4 - t2:.2f} s wall / {c4 - c2:.2f} CPU-s "
          f"({n / (t4 - t2):.0f} frames/s; PNG tail after the last frame {t4 - t3:.2f} s)")


def bench_frame_costs(character, motion, n: int = 32, size: int = 500) -> None:
    """CPU milliseconds per frame of each per-frame step at size x size (GPU skinning on llvmpipe):
    the rasterizer by buffer set (1, 2 or 3 render targets), the contours (style.stylize), the pose
    image, the guidance images and their PNG encoding."""
    from rig2wave.animate import AnimateConfig, clip_points
    from rig2wave.domain import forward_kinematics, skinning_transforms
    from rig2wave.render.camera import Camera
    from rig2wave.render.guidance import GUIDANCE_BUFFERS, GuidanceConfig, frame_guidance
    from rig2wave.render.openpose import draw_openpose, keypoints_from_world
    from rig2wave.io.png import encode_png
    from rig2wave.render.raster import Rasterizer
    from rig2wave.style import STYLE_BUFFERS, StyleConfig, stylize

    world = forward_kinematics(character.skeleton, motion)[:n]
    S = skinning_transforms(character.skeleton, world)
    cam = Camera.fit(size, size, character.mesh.vertices, clip_points(character, S, AnimateConfig()), num_frames=n)
    px_per_m = cam.height / cam.view_height
    sets = {"colour only (1 target)": ("color", "alpha"), "guidance (2 targets)": GUIDANCE_BUFFERS,
            "guidance + style (3 targets)": tuple(dict.fromkeys(GUIDANCE_BUFFERS + STYLE_BUFFERS))}
    rows = []
    with Rasterizer(size, size, cull_back_faces=True) as r:
        r.set_character(character)
        for label, bufs in sets.items():
            r.render_skinned(S[0], cam, 0, "lbs", bufs)
            c0 = _cpu()
            frames = [r.render_skinned(S[f], cam, f, "lbs", bufs) for f in range(n)]
            rows.append((f"rasterize, {label}", _cpu() - c0))
    c0 = _cpu()
    for b in frames:
        stylize(b, character, StyleConfig(), px_per_m=px_per_m)
    rows.append(("contours (style.stylize)", _cpu() - c0))
    c0 = _cpu()
    poses = []
    for f in range(n):
        kp, d, valid = keypoints_from_world(character.skeleton.names, world[f, :, :3, 3], cam, f)
        poses.append(draw_openpose(kp, d, valid, (size, size)))
    rows.append(("pose image (OpenPose-18)", _cpu() - c0))
    c0 = _cpu()
    gs = [frame_guidance(b, p, cam.near, cam.far, GuidanceConfig()) for b, p in zip(frames, poses)]
    rows.append(("guidance images (M, C(1-M), depth, silhouette)", _cpu() - c0))
    c0 = _cpu()
    for g in gs:
        for img in g.values():
            encode_png(img)
    rows.append((f"PNG encoding of the {len(gs[0])} guidance images", _cpu() - c0))
    print(f"[per-frame CPU cost at {size}x{size}, mean of {n} frames]")
    for label, sec in rows:
        print(f"  {label:48s} {1000 * sec / n:6.1f} ms")


if __name__ == "__main__":
    main()
