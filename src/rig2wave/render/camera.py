"""Cameras: orthographic front view by default, with the paper's framing; perspective and orbit.

Framing (paper-code-notes §1.7: a unit-normalised character is rendered with ortho scale 1.35,
pixel = (v / 1.35 + 0.5) * (res - 1)). Our characters are 1.7 m tall, so the visible height is
``view_height = scale * rest_height`` (scale = 1.35): the rest character fills 1/1.35 of the frame
height, exactly as in the paper. The framing is fixed over the whole clip: the view is centred on the
bounding box of the skinned vertices over all frames (the paper's per-sequence re-centring), and only
enlarged (never shrunk) when the motion would otherwise leave the frame (e.g. a high jump).

Pixel convention (same as the rasterizer, docs/conventions.md): origin at the top-left corner, the
centre of pixel (row i, column j) at (x=j, y=i), so ``px = (ndc_x + 1) / 2 * W - 0.5`` and
``py = (1 - ndc_y) / 2 * H - 0.5``. Depth is the camera-space distance along the view direction
(metres, larger = farther).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from rig2wave.config import check_range
from rig2wave.errors import ConfigError

#: The paper's orthographic scale: the character occupies 1/1.35 of the frame height.
PAPER_ORTHO_SCALE = 1.35


@dataclass
class CameraConfig:
    """projection: "orthographic" (default, the paper's) or "perspective"; scale: view height over
    the rest character's height; fov_deg: vertical field of view for perspective; orbit_deg: total
    rotation of the camera about the vertical axis over the clip (0 = fixed front view);
    elevation_deg: camera pitch (positive looks down); margin: extra room when the motion's
    bounding box needs a larger view."""

    projection: str = "orthographic"
    scale: float = PAPER_ORTHO_SCALE
    fov_deg: float = 30.0
    orbit_deg: float = 0.0
    elevation_deg: float = 0.0
    margin: float = 1.05

    def validate(self) -> None:
        if self.projection not in PROJECTIONS:
            raise ConfigError(f"camera.projection = {self.projection!r}; choose one of {sorted(PROJECTIONS)}")
        check_range("camera", "scale", self.scale, 1.0, 10.0)
        check_range("camera", "fov_deg", self.fov_deg, 1.0, 120.0)
        check_range("camera", "elevation_deg", self.elevation_deg, -80.0, 80.0)
        check_range("camera", "margin", self.margin, 1.0, 3.0)
        check_range("camera", "orbit_deg", self.orbit_deg, -36000.0, 36000.0)  # 1e308 was a math domain error


def extreme_points(points, num_frames: int, chunk: int = 64) -> np.ndarray:
    """The few clip points (at most 10 per chunk of frames) that decide :meth:`Camera.fit`: the
    extremes along each axis (the clip's bounding box), then the farthest point from the box centre
    and the farthest one about the vertical axis (the orbit radius). ``Camera.fit`` on them equals
    ``Camera.fit`` on the whole clip, but the clip is visited ``chunk`` frames at a time (twice), so
    a long clip's (F, V, 3) vertices are never held or copied at once.
    ``points(frames: slice) -> (f, n, 3)`` gives the positions of those frames (metres)."""
    chunks = [slice(i, min(i + chunk, num_frames)) for i in range(0, num_frames, chunk)]
    ext = []
    for sl in chunks:
        p = np.asarray(points(sl)).reshape(-1, 3)
        ext += [p[p.argmin(0)], p[p.argmax(0)]]
    ext = np.concatenate(ext)
    center = (ext.min(0).astype(np.float64) + ext.max(0).astype(np.float64)) / 2  # as in Camera.fit
    far = []
    for sl in chunks:
        p = np.asarray(points(sl)).reshape(-1, 3)
        o = p - center.astype(p.dtype)
        # copies: a row p[i] is a view that would keep the whole chunk alive (F / chunk of them)
        far += [p[np.einsum("ij,ij->i", o, o).argmax()].copy(), p[(o[:, 0] ** 2 + o[:, 2] ** 2).argmax()].copy()]
    return np.concatenate([ext, np.stack(far)])


def _ortho(half_w: float, half_h: float, near: float, far: float) -> np.ndarray:
    P = np.eye(4)
    P[0, 0], P[1, 1] = 1 / half_w, 1 / half_h
    P[2, 2], P[2, 3] = -2 / (far - near), -(far + near) / (far - near)
    return P


def _perspective(fov_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1 / math.tan(math.radians(fov_deg) / 2)
    P = np.zeros((4, 4))
    P[0, 0], P[1, 1] = f / aspect, f
    P[2, 2], P[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    P[3, 2] = -1
    return P


PROJECTIONS = {"orthographic": _ortho, "perspective": _perspective}


@dataclass
class Camera:
    """A camera fixed over a clip (its azimuth may advance per frame for an orbit).

    width, height: pixels; center: (3,) metres, the point looked at; view_height: metres visible
    vertically at ``center``; distance: metres from the eye to ``center``; near, far: clip planes
    (metres from the eye); azimuth_deg: (F,) per-frame rotation about +Y (0 = front view, camera on +Z).
    """

    width: int
    height: int
    center: np.ndarray
    view_height: float
    projection: str = "orthographic"
    fov_deg: float = 30.0
    distance: float = 10.0
    near: float = 0.1
    far: float = 20.0
    elevation_deg: float = 0.0
    azimuth_deg: np.ndarray | None = None

    @classmethod
    def fit(cls, width: int, height: int, rest_vertices: np.ndarray, clip_vertices: np.ndarray | None = None,
            cfg: CameraConfig | None = None, num_frames: int = 1) -> "Camera":
        """The paper's framing for a clip. rest_vertices (V, 3); clip_vertices (F, V, 3) or an
        (N, 3) point cloud of every frame (None: the rest pose)."""
        cfg = cfg or CameraConfig()
        rest = np.asarray(rest_vertices, np.float64)
        pts = rest if clip_vertices is None else np.asarray(clip_vertices).reshape(-1, 3)  # no float64 copy
        lo, hi = pts.min(0).astype(np.float64), pts.max(0).astype(np.float64)
        center = (lo + hi) / 2
        offset = pts - center.astype(pts.dtype)
        rest_h = float(np.ptp(rest[:, 1]))
        aspect = width / height
        if cfg.orbit_deg:  # the camera turns: horizontal extent is the radius about the vertical axis
            half_w = float(np.sqrt((offset[:, 0] ** 2 + offset[:, 2] ** 2).max()))
        else:
            half_w = float(hi[0] - lo[0]) / 2
        needed = max(float(hi[1] - lo[1]), 2 * half_w / aspect) * cfg.margin
        view_h = max(cfg.scale * rest_h, needed)
        radius = float(np.sqrt(np.einsum("ij,ij->i", offset, offset).max())) + 1e-3
        if cfg.projection == "perspective":
            distance = view_h / 2 / math.tan(math.radians(cfg.fov_deg) / 2) + radius
        else:
            distance = 2 * radius + 1.0
        az = np.linspace(0.0, cfg.orbit_deg, num_frames, endpoint=False) if num_frames > 0 else np.zeros(0)
        near = max(1e-3, distance - radius * 1.5)
        return cls(int(width), int(height), center.astype(np.float32), float(view_h), cfg.projection,
                   cfg.fov_deg, float(distance), float(near), float(distance + radius * 1.5),
                   cfg.elevation_deg, az.astype(np.float32))

    def azimuth(self, frame: int) -> float:
        if self.azimuth_deg is None or len(self.azimuth_deg) == 0:
            return 0.0
        return float(self.azimuth_deg[min(frame, len(self.azimuth_deg) - 1)])

    def view_matrix(self, frame: int = 0) -> np.ndarray:
        """(4, 4) float64 world -> camera (camera looks along its -Z, +Y up)."""
        # one per distinct azimuth (a fixed camera: one for the clip; 0.15 ms each, np.cross)
        return _view_matrix(tuple(float(c) for c in np.asarray(self.center).ravel()), float(self.distance),
                            self.azimuth(frame), float(self.elevation_deg)).copy()

    def projection_matrix(self) -> np.ndarray:
        aspect = self.width / self.height
        if self.projection == "perspective":
            return _perspective(self.fov_deg, aspect, self.near, self.far)
        return _ortho(self.view_height / 2 * aspect, self.view_height / 2, self.near, self.far)

    def project(self, points: np.ndarray, frame: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(..., 3) world points -> (..., 2) float32 pixel (x, y) and (...,) float32 depth (metres)."""
        p = np.asarray(points, np.float64)
        V, P = self.view_matrix(frame), self.projection_matrix()
        cam = p @ V[:3, :3].T + V[:3, 3]
        clip = np.concatenate([cam, np.ones(cam.shape[:-1] + (1,))], -1) @ P.T
        ndc = clip[..., :2] / clip[..., 3:4]
        px = (ndc[..., 0] + 1) / 2 * self.width - 0.5
        py = (1 - ndc[..., 1]) / 2 * self.height - 0.5
        return np.stack([px, py], -1).astype(np.float32), (-cam[..., 2]).astype(np.float32)

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height, "center": np.asarray(self.center).tolist(),
                "view_height_m": self.view_height, "projection": self.projection, "fov_deg": self.fov_deg,
                "distance_m": self.distance, "near_m": self.near, "far_m": self.far,
                "elevation_deg": self.elevation_deg,
                "azimuth_deg": [] if self.azimuth_deg is None else np.asarray(self.azimuth_deg).tolist(),
                "pixel_convention": "pixel (x=j, y=i) is the centre of column j, row i; origin top-left"}


@functools.lru_cache(maxsize=256)
def _view_matrix(center: tuple[float, float, float], distance: float, azimuth_deg: float,
                 elevation_deg: float) -> np.ndarray:
    """Camera.view_matrix of a camera at ``distance`` metres from ``center``, looking at it."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    # eye direction from the centre: rotate +Z by the elevation about X, then the azimuth about Y
    d = np.array([math.sin(a) * math.cos(e), math.sin(e), math.cos(a) * math.cos(e)])
    eye = np.asarray(center, np.float64) + distance * d
    z = d
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    V = np.eye(4)
    V[0, :3], V[1, :3], V[2, :3] = x, y, z
    V[:3, 3] = -V[:3, :3] @ eye
    V.flags.writeable = False
    return V
