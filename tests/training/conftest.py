"""A tiny hand-made dataset folder in the layout of rig2wave.training.manifest (no build/animate needed)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from rig2wave.io.files import write_image
from rig2wave.training.manifest import MANIFEST, checksums


def _disc_clip(root: Path, name: str, colour, n_frames: int, size: int, phase: float) -> dict:
    clip = root / "clips" / name
    for sub in ("frames", "guidance/coarse", "guidance/pose", "guidance/mask", "guidance/silhouette", "guidance/ref"):
        (clip / sub).mkdir(parents=True, exist_ok=True)
    for f in range(n_frames):
        cx = int(size / 2 + size / 5 * np.sin(phase + f / 2))
        sil = np.zeros((size, size), np.uint8)
        cv2.circle(sil, (cx, size // 2), size // 5, 255, -1)
        gt = np.full((size, size, 3), 255, np.uint8)
        gt[sil > 0] = colour
        cv2.circle(gt, (cx, size // 2), size // 5, (0, 0, 0), 2)  # the "drawn" contour
        coarse = np.full((size, size, 3), 255, np.uint8)
        coarse[sil > 0] = colour
        pose = np.zeros((size, size, 3), np.uint8)
        cv2.circle(pose, (cx, size // 2), 3, (255, 0, 0), -1)
        sdi = np.zeros_like(sil)
        sdi[size // 2:][sil[size // 2:] > 0] = 255
        n = f"{f:04d}.png"
        write_image(clip / "frames" / n, gt)
        write_image(clip / "guidance/coarse" / n, coarse)
        write_image(clip / "guidance/pose" / n, pose)
        write_image(clip / "guidance/mask" / n, sdi)
        write_image(clip / "guidance/silhouette" / n, sil)
        if f == 0:
            write_image(clip / "guidance/ref/image.png", gt)
            write_image(clip / "guidance/ref/image_nc.png", coarse)
            write_image(clip / "guidance/ref/pose.png", pose)
    meta = {"format_version": 1, "fps": 8.0, "size": [size, size], "num_frames": n_frames,
            "background": [255, 255, 255]}
    (clip / "guidance" / "meta.json").write_text(json.dumps(meta))
    return {"clip": name, "path": f"clips/{name}", "num_frames": n_frames, "fps": 8, "size": [size, size],
            "files": checksums(root, [f"clips/{name}"])}


def make_dataset(root: Path, size: int = 64, n_frames: int = 6) -> Path:
    colours = {"red": (220, 40, 40), "green": (40, 200, 60), "blue": (40, 60, 220)}
    lines = []
    for i, (char, col) in enumerate(colours.items()):
        rec = _disc_clip(root, f"{char}__wobble", col, n_frames, size, phase=i)
        rec.update(character=char, motion="wobble", split="eval" if char == "blue" else "train", format_version=1)
        lines.append(json.dumps(rec))
    (root / MANIFEST).write_text("\n".join(lines) + "\n")
    return root


@pytest.fixture
def tiny_dataset(tmp_path) -> Path:
    return make_dataset(tmp_path / "ds")
