"""Training masks for the coarse prior encoder (paper: Implementation Details; released code's
``random_mask.py`` and dataset loader, re-derived here).

Every mask sequence is (F, H, W) bool with True = regenerate (the SDI convention M = 1).
Per sample one of three kinds is drawn with weights square : rendered SDI ("org") : moving
random polygons = 1 : 4 : 1; the background is then always OR-ed into the mask, and with
probability ``p_unmasked_head`` the first k frames get no mask at all (the model also learns to
refine textures where nothing is masked).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rig2wave.config import check_range


@dataclass
class MaskConfig:
    weights: tuple[float, float, float] = (1.0, 4.0, 1.0)  # square, org (rendered SDI), random polygons
    square_frac: tuple[float, float] = (0.15, 0.45)  # side of the square as a fraction of min(H, W)
    org_dilate_px: tuple[int, int] = (5, 15)
    polygon_vertices: tuple[int, int] = (5, 12)
    polygon_frac: tuple[float, float] = (0.15, 0.4)
    polygon_speed_px: tuple[float, float] = (0.0, 4.0)  # per-frame velocity of the moving polygon
    p_unmasked_head: float = 0.4
    background_in_mask: bool = True

    def validate(self) -> None:
        if len(self.weights) != 3 or min(self.weights) < 0 or sum(self.weights) <= 0:
            from rig2wave.errors import ConfigError

            raise ConfigError(f"masks.weights = {self.weights!r} must be three non-negative numbers, not all 0")
        check_range("masks", "p_unmasked_head", self.p_unmasked_head, 0.0, 1.0)


MASK_KINDS = ("square", "org", "random")


def square_mask(F: int, H: int, W: int, rng: np.random.Generator, cfg: MaskConfig) -> np.ndarray:
    """A square of random size and position, the same on every frame: (F, H, W) bool."""
    side = int(rng.uniform(*cfg.square_frac) * min(H, W))
    side = max(side, 1)
    y0 = int(rng.integers(0, H - side + 1))
    x0 = int(rng.integers(0, W - side + 1))
    m = np.zeros((F, H, W), bool)
    m[:, y0:y0 + side, x0:x0 + side] = True
    return m


def org_mask(sdi: np.ndarray, rng: np.random.Generator, cfg: MaskConfig) -> np.ndarray:
    """The rendered SDI mask sequence (F, H, W) bool, dilated by a random 5-15 px square kernel."""
    k = int(rng.integers(cfg.org_dilate_px[0], cfg.org_dilate_px[1] + 1))
    if k <= 1:
        return sdi.astype(bool)
    kernel = np.ones((k, k), np.uint8)
    return np.stack([cv2.dilate(f.astype(np.uint8), kernel) > 0 for f in sdi])


def random_polygon_mask(F: int, H: int, W: int, rng: np.random.Generator, cfg: MaskConfig) -> np.ndarray:
    """A random star-shaped polygon that moves with a constant random velocity (bouncing at the
    borders): (F, H, W) bool."""
    n = int(rng.integers(cfg.polygon_vertices[0], cfg.polygon_vertices[1] + 1))
    radius = rng.uniform(*cfg.polygon_frac) * min(H, W) / 2
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = radius * rng.uniform(0.4, 1.0, n)
    shape = np.stack([np.cos(angles) * radii, np.sin(angles) * radii], axis=1)
    centre = np.array([rng.uniform(radius, W - radius), rng.uniform(radius, H - radius)])
    speed = rng.uniform(*cfg.polygon_speed_px)
    heading = rng.uniform(0, 2 * np.pi)
    vel = speed * np.array([np.cos(heading), np.sin(heading)])
    out = np.zeros((F, H, W), np.uint8)
    lo, hi = np.array([radius, radius]), np.array([W - radius, H - radius])
    for f in range(F):
        pts = np.round(shape + centre).astype(np.int32)
        cv2.fillPoly(out[f], [pts], 1)
        centre = centre + vel
        bounce = (centre < lo) | (centre > hi)
        vel = np.where(bounce, -vel, vel)
        centre = np.clip(centre, lo, hi)
    return out.astype(bool)


def sample_mask(
    silhouette: np.ndarray,
    sdi: np.ndarray | None,
    rng: np.random.Generator,
    cfg: MaskConfig = MaskConfig(),
) -> tuple[np.ndarray, str]:
    """Draw one training mask sequence.

    silhouette: (F, H, W) bool character pixels; sdi: (F, H, W) bool rendered SDI mask or None
    (then "org" is excluded from the mixture). Returns ((F, H, W) bool mask, kind).
    """
    F, H, W = silhouette.shape
    w = np.array(cfg.weights, float)
    if sdi is None or not sdi.any():
        w[1] = 0.0
    if w.sum() <= 0:
        w = np.array([1.0, 0.0, 1.0])
    kind = MASK_KINDS[int(rng.choice(3, p=w / w.sum()))]
    makers = {
        "square": lambda: square_mask(F, H, W, rng, cfg),
        "org": lambda: org_mask(sdi, rng, cfg),
        "random": lambda: random_polygon_mask(F, H, W, rng, cfg),
    }
    m = makers[kind]()
    if rng.random() < cfg.p_unmasked_head:
        k = int(rng.integers(1, F + 1))
        m[:k] = False
    if cfg.background_in_mask:
        m = m | ~silhouette.astype(bool)
    return m, kind
