"""Texture fidelity: the stylised front view of the rest pose against the input drawing.

The rest pose is rendered with an orthographic camera that reproduces the drawing's own framing
(``Framing``: pixel (x, y) <-> world (x, y)), so the two images are pixel-aligned; SSIM and PSNR
(skimage.metrics) are measured inside the drawing's mask.
"""

from __future__ import annotations

import numpy as np

from rig2wave.domain import Character
from rig2wave.style.stylize import STYLE_BUFFERS, StyleConfig, stylize


def drawing_camera(character: Character):
    """The orthographic front camera whose pixels are the drawing's (rig2wave.render.camera.Camera)."""
    from rig2wave.render.camera import Camera

    H, W = character.framing.image_size
    mpp = character.framing.metres_per_px
    ox, oy = character.framing.origin_px
    v = character.mesh.vertices.astype(np.float64)
    cz = float((v[:, 2].min() + v[:, 2].max()) / 2)
    center = np.array([(W / 2 - 0.5 - ox) * mpp, (oy - H / 2 + 0.5) * mpp, cz], np.float32)
    radius = float(np.linalg.norm(v - center, axis=1).max()) + 1e-3
    distance = 2 * radius + 1.0
    return Camera(int(W), int(H), center, float(H * mpp), "orthographic", distance=distance,
                  near=max(1e-3, distance - 1.5 * radius), far=distance + 1.5 * radius,
                  azimuth_deg=np.zeros(1, np.float32))


def render_rest(character: Character, style: StyleConfig | None = None) -> np.ndarray:
    """(H, W, 3) uint8 stylised rest-pose front view in the drawing's framing (white background)."""
    from rig2wave.render.raster import Rasterizer

    cam = drawing_camera(character)
    with Rasterizer(cam.width, cam.height) as raster:
        raster.set_character(character)
        b = raster.render(character.mesh.vertices, cam, 0, STYLE_BUFFERS)
    return stylize(b, character, style or StyleConfig(), px_per_m=cam.height / cam.view_height)


def texture_fidelity(rendered: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> dict:
    """SSIM (mean of the SSIM map inside ``mask``) and PSNR (dB, over the mask's pixels) of two
    (H, W, 3) uint8 images."""
    from skimage.metrics import structural_similarity

    a = np.asarray(rendered, np.float64)
    b = np.asarray(reference, np.float64)
    m = np.asarray(mask, bool)
    if a.shape != b.shape or a.shape[:2] != m.shape:
        raise ValueError(f"texture_fidelity: shapes {a.shape}, {b.shape}, mask {m.shape}")
    _, smap = structural_similarity(a, b, channel_axis=2, data_range=255.0, full=True)
    mse = float(np.mean((a[m] - b[m]) ** 2))
    psnr = float("inf") if mse == 0 else 10.0 * np.log10(255.0 ** 2 / mse)
    return {"ssim": float(smap.mean(axis=2)[m].mean()), "psnr_db": psnr, "pixels": int(m.sum())}


def rest_pose_fidelity(character: Character, style: StyleConfig | None = None) -> dict:
    """texture_fidelity of the stylised rest-pose render against ``character.drawing.image``."""
    d = character.drawing
    if d is None:
        raise ValueError("rest_pose_fidelity: the character carries no drawing")
    return texture_fidelity(render_rest(character, style), d.image, d.mask)
