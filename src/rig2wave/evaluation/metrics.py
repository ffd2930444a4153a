"""Video metrics as pure functions (numpy / scikit-image / OpenCV; no torch, nothing downloads).

Images are (H, W, 3) uint8 (or float in [0, 255]); videos (F, H, W, 3); masks (H, W) / (F, H, W) bool,
True = pixels that count. Every masked metric refuses an empty mask rather than returning a number
made of nothing.

- ``psnr``: 10 log10(255^2 / MSE) in dB, MSE over all channels of the (masked) pixels; inf for equal images.
- ``ssim``: mean structural similarity (skimage, 7x7 Gaussian-free window, data range 255, per channel),
  the mean of the SSIM map inside the mask for the masked variant.
- ``flicker``: temporal consistency, the mean absolute difference of consecutive frames (0-255 units)
  over pixels inside the mask on both frames; lower = steadier. For a prediction, compare it with the
  reference's own flicker (real motion also changes pixels).
- ``secondary_motion``: for videos without geometry, the DIS optical flow (OpenCV, preset medium)
  between consecutive frames, inside the SDI mask: mean flow magnitude (px / frame) and the mean
  magnitude *relative to the body's mean flow* (silhouette minus SDI region), i.e. how much the hair /
  skirt moves on top of the rigid motion.
"""

from __future__ import annotations

import numpy as np

from rig2wave.errors import InputError


def _as_float(img: np.ndarray) -> np.ndarray:
    return np.asarray(img, dtype=np.float64)


def _check_pair(a: np.ndarray, b: np.ndarray, what: str = "images") -> None:
    if a.shape != b.shape:
        raise InputError(f"{what} differ in shape {a.shape} vs {b.shape}; metrics compare same-size frames "
                         f"(nothing is resampled): render both at one size")


def _check_mask(mask: np.ndarray, shape: tuple[int, ...], what: str = "mask") -> np.ndarray:
    m = np.asarray(mask, bool)
    if m.shape != shape:
        raise InputError(f"{what} has shape {m.shape}, the frames {shape}; give masks of the frames' size")
    if not m.any():
        raise InputError(f"{what} is empty; a masked metric needs at least one pixel inside the mask")
    return m


def psnr(pred: np.ndarray, ref: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR in dB of (H, W, C) images; ``mask`` (H, W) restricts the MSE to its pixels."""
    _check_pair(pred, ref)
    d2 = (_as_float(pred) - _as_float(ref)) ** 2
    if mask is not None:
        d2 = d2[_check_mask(mask, pred.shape[:2])]
    mse = float(d2.mean())
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


def ssim(pred: np.ndarray, ref: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean SSIM of (H, W, 3) images (skimage, data range 255); with ``mask``, the SSIM map's mean inside it."""
    from skimage.metrics import structural_similarity

    _check_pair(pred, ref)
    if min(pred.shape[:2]) < 7:
        raise InputError(f"frames of {pred.shape[1]}x{pred.shape[0]} px are too small for SSIM's 7x7 window")
    _, smap = structural_similarity(_as_float(pred), _as_float(ref), data_range=255.0, channel_axis=2, full=True)
    smap = smap.mean(axis=2)
    if mask is None:
        return float(smap.mean())
    return float(smap[_check_mask(mask, pred.shape[:2])].mean())


def flicker(video: np.ndarray, masks: np.ndarray | None = None) -> float:
    """Mean |x_{f+1} - x_f| (0-255 units) over the pixels inside the mask on both frames, averaged
    over the F - 1 frame pairs of a (F, H, W, C) video; masks (F, H, W) or None (every pixel)."""
    v = _as_float(video)
    if v.shape[0] < 2:
        raise InputError("flicker needs a video of at least 2 frames")
    diffs = np.abs(v[1:] - v[:-1]).mean(axis=-1)  # (F-1, H, W)
    if masks is None:
        return float(diffs.mean())
    m = np.asarray(masks, bool)
    if m.shape != v.shape[:3]:
        raise InputError(f"masks have shape {m.shape}, the video {v.shape[:3]}")
    both = m[1:] & m[:-1]
    if not both.any():
        raise InputError("the masks never overlap on consecutive frames; flicker has no pixels to measure")
    return float(diffs[both].mean())


def _gray(img: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(img, dtype=np.uint8), cv2.COLOR_RGB2GRAY)


def optical_flow(video: np.ndarray) -> np.ndarray:
    """DIS optical flow (OpenCV, preset medium) between consecutive frames: (F-1, H, W, 2) float32 px."""
    import cv2

    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    g = [_gray(f) for f in video]
    return np.stack([dis.calc(a, b, None) for a, b in zip(g[:-1], g[1:])])


def secondary_motion(video: np.ndarray, sdi: np.ndarray, silhouette: np.ndarray | None = None) -> dict[str, float]:
    """Secondary-motion figures of a (F, H, W, 3) uint8 video from optical flow inside the SDI mask
    (F, H, W) bool: ``flow_px`` mean |flow| (px / frame) on SDI pixels; with ``silhouette`` (F, H, W),
    ``relative_px`` mean |flow - mean body flow| on SDI pixels, where the body is silhouette minus SDI
    (the part moved rigidly by the skeleton), and ``body_flow_px`` the body's own mean |flow|."""
    v = np.asarray(video)
    if v.shape[0] < 2:
        raise InputError("secondary motion needs a video of at least 2 frames")
    sdi = np.asarray(sdi, bool)
    if sdi.shape != v.shape[:3]:
        raise InputError(f"SDI masks have shape {sdi.shape}, the video {v.shape[:3]}")
    if not sdi[:-1].any():
        raise InputError("the SDI masks are empty; secondary motion is measured inside the SDI region")
    flow = optical_flow(v)  # (F-1, H, W, 2), from frame f to f+1, on frame f's pixels
    region = sdi[:-1]
    mag = np.linalg.norm(flow, axis=-1)
    out = {"flow_px": float(mag[region].mean())}
    if silhouette is not None:
        sil = np.asarray(silhouette, bool)
        if sil.shape != sdi.shape:
            raise InputError(f"silhouettes have shape {sil.shape}, the SDI masks {sdi.shape}")
        body = sil[:-1] & ~sdi[:-1]
        rel, body_mag = [], []
        for f in range(flow.shape[0]):
            if not region[f].any():
                continue
            mean_body = flow[f][body[f]].mean(axis=0) if body[f].any() else np.zeros(2)
            rel.append(np.linalg.norm(flow[f][region[f]] - mean_body, axis=-1).mean())
            if body[f].any():
                body_mag.append(mag[f][body[f]].mean())
        out["relative_px"] = float(np.mean(rel))
        out["body_flow_px"] = float(np.mean(body_mag)) if body_mag else float("nan")
    return out


__all__ = ["psnr", "ssim", "flicker", "optical_flow", "secondary_motion"]
