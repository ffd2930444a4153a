"""``rig2wave scene CONFIG.yaml --out DIR``: an AnimatedDrawings MVC scene config as one video.

The config's ``scene.ANIMATED_CHARACTERS`` (each a ``character_cfg`` -- a char_cfg.yaml next to its
texture.png and mask.png --, a ``motion_cfg`` and a ``retarget_cfg``) are built and animated one by one
(transparent frames, ``DIR/characters/<k>/``), then composited in list order over
``view.BACKGROUND_IMAGE`` (scaled to cover the frame) or ``view.CLEAR_COLOR`` (white when transparent),
at ``view.WINDOW_DIMENSIONS`` [width, height]. Each character keeps rig2wave's framing (its clip's box,
1.35 x its height) and is shifted sideways by its retarget config's ``char_starting_location`` x times
half the frame width (AnimatedDrawings' scene spans about [-1, 1]); farther characters (smaller z) are
drawn first. A character whose clip ends earlier holds its last frame. The video goes to
``DIR/video.<ext>``, ``ext`` from ``controller.OUTPUT_VIDEO_PATH`` (.gif or .mp4; default gif); paths in
the config are found next to it or under a folder above it, as AnimatedDrawings resolves them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rig2wave.errors import InputError

#: AnimatedDrawings' default window (view.WINDOW_DIMENSIONS)
DEFAULT_SIZE = (500, 500)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", metavar="CONFIG_YAML", help="an AnimatedDrawings MVC scene config")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder to write (video, characters/)")
    parser.add_argument("--size", default=None, metavar="WxH", help="override view.WINDOW_DIMENSIONS")
    parser.add_argument("--end", type=int, default=None, help="stop after this many output frames")
    parser.add_argument("--fps", type=float, default=None, help="output frame rate (default: the first motion's)")


def read_scene(path: Path) -> dict:
    """The scene config's characters (resolved paths, x/z placement), size, background and video ext."""
    from rig2wave.motion.ad_config import load_ad_yaml, read_retarget_config, resolve_path

    what = "AnimatedDrawings scene config"
    d = load_ad_yaml(path, what)
    scene, view, ctrl = (d.get(k) or {} for k in ("scene", "view", "controller"))
    if not all(isinstance(x, dict) for x in (scene, view, ctrl)):
        raise InputError(f"{what} '{path}': scene, view and controller must be mappings")
    chars = scene.get("ANIMATED_CHARACTERS")
    if not isinstance(chars, list) or not chars:
        raise InputError(f"{what} '{path}' has no scene.ANIMATED_CHARACTERS list; add entries with character_cfg, "
                         f"motion_cfg and retarget_cfg")
    out = []
    for k, c in enumerate(chars):
        if not isinstance(c, dict) or not all(isinstance(c.get(key), str) for key in
                                              ("character_cfg", "motion_cfg", "retarget_cfg")):
            raise InputError(f"{what} '{path}': ANIMATED_CHARACTERS[{k}] needs character_cfg, motion_cfg and "
                             f"retarget_cfg paths")
        cfg = {key: resolve_path(c[key], path, what) for key in ("character_cfg", "motion_cfg", "retarget_cfg")}
        folder = cfg["character_cfg"].parent
        for f in ("texture.png", "mask.png"):
            if not (folder / f).is_file():
                raise InputError(f"{what} '{path}': character {k} ({cfg['character_cfg']}) has no {f} beside it")
        rdata = load_ad_yaml(cfg["retarget_cfg"], "AnimatedDrawings retarget config")
        start = read_retarget_config(cfg["retarget_cfg"], rdata)  # validates the mapping too
        loc = rdata.get("char_starting_location") or [0.0, 0.0, 0.0]
        if not (isinstance(loc, (list, tuple)) and len(loc) == 3 and all(isinstance(v, (int, float)) for v in loc)):
            raise InputError(f"retarget config '{cfg['retarget_cfg']}': char_starting_location = {loc!r}; give [x, y, z]")
        out.append({**cfg, "texture": folder / "texture.png", "mask": folder / "mask.png", "x": float(loc[0]),
                    "z": float(loc[2]), "front_legs": start.front_legs})
    size = view.get("WINDOW_DIMENSIONS", list(DEFAULT_SIZE))
    if not (isinstance(size, (list, tuple)) and len(size) == 2 and all(isinstance(v, int) and 16 <= v <= 4096
                                                                        for v in size)):
        raise InputError(f"{what} '{path}': view.WINDOW_DIMENSIONS = {size!r}; give [width, height] in 16..4096")
    bg = view.get("BACKGROUND_IMAGE")
    background = resolve_path(bg, path, what) if isinstance(bg, str) else None
    clear = view.get("CLEAR_COLOR", [1.0, 1.0, 1.0, 0.0])
    video = str(ctrl.get("OUTPUT_VIDEO_PATH") or "video.gif")
    ext = Path(video).suffix.lower()
    if ext not in (".gif", ".mp4"):
        raise InputError(f"{what} '{path}': controller.OUTPUT_VIDEO_PATH '{video}' must end in .gif or .mp4")
    return {"characters": out, "size": (int(size[0]), int(size[1])), "background": background, "clear": clear,
            "ext": ext}


def backdrop(scene: dict) -> np.ndarray:
    """(H, W, 3) uint8: the background image scaled to cover the frame (centre crop), else CLEAR_COLOR."""
    W, H = scene["size"]
    if scene["background"] is not None:
        import cv2

        from rig2wave.io.files import read_image

        img = read_image(scene["background"], mode="RGB", what="background image")
        s = max(W / img.shape[1], H / img.shape[0])
        img = cv2.resize(img, (max(W, round(img.shape[1] * s)), max(H, round(img.shape[0] * s))),
                         interpolation=cv2.INTER_AREA)
        y0, x0 = (img.shape[0] - H) // 2, (img.shape[1] - W) // 2
        return np.ascontiguousarray(img[y0:y0 + H, x0:x0 + W, :3])
    c = scene["clear"]
    rgb = [1.0, 1.0, 1.0] if not isinstance(c, (list, tuple)) or len(c) < 3 or (len(c) > 3 and c[3] == 0) else c[:3]
    return np.broadcast_to(np.clip(np.asarray(rgb, np.float64) * 255 + 0.5, 0, 255).astype(np.uint8),
                           (H, W, 3)).copy()


def composite(base: np.ndarray, layers: list[tuple[np.ndarray, int]]) -> np.ndarray:
    """Alpha-composite RGBA layers (H, W, 4) uint8, each shifted right by dx px, over base (H, W, 3) uint8."""
    out = base.astype(np.float32)
    W = base.shape[1]
    for rgba, dx in layers:
        src = rgba[:, max(0, -dx): W - max(0, dx)].astype(np.float32)
        x0 = max(0, dx)
        a = src[..., 3:4] / 255.0
        region = out[:, x0: x0 + src.shape[1]]
        region[:] = region * (1.0 - a) + src[..., :3] * a
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def run(args: argparse.Namespace) -> int:
    from rig2wave import runtime
    from rig2wave.animate import AnimateConfig, animate
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig
    from rig2wave.io.files import atomic_dir, check_out_dir, check_writable_dir, read_image, write_run_json
    from rig2wave.io.video import write_video
    from rig2wave.motion import MotionConfig

    runtime.QUIET = args.quiet
    path = Path(args.config)
    scene = read_scene(path)
    if args.size:
        try:
            w, h = (int(v) for v in args.size.lower().split("x"))
        except ValueError:
            raise InputError(f"--size {args.size!r}; write it as WIDTHxHEIGHT, e.g. 500x500") from None
        scene["size"] = (w, h)
    W, H = scene["size"]
    out = Path(args.out)
    inputs = [path] + [c[k] for c in scene["characters"] for k in ("character_cfg", "motion_cfg", "retarget_cfg",
                                                                   "texture", "mask")]
    check_out_dir(out, protect=inputs)
    check_writable_dir(out.resolve().parent)
    timings = runtime.Timings()
    base = backdrop(scene)
    with atomic_dir(out, protect=inputs) as stage:
        folders, fps = [], args.fps
        for k, c in enumerate(scene["characters"]):
            with timings(f"character {k}"):
                ch = build_character(BuildConfig(drawing=DrawingConfig(
                    image=str(c["texture"]), mask=str(c["mask"]), joints=str(c["character_cfg"]))))
                mcfg = MotionConfig(mapping=str(c["retarget_cfg"]), end=args.end)
                cfg = AnimateConfig(size=f"{W}x{H}", fps=fps, motion=mcfg, formats=("png",), transparent=True,
                                    write_guidance=False, glb=False)
                folders.append(animate(ch, str(c["motion_cfg"]), cfg, stage / "characters" / f"{k}"))
                if fps is None:
                    import json

                    fps = float(json.loads((folders[-1] / "run.json").read_text())["fps"])
        order = sorted(range(len(folders)), key=lambda k: scene["characters"][k]["z"])  # far first
        frames = [sorted((f / "frames").glob("*.png")) for f in folders]
        n = max(len(f) for f in frames)

        def video():
            for i in range(n):
                layers = [(read_image(frames[k][min(i, len(frames[k]) - 1)], mode="RGBA"),
                           int(round(scene["characters"][k]["x"] * 0.5 * W))) for k in order]
                yield composite(base, layers)

        with timings("composite"):
            write_video(video(), stage / f"video{scene['ext']}", fps)
        write_run_json(stage, runtime.run_record(
            "scene", {"config": str(path), "size": [W, H], "fps": fps, "end": args.end}, timings, seed=args.seed,
            out=str(out), characters=[{k: str(v) for k, v in c.items()} for c in scene["characters"]]))
    print(f"scene written to {out}: {len(folders)} characters, {n} frames at {fps:g} fps ({timings.total():.1f} s)")
    return 0
