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


def flicker_terms(video: np.ndarray, masks: np.ndarray | None = None) -> tuple[float, int]:
    """(sum, count) of the per-pixel |x_{f+1} - x_f| (mean over channels, 0-255 units) over the pixels
    inside the mask on both frames, for the F - 1 pairs of a (F, H, W, C) video: chunks of a long video
    (each overlapping the previous by one frame) add up exactly. One pair in memory at a time."""
    v = np.asarray(video)
    if v.shape[0] < 2:
        raise InputError("flicker needs a video of at least 2 frames")
    m = None
    if masks is not None:
        m = np.asarray(masks, bool)
        if m.shape != v.shape[:3]:
            raise InputError(f"masks have shape {m.shape}, the video {v.shape[:3]}")
    total, count = 0.0, 0
    for f in range(v.shape[0] - 1):
        d = np.abs(v[f + 1].astype(np.float32) - v[f].astype(np.float32)).mean(axis=-1)  # (H, W)
        if m is None:
            total, count = total + float(d.sum(dtype=np.float64)), count + d.size
        else:
            both = m[f + 1] & m[f]
            total, count = total + float(d[both].sum(dtype=np.float64)), count + int(both.sum())
    return total, count


def flicker(video: np.ndarray, masks: np.ndarray | None = None) -> float:
    """Mean |x_{f+1} - x_f| (0-255 units) over the pixels inside the mask on both frames, over the F - 1
    frame pairs of a (F, H, W, C) video; masks (F, H, W) or None (every pixel)."""
    total, count = flicker_terms(video, masks)
    if count == 0:
        raise InputError("the masks never overlap on consecutive frames; flicker has no pixels to measure")
    return total / count


def _gray(img: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(img, dtype=np.uint8), cv2.COLOR_RGB2GRAY)


def optical_flow(video: np.ndarray) -> np.ndarray:
    """DIS optical flow (OpenCV, preset medium) between consecutive frames: (F-1, H, W, 2) float32 px."""
    import cv2

    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    g = [_gray(f) for f in video]
    return np.stack([dis.calc(a, b, None) for a, b in zip(g[:-1], g[1:])])


def secondary_motion_terms(video: np.ndarray, sdi: np.ndarray, silhouette: np.ndarray | None = None
                           ) -> dict[str, np.ndarray]:
    """Per frame pair f -> f+1 of a (F, H, W, 3) uint8 video (flow on frame f's pixels): ``flow_sum`` /
    ``count`` (sum of |flow| and number of SDI pixels), and with ``silhouette`` ``relative`` (mean
    |flow - mean body flow| on SDI pixels) and ``body`` (the body's mean |flow|), NaN where undefined.
    Chunks of a long video overlapping by one frame concatenate exactly; ``secondary_motion`` reduces them."""
    v = np.asarray(video)
    if v.shape[0] < 2:
        raise InputError("secondary motion needs a video of at least 2 frames")
    sdi = np.asarray(sdi, bool)
    if sdi.shape != v.shape[:3]:
        raise InputError(f"SDI masks have shape {sdi.shape}, the video {v.shape[:3]}")
    sil = None
    if silhouette is not None:
        sil = np.asarray(silhouette, bool)
        if sil.shape != sdi.shape:
            raise InputError(f"silhouettes have shape {sil.shape}, the SDI masks {sdi.shape}")
    import cv2

    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    n = v.shape[0] - 1
    out = {"flow_sum": np.zeros(n), "count": np.zeros(n, np.int64), "relative": np.full(n, np.nan),
           "body": np.full(n, np.nan)}
    prev = _gray(v[0])
    for f in range(n):  # one flow field in memory at a time
        nxt = _gray(v[f + 1])
        region = sdi[f]
        if region.any():  # frames without SDI pixels add nothing to any figure
            flow = dis.calc(prev, nxt, None)  # (H, W, 2) px, from frame f to f+1
            mag = np.linalg.norm(flow, axis=-1)
            out["flow_sum"][f], out["count"][f] = float(mag[region].sum(dtype=np.float64)), int(region.sum())
            if sil is not None:
                body = sil[f] & ~region
                mean_body = flow[body].mean(axis=0) if body.any() else np.zeros(2)
                out["relative"][f] = np.linalg.norm(flow[region] - mean_body, axis=-1).mean()
                if body.any():
                    out["body"][f] = mag[body].mean()
        prev = nxt
    return out


def reduce_secondary_motion(terms: dict[str, np.ndarray], with_silhouette: bool) -> dict[str, float]:
    """The figures of ``secondary_motion`` from (concatenated) ``secondary_motion_terms``."""
    if terms["count"].sum() == 0:
        raise InputError("the SDI masks are empty; secondary motion is measured inside the SDI region")
    out = {"flow_px": float(terms["flow_sum"].sum() / terms["count"].sum())}
    if with_silhouette:
        rel, body = terms["relative"], terms["body"]
        out["relative_px"] = float(np.nanmean(rel))
        out["body_flow_px"] = float(np.nanmean(body)) if np.isfinite(body).any() else float("nan")
    return out


def secondary_motion(video: np.ndarray, sdi: np.ndarray, silhouette: np.ndarray | None = None) -> dict[str, float]:
    """Secondary-motion figures of a (F, H, W, 3) uint8 video from optical flow inside the SDI mask
    (F, H, W) bool: ``flow_px`` mean |flow| (px / frame) on SDI pixels; with ``silhouette`` (F, H, W),
    ``relative_px`` mean |flow - mean body flow| on SDI pixels, where the body is silhouette minus SDI
    (the part moved rigidly by the skeleton), and ``body_flow_px`` the body's own mean |flow|."""
    sdi_b = np.asarray(sdi, bool)
    if np.asarray(video).shape[0] >= 2 and sdi_b.shape == np.asarray(video).shape[:3] and not sdi_b[:-1].any():
        raise InputError("the SDI masks are empty; secondary motion is measured inside the SDI region")
    return reduce_secondary_motion(secondary_motion_terms(video, sdi, silhouette), silhouette is not None)


__all__ = ["psnr", "ssim", "flicker", "flicker_terms", "optical_flow", "reduce_secondary_motion", "secondary_motion",
           "secondary_motion_terms"]
