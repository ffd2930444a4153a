"""Clip augmentation for fine-tuning: one random geometric transform shared by every frame and
condition of a clip (paper: random 768x512 crops; released code: RandomResizedCrop with scale
(0.7, 1.0) and ratio (0.66, 1.0), rotation of +-30 degrees, vertical flip with p = 0.4).

Images are filled with white outside the source, masks and pose images with 0. Masks are
warped with nearest-neighbour sampling, images and poses bilinearly.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rig2wave.config import check_range


@dataclass
class AugmentConfig:
    size: tuple[int, int] = (512, 768)  # output (W, H), the model's resolution
    scale: tuple[float, float] = (0.7, 1.0)  # crop area fraction
    ratio: tuple[float, float] = (0.66, 1.0)  # crop width / height
    max_rotation_deg: float = 30.0
    p_rotate: float = 0.5
    flip: str = "vertical"  # "vertical" (released code), "horizontal" or "none"
    p_flip: float = 0.4

    def validate(self) -> None:
        from rig2wave.errors import ConfigError

        if self.flip not in ("vertical", "horizontal", "none"):
            raise ConfigError(f"augment.flip = {self.flip!r}; use 'vertical', 'horizontal' or 'none'")
        check_range("augment", "p_flip", self.p_flip, 0, 1)
        check_range("augment", "p_rotate", self.p_rotate, 0, 1)
        check_range("augment", "max_rotation_deg", self.max_rotation_deg, 0, 180)
        for name, lo, hi in (("scale", 1e-3, 1.0), ("ratio", 1e-2, 1e2)):
            a, b = getattr(self, name)
            check_range("augment", f"{name}[0]", a, lo, hi)
            check_range("augment", f"{name}[1]", b, a, hi)
        if min(self.size) < 8:
            raise ConfigError(f"augment.size = {self.size!r} is too small")
        if any(int(v) % 8 for v in self.size):
            fix = "x".join(str(-(-int(v) // 8) * 8) for v in self.size)
            raise ConfigError(f"augment.size (--size) = {'x'.join(str(v) for v in self.size)}: width and height "
                              f"must be multiples of 8 (the VAE's downsampling factor); use e.g. --size {fix}")


def sample_transform(src_hw: tuple[int, int], rng: np.random.Generator, cfg: AugmentConfig) -> dict:
    """Draw the random parameters of one clip's transform: a 2x3 affine matrix mapping source
    pixels to output pixels, and whether the clip is flipped (flip is part of the matrix)."""
    H, W = src_hw
    out_w, out_h = cfg.size
    area = H * W
    for _ in range(10):
        a = area * rng.uniform(*cfg.scale)
        r = np.exp(rng.uniform(np.log(cfg.ratio[0]), np.log(cfg.ratio[1])))
        cw, ch = np.sqrt(a * r), np.sqrt(a / r)
        if cw <= W and ch <= H:
            break
    else:
        cw, ch = float(W), float(H)
    x0 = rng.uniform(0, W - cw)
    y0 = rng.uniform(0, H - ch)
    angle = rng.uniform(-cfg.max_rotation_deg, cfg.max_rotation_deg) if rng.random() < cfg.p_rotate else 0.0
    flip = cfg.flip != "none" and rng.random() < cfg.p_flip
    # source crop centre -> output centre, rotate, scale to output size, optional flip
    # pixel centres sit at integer coordinates, so a region's centre is at (start + size / 2 - 0.5)
    c = np.array([x0 + cw / 2 - 0.5, y0 + ch / 2 - 0.5])
    sx, sy = out_w / cw, out_h / ch
    th = np.deg2rad(angle)
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    S = np.diag([sx, sy])
    Fm = np.eye(2)
    if flip:
        Fm = np.diag([-1.0, 1.0]) if cfg.flip == "horizontal" else np.diag([1.0, -1.0])
    A = Fm @ S @ R
    t = np.array([out_w / 2 - 0.5, out_h / 2 - 0.5]) - A @ c
    M = np.concatenate([A, t[:, None]], axis=1)
    return {"matrix": M, "angle": angle, "flip": flip, "crop": (x0, y0, cw, ch)}


def apply_transform(frames: np.ndarray, tf: dict, cfg: AugmentConfig, kind: str) -> np.ndarray:
    """Warp (F, H, W[, C]) frames with one transform. kind: "image" (white fill, bilinear),
    "pose" (black fill, bilinear) or "mask" (0 fill, nearest)."""
    fill = {"image": 255, "pose": 0, "mask": 0}[kind]
    interp = cv2.INTER_NEAREST if kind == "mask" else cv2.INTER_LINEAR
    M = tf["matrix"].astype(np.float64)
    out_w, out_h = cfg.size
    src = frames.astype(np.uint8) if frames.dtype == bool else frames
    chans = src.shape[3] if src.ndim == 4 else 0
    border = (fill,) * chans if chans else fill
    out = np.stack([cv2.warpAffine(f, M, (out_w, out_h), flags=interp, borderMode=cv2.BORDER_CONSTANT,
                                   borderValue=border) for f in src])
    return out.astype(bool) if frames.dtype == bool else out
