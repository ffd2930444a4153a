"""Generated AnimatedDrawings-style characters of several body plans (tests/drawing, tests/rig, tests/motion).

Each plan is a char_cfg skeleton (name, parent, pixel loc) in AnimatedDrawings' own naming; the drawing is
its joints' bones drawn as thick strokes plus a body and a head disc, so the silhouette and the joints agree.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

W, H = 256, 256

_TRUNK = [("root", None, (128, 150)), ("hip", "root", (128, 150)), ("torso", "hip", (128, 100)),
          ("neck", "torso", (128, 60))]
_LEGS = [("right_hip", "root", (112, 152)), ("right_knee", "right_hip", (108, 190)),
         ("right_foot", "right_knee", (106, 228)),
         ("left_hip", "root", (144, 152)), ("left_knee", "left_hip", (148, 190)), ("left_foot", "left_knee", (150, 228))]


def _arms(suffix: str, dy: int, spread: int) -> list:
    return [(f"right_shoulder{suffix}", "torso", (112, 100 + dy)),
            (f"right_elbow{suffix}", f"right_shoulder{suffix}", (84, 104 + dy + spread)),
            (f"right_hand{suffix}", f"right_elbow{suffix}", (60, 110 + dy + 2 * spread)),
            (f"left_shoulder{suffix}", "torso", (144, 100 + dy)),
            (f"left_elbow{suffix}", f"left_shoulder{suffix}", (172, 104 + dy + spread)),
            (f"left_hand{suffix}", f"left_elbow{suffix}", (196, 110 + dy + 2 * spread))]


PLANS: dict[str, list] = {
    # AD's char5 naming: three arms a side, numbered 1..3, no plain right_shoulder
    "six_arms": _TRUNK + _arms("1", 14, 8) + _arms("2", 0, 0) + _arms("3", -12, -8) + _LEGS,
    "no_arms": _TRUNK + _LEGS,
    "tail": _TRUNK + _arms("", 0, 10) + _LEGS + [("tail1", "root", (128, 160)), ("tail2", "tail1", (150, 185)),
                                                 ("tail3", "tail2", (185, 200))],
    "two_heads": _TRUNK + _arms("", 0, 10) + _LEGS + [("neck2", "torso", (170, 62))],
    # AD's char6 naming: a side-view animal facing image-right, legs *_f (front) and *_b (back)
    "quadruped": [("root", None, (70, 120)), ("hip", "root", (70, 120)), ("torso", "hip", (180, 112)),
                  ("neck", "torso", (205, 70)),
                  ("right_hip_b", "root", (62, 140)), ("right_knee_b", "right_hip_b", (60, 175)),
                  ("right_foot_b", "right_knee_b", (58, 210)),
                  ("left_hip_b", "root", (84, 140)), ("left_knee_b", "left_hip_b", (86, 175)),
                  ("left_foot_b", "left_knee_b", (88, 210)),
                  ("right_hip_f", "root", (168, 136)), ("right_knee_f", "right_hip_f", (166, 172)),
                  ("right_foot_f", "right_knee_f", (164, 210)),
                  ("left_hip_f", "root", (190, 136)), ("left_knee_f", "left_hip_f", (192, 172)),
                  ("left_foot_f", "left_knee_f", (194, 210))],
}


def drawing(plan: str) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 RGB drawing on white with dark outlines and (H, W) bool mask of ``plan``."""
    J = {n: p for n, _, p in PLANS[plan]}
    m = np.zeros((H, W), np.uint8)
    for n, parent, p in PLANS[plan]:
        if parent is not None and parent not in ("hip",) and n != "hip":
            width = 14 if n in ("torso", "neck") or parent == "root" and n != "tail1" else 9
            cv2.line(m, tuple(J[parent]), tuple(p), 255, width)
    if plan == "quadruped":
        cv2.ellipse(m, (125, 118), (68, 24), -4, 0, 360, 255, -1)
    else:
        cv2.ellipse(m, (128, 125), (20, 34), 0, 0, 360, 255, -1)
    cv2.circle(m, tuple(J["neck"]), 20 if plan != "quadruped" else 18, 255, -1)
    if "neck2" in J:
        cv2.circle(m, tuple(J["neck2"]), 16, 255, -1)
    mask = m > 0
    img = np.full((H, W, 3), 255, np.uint8)
    img[mask] = (200, 170, 120)
    edge = cv2.morphologyEx(m, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
    img[edge & mask] = (30, 30, 30)
    return img, mask


def char_cfg(plan: str) -> dict:
    """The plan's char_cfg.yaml contents."""
    return {"width": W, "height": H,
            "skeleton": [{"loc": list(p), "name": n, "parent": parent} for n, parent, p in PLANS[plan]]}


def write_character(plan: str, folder: Path) -> dict[str, Path]:
    """texture.png, mask.png and char_cfg.yaml of ``plan`` in ``folder``; returns their paths."""
    from rig2wave.io.files import write_image

    folder.mkdir(parents=True, exist_ok=True)
    img, mask = drawing(plan)
    paths = {"image": folder / "texture.png", "mask": folder / "mask.png", "joints": folder / "char_cfg.yaml"}
    write_image(paths["image"], img)
    write_image(paths["mask"], mask)
    paths["joints"].write_text(yaml.safe_dump(char_cfg(plan), sort_keys=False))
    return paths
