"""2D distance fields, silhouette inflation and the voxel grid (pure numpy/OpenCV math).

All lengths here are in image pixels ("px"); the grid maps voxel indices to pixel
coordinates. Signed distances are positive outside a region and negative inside, and the
region boundary sits on pixel edges (half a pixel from the centres of boundary pixels).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from rig2wave.imaging import precise_distance


def signed_distance(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool -> (H, W) float32 signed Euclidean distance in px (positive outside).

    The boundary is placed on pixel edges: a foreground pixel next to background gets -0.5.
    The image is padded so that a region touching the border is closed there.
    """
    m = np.pad(np.asarray(mask, bool), 1).astype(np.uint8)
    d_in = precise_distance(m)
    d_out = precise_distance(1 - m)
    sd = np.where(m > 0, 0.5 - d_in, d_out - 0.5)
    return sd[1:-1, 1:-1].astype(np.float32)


def row_span(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool: every row filled between its first and last True pixel."""
    m = np.asarray(mask, bool)
    W = m.shape[1]
    has = m.any(axis=1)
    first = np.where(has, m.argmax(axis=1), W)
    last = np.where(has, W - 1 - m[:, ::-1].argmax(axis=1), -1)
    cols = np.arange(W)[None, :]
    return (cols >= first[:, None]) & (cols <= last[:, None])


def fill_holes(mask: np.ndarray) -> np.ndarray:
    return ndimage.binary_fill_holes(np.asarray(mask, bool))


def disk(radius_px: float) -> np.ndarray:
    r = max(int(round(radius_px)), 1)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def ball_union_half_thickness(D: np.ndarray, step: float) -> np.ndarray:
    """Half-thickness of the union of the maximal inscribed balls of a 2D region.

    D: (ny, nx) float, inscribed-ball radius (distance to the boundary, px; 0 outside) at
    grid points spaced ``step`` px apart. Returns t (ny, nx) float32 px with
    t(p)^2 = max_q (D(q)^2 - |p - q|^2), i.e. the height above the mid-plane of the union
    of spheres of radius D(q) centred on the plane. A disc of radius R gives the hemisphere
    t = sqrt(R^2 - r^2); a strip of half-width a gives a circular cross-section of radius a.
    The max-plus convolution with the paraboloid is separable: one pass per axis, each a
    loop over shifts |k| <= max(D) / step of whole-array maxima.
    """
    f = np.asarray(D, np.float64) ** 2
    K = int(np.ceil(float(D.max()) / step)) + 1
    for axis in (1, 0):
        n = f.shape[axis]
        out = f.copy()
        for k in range(1, min(K, n - 1) + 1):
            pen = (k * step) ** 2
            if axis == 1:
                np.maximum(out[:, k:], f[:, :-k] - pen, out=out[:, k:])
                np.maximum(out[:, :-k], f[:, k:] - pen, out=out[:, :-k])
            else:
                np.maximum(out[k:], f[:-k] - pen, out=out[k:])
                np.maximum(out[:-k], f[k:] - pen, out=out[:-k])
        f = out
    return np.sqrt(np.maximum(f, 0.0)).astype(np.float32)


def shape_thickness(t: np.ndarray, depth_scale: float, cap_px: float) -> np.ndarray:
    """Scale and softly cap a half-thickness map: cap * tanh(depth_scale * t / cap) (cap > 0)."""
    t = depth_scale * np.asarray(t, np.float32)
    if cap_px > 0:
        t = cap_px * np.tanh(t / cap_px)
    return t.astype(np.float32)


@dataclass
class Grid:
    """An isotropic voxel grid in pixel units.

    Voxel (iy, ix, iz) sits at pixel x = x0 + ix * step, pixel y = y0 + iy * step and depth
    z = z0 + iz * step (px, +z towards the camera). Volumes are indexed [iy, ix, iz].
    """

    x0: float
    y0: float
    z0: float
    step: float
    nx: int
    ny: int
    nz: int

    @property
    def xs(self) -> np.ndarray:
        return (self.x0 + self.step * np.arange(self.nx)).astype(np.float32)

    @property
    def ys(self) -> np.ndarray:
        return (self.y0 + self.step * np.arange(self.ny)).astype(np.float32)

    @property
    def zs(self) -> np.ndarray:
        return (self.z0 + self.step * np.arange(self.nz)).astype(np.float32)

    def sample_image(self, img: np.ndarray) -> np.ndarray:
        """Bilinear samples (ny, nx) float32 of a (H, W) float image at the grid's (x, y);
        outside the image the border value is repeated."""
        mx, my = np.meshgrid(self.xs, self.ys)
        return cv2.remap(np.asarray(img, np.float32), mx, my, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)

    def sample_side_image(self, img: np.ndarray, column_of_z) -> np.ndarray:
        """Bilinear samples (ny, nz) of a side-view (H, W) image whose column for depth z is
        ``column_of_z(z)`` and whose rows are the front view's rows."""
        cz = np.asarray(column_of_z(self.zs), np.float32)
        mz, my = np.meshgrid(cz, self.ys)
        return cv2.remap(np.asarray(img, np.float32), mz, my, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)


def grid_around(mask: np.ndarray, resolution: int, z_half_px: float, pad_vox: int = 2) -> Grid:
    """A grid covering the mask's bounding box plus ``pad_vox`` voxels, ``resolution`` voxels
    along its longer side, and depths [-z_half_px, z_half_px] plus padding."""
    ys, xs = np.nonzero(mask)
    h = ys.max() - ys.min() + 1
    w = xs.max() - xs.min() + 1
    step = max(h, w) / float(resolution)
    pad = pad_vox * step
    x_lo, x_hi = xs.min() - 0.5 - pad, xs.max() + 0.5 + pad
    y_lo, y_hi = ys.min() - 0.5 - pad, ys.max() + 0.5 + pad
    nx = int(np.ceil((x_hi - x_lo) / step)) + 1
    ny = int(np.ceil((y_hi - y_lo) / step)) + 1
    nz_half = int(np.ceil(z_half_px / step)) + pad_vox
    # z = 0 lies exactly on a voxel plane, so thin rims (t -> 0) are still sampled inside.
    return Grid(x0=float(x_lo), y0=float(y_lo), z0=-nz_half * step, step=float(step),
                nx=nx, ny=ny, nz=2 * nz_half + 1)
