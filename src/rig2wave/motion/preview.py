"""Stick-figure previews of a retargeted motion: front (X-Y) and side (Z-Y) views, the camera
following the root horizontally; the character's left side red, right side blue."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig2wave.domain import CHARACTER_HEIGHT_M, Motion, Skeleton, forward_kinematics

LEFT, RIGHT, CENTRE, GROUND = (215, 50, 40), (40, 90, 215), (40, 40, 40), (170, 170, 170)


def stick_frames(skeleton: Skeleton, motion: Motion, size: int = 192) -> np.ndarray:
    """(F, size, 2 * size, 3) uint8 RGB: front view left, side view right, on white."""
    import cv2

    X = forward_kinematics(skeleton, motion)[:, :, :3, 3].astype(np.float64)
    F = len(X)
    px_per_m = 0.8 * size / (1.25 * CHARACTER_HEIGHT_M)
    base = size * 0.92
    colours = [LEFT if n.startswith("left") else RIGHT if n.startswith("right") else CENTRE for n in skeleton.names]
    out = np.full((F, size, 2 * size, 3), 255, np.uint8)
    for f in range(F):
        img = out[f]
        for view, (ax, sign) in enumerate(((0, 1.0), (2, 1.0))):
            ox = view * size + size / 2
            h = X[f, :, ax] - X[f, 0, ax]
            u = ox + sign * h * px_per_m
            v = base - X[f, :, 1] * px_per_m
            cv2.line(img, (view * size, int(base)), ((view + 1) * size - 1, int(base)), GROUND, 1)
            for j, p in enumerate(skeleton.parents):
                if p >= 0:
                    cv2.line(img, (int(round(u[p] * 4)), int(round(v[p] * 4))), (int(round(u[j] * 4)), int(round(v[j] * 4))),
                             colours[j], 2, cv2.LINE_AA, shift=2)
        cv2.putText(img, f"{f}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, GROUND, 1, cv2.LINE_AA)
    return out


def contact_sheet(rows: list[tuple[str, np.ndarray]], columns: int = 6) -> np.ndarray:
    """Rows of ``columns`` evenly spaced frames from each (label, stick_frames(...)) -> RGB image."""
    import cv2

    tiles = []
    for label, frames in rows:
        idx = np.linspace(0, len(frames) - 1, columns).round().astype(int)
        row = np.concatenate([frames[i] for i in idx], axis=1).copy()
        cv2.putText(row, label, (4, row.shape[0] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, CENTRE, 1, cv2.LINE_AA)
        tiles.append(row)
    return np.concatenate(tiles, axis=0)


def write_previews(out_dir: str | Path, items: list[tuple[str, Motion]], skeleton: Skeleton, size: int = 192) -> list[Path]:
    """``<name>.gif`` per motion and ``motions.png`` (a contact sheet of all) in ``out_dir``."""
    from rig2wave.io.files import write_image
    from rig2wave.io.video import write_video

    out_dir = Path(out_dir)
    rows, paths = [], []
    for name, motion in items:
        frames = stick_frames(skeleton, motion, size)
        paths.append(write_video(list(frames), out_dir / f"{name}.gif", motion.fps))
        rows.append((name, frames))
    paths.append(write_image(out_dir / "motions.png", contact_sheet(rows)))
    return paths
