"""Draw the bundled example character procedurally (deterministic; numpy + OpenCV + PIL only).

``python -m rig2wave.assets.make_example [OUT_DIR]`` writes into ``src/rig2wave/assets/example/``:

* ``drawing.png``  (512, 512, 4) RGBA: a frontal A-pose girl, kid-drawing style, dark ~3 px outlines
  and flat fills on white, alpha = silhouette;
* ``hair_front.png``  S_front_hair, the hair as seen in front (255 = hair);
* ``sdi_front.png`` / ``sdi_back.png``  SDI masks M (255 = regenerate): hair ends and lower skirt,
  seen from the front / from the back (same pixel grid, not mirrored);
* ``char_cfg.yaml``  the joints we drew, in AnimatedDrawings' exact format.

The drawing is painted part by part, back to front: each part is filled with its colour, then its
boundary band (``LINE_WIDTH_PX`` wide, inside the part) is painted in ``LINE_COLOR``. Later parts
cover earlier parts' lines, as in a real drawing. ``render_example(outlines=False)`` gives the
fill-only rendering, the ground truth of the contour-free image I_nc; ``line_mask`` the true
contour pixels.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

SIZE = 512
LINE_WIDTH_PX = 3.0
LINE_COLOR = (38, 30, 48)
COLORS = {
    "hair": (122, 72, 44),
    "skin": (250, 214, 182),
    "dress": (214, 64, 98),
    "sleeve": (214, 64, 98),
    "shoe": (58, 84, 160),
    "eye": (38, 30, 48),
    "mouth": (196, 60, 72),
    "cheek": (246, 168, 164),
}

# Joints as drawn, AnimatedDrawings names, pixel (x, y). The character's right is image-left.
CX = 256
JOINTS = {
    "root": (CX, 342),
    "hip": (CX, 342),
    "torso": (CX, 240),
    "neck": (CX, 108),  # AnimatedDrawings annotators put "neck" at the head's centre
    "right_shoulder": (CX - 54, 200),
    "right_elbow": (CX - 104, 261),
    "right_hand": (CX - 150, 318),
    "left_shoulder": (CX + 54, 200),
    "left_elbow": (CX + 104, 261),
    "left_hand": (CX + 150, 318),
    "right_hip": (CX - 27, 344),
    "right_knee": (CX - 43, 402),
    "right_foot": (CX - 59, 457),
    "left_hip": (CX + 27, 344),
    "left_knee": (CX + 43, 402),
    "left_foot": (CX + 59, 457),
}
AD_PARENTS = {
    "root": None, "hip": "root", "torso": "hip", "neck": "torso",
    "right_shoulder": "torso", "right_elbow": "right_shoulder", "right_hand": "right_elbow",
    "left_shoulder": "torso", "left_elbow": "left_shoulder", "left_hand": "left_elbow",
    "right_hip": "root", "right_knee": "right_hip", "right_foot": "right_knee",
    "left_hip": "root", "left_knee": "left_hip", "left_foot": "left_knee",
}

#: Hair below this row is "hair ends" (dynamic); skirt below SKIRT_SDI_Y is the "lower skirt".
HAIR_SDI_Y = 232
SKIRT_SDI_Y = 330


def _wobble(pts: np.ndarray, amp: float, phase: float) -> np.ndarray:
    """Hand-drawn wobble: move closed-polygon points (N, 2) along their normals by a smooth,
    deterministic offset of at most ``amp`` px."""
    n = len(pts)
    s = np.arange(n) / n * 2 * np.pi
    off = amp * (0.6 * np.sin(3 * s + phase) + 0.4 * np.sin(7 * s + 2.1 * phase))
    tang = np.roll(pts, -1, axis=0) - np.roll(pts, 1, axis=0)
    nrm = np.stack([tang[:, 1], -tang[:, 0]], axis=1)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-9)
    return pts + off[:, None] * nrm


def _poly(pts, amp: float = 0.0, phase: float = 0.0, step: float = 4.0) -> np.ndarray:
    """(H, W) bool mask of a closed polygon, densified to ``step`` px then wobbled."""
    pts = np.asarray(pts, np.float64)
    dense = []
    for a, b in zip(pts, np.roll(pts, -1, axis=0)):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        t = np.arange(k)[:, None] / k
        dense.append(a + t * (b - a))
    d = np.concatenate(dense)
    if amp:
        d = _wobble(d, amp, phase)
    m = np.zeros((SIZE, SIZE), np.uint8)
    cv2.fillPoly(m, [np.round(d * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    return m.astype(bool)


def _ellipse(c, ax, amp: float = 0.0, phase: float = 0.0, a0: float = 0.0, a1: float = 360.0) -> np.ndarray:
    t = np.deg2rad(np.linspace(a0, a1, 180, endpoint=False))
    pts = np.stack([c[0] + ax[0] * np.cos(t), c[1] + ax[1] * np.sin(t)], axis=1)
    return _poly(pts, amp, phase)


def _limb(points, width: float, amp: float = 0.0, phase: float = 0.0) -> np.ndarray:
    """A thick polyline with round ends (a limb) as a mask."""
    m = np.zeros((SIZE, SIZE), np.uint8)
    p = np.round(np.asarray(points, np.float64) * 16).astype(np.int32)
    cv2.polylines(m, [p], False, 1, thickness=int(round(width)), lineType=cv2.LINE_8, shift=4)
    for q in p:
        cv2.circle(m, tuple(int(v) for v in q), int(round(width / 2 * 16)), 1, -1, cv2.LINE_8, shift=4)
    if amp:  # re-trace the outline with a wobble
        cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        return _poly(cs[0][:, 0, :].astype(np.float64), amp, phase, step=1e9)
    return m.astype(bool)


def _mirror(m: np.ndarray) -> np.ndarray:
    """Mirror a mask about the vertical line x = CX (x -> 2 CX - x; CX = SIZE / 2)."""
    out = np.zeros_like(m)
    out[:, 1:] = m[:, :0:-1]
    return out


def _parts() -> list[tuple[str, np.ndarray, str]]:
    """(name, mask, colour key) of every part, back to front."""
    J = {k: np.array(v, np.float64) for k, v in JOINTS.items()}
    hair_back = _ellipse((CX, 100), (80, 78), 1.5, 0.3) | _poly(
        [(CX - 76, 100), (CX + 76, 100), (CX + 84, 252), (CX + 70, 292), (CX + 50, 276), (CX + 30, 296),
         (CX, 282), (CX - 30, 296), (CX - 50, 276), (CX - 70, 292), (CX - 84, 252)], 1.5, 1.1)
    leg_r = _limb([J["right_hip"] + (0, -12), J["right_knee"], J["right_foot"]], 26, 1.0, 0.7)
    shoe_r = _ellipse((J["right_foot"][0] - 8, 468), (27, 15), 1.0, 2.0)
    neck = _poly([(CX - 16, 150), (CX + 16, 150), (CX + 16, 198), (CX - 16, 198)], 0.8, 0.2)
    torso = _poly([(CX - 40, 186), (CX + 40, 186), (CX + 58, 196), (CX + 50, 296), (CX - 50, 296),
                   (CX - 58, 196)], 1.2, 0.9)
    hem = [(CX + 118 - 236 * k / 8, 384 + (7 if k % 2 else -3)) for k in range(9)]
    skirt = _poly([(CX - 48, 286), (CX + 48, 286)] + hem, 1.2, 1.7)
    arm_r = _limb([J["right_shoulder"], J["right_elbow"], J["right_hand"] + (4, -6)], 24, 1.0, 2.4)
    sleeve_r = _limb([J["right_shoulder"] + (2, -4), J["right_shoulder"] + (-24, 26)], 34, 1.0, 0.5)
    hand_r = _ellipse(J["right_hand"] + (-2, 4), (16, 17), 1.0, 1.3)
    head = _ellipse((CX, 106), (62, 64), 1.2, 0.4)
    bangs = head & _poly([(CX - 70, 30), (CX + 70, 30), (CX + 70, 100), (CX + 58, 90), (CX + 40, 74),
                          (CX + 22, 84), (CX + 4, 70), (CX - 14, 84), (CX - 34, 72), (CX - 52, 88),
                          (CX - 70, 100)], 1.0, 0.8)
    cheeks = _ellipse((CX - 34, 132), (9, 6)) | _ellipse((CX + 34, 132), (9, 6))
    eyes = _ellipse((CX - 22, 112), (7, 9)) | _ellipse((CX + 22, 112), (7, 9))
    mouth = np.zeros((SIZE, SIZE), np.uint8)
    cv2.ellipse(mouth, (CX, 134), (13, 8), 0, 20, 160, 1, 3)
    return [
        ("hair_back", hair_back, "hair"),
        ("leg_r", leg_r, "skin"), ("leg_l", _mirror(leg_r), "skin"),
        ("shoe_r", shoe_r, "shoe"), ("shoe_l", _mirror(shoe_r), "shoe"),
        ("neck", neck, "skin"),
        ("skirt", skirt, "dress"),
        ("torso", torso, "dress"),
        ("hand_r", hand_r, "skin"), ("hand_l", _mirror(hand_r), "skin"),
        ("arm_r", arm_r, "skin"), ("arm_l", _mirror(arm_r), "skin"),
        ("sleeve_r", sleeve_r, "sleeve"), ("sleeve_l", _mirror(sleeve_r), "sleeve"),
        ("head", head, "skin"),
        ("bangs", bangs, "hair"),
        # face details: fills only (no outline), drawn last
        ("cheeks", cheeks, "cheek"), ("eyes", eyes, "eye"), ("mouth", mouth.astype(bool), "mouth"),
    ]


_NO_OUTLINE = {"cheeks", "eyes", "mouth"}


@dataclass
class Example:
    """The rendered example. image: (H, W, 3) uint8 RGB on white; mask: (H, W) bool silhouette;
    line_mask: (H, W) bool true contour pixels; labels: (H, W) int16 index into ``part_names``
    of the visible part (-1 background); hair_front, hair_back, sdi_front, sdi_back: (H, W) bool."""

    image: np.ndarray
    mask: np.ndarray
    line_mask: np.ndarray
    labels: np.ndarray
    part_names: list[str]
    hair_front: np.ndarray
    hair_back: np.ndarray
    sdi_front: np.ndarray
    sdi_back: np.ndarray


def render_example(outlines: bool = True) -> Example:
    """Paint the example; ``outlines=False`` gives the fill-only rendering (true I_nc)."""
    parts = _parts()
    img = np.full((SIZE, SIZE, 3), 255, np.uint8)
    labels = np.full((SIZE, SIZE), -1, np.int16)
    line = np.zeros((SIZE, SIZE), bool)
    for k, (name, m, colour) in enumerate(parts):
        img[m] = COLORS[colour]
        labels[m] = k
        line[m] = False
        if name not in _NO_OUTLINE:
            dist = cv2.distanceTransform(np.pad(m, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
            band = m & (dist <= LINE_WIDTH_PX)
            line |= band
            if outlines:
                img[band] = LINE_COLOR
    names = [p[0] for p in parts]
    mask = labels >= 0
    hair_front = np.isin(labels, [names.index("hair_back"), names.index("bangs")])
    hair_back = parts[names.index("hair_back")][1]
    skirt = labels == names.index("skirt")
    skirt_full = parts[names.index("skirt")][1]
    rows = np.arange(SIZE)[:, None]
    sdi_front = (hair_front & (rows >= HAIR_SDI_Y)) | (skirt & (rows >= SKIRT_SDI_Y))
    sdi_back = (hair_back & (rows >= HAIR_SDI_Y)) | (skirt_full & (rows >= SKIRT_SDI_Y))
    return Example(img, mask, line, labels, names, hair_front, hair_back, sdi_front, sdi_back)


def char_cfg_text() -> str:
    """The AnimatedDrawings char_cfg.yaml of the joints we drew (same layout as AD's files)."""
    lines = [f"height: {SIZE}", "skeleton:"]
    for name, (x, y) in JOINTS.items():
        parent = AD_PARENTS[name]
        lines += ["- loc:", f"  - {x}", f"  - {y}", f"  name: {name}", f"  parent: {parent or 'null'}"]
    lines.append(f"width: {SIZE}")
    return "\n".join(lines) + "\n"


def write_example(out_dir: str | Path) -> dict[str, Path]:
    """Render and write the example files atomically; returns their paths."""
    from PIL import Image

    from rig2wave.io.files import atomic_path, write_text

    out_dir = Path(out_dir)
    ex = render_example()
    rgba = np.dstack([ex.image, ex.mask.astype(np.uint8) * 255])
    files = {"drawing": (out_dir / "drawing.png", rgba), "hair_front": (out_dir / "hair_front.png", ex.hair_front),
             "sdi_front": (out_dir / "sdi_front.png", ex.sdi_front), "sdi_back": (out_dir / "sdi_back.png", ex.sdi_back)}
    out = {}
    for key, (path, arr) in files.items():
        if arr.dtype == bool:
            arr = arr.astype(np.uint8) * 255
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:  # max compression: these files ship with the package
            Image.fromarray(arr).save(tmp, format="PNG", optimize=True)
        out[key] = path
    out["joints"] = write_text(out_dir / "char_cfg.yaml", char_cfg_text())
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out_dir = Path(argv[0]) if argv else Path(__file__).resolve().parent / "example"
    for key, path in write_example(out_dir).items():
        print(f"{key}: {path} ({path.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
