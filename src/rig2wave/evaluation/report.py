"""``rig2wave evaluate PRED --reference REF``: compare a predicted video with a reference, frame by frame.

Video folders: a folder of PNG frames, or an animation / refine folder holding ``frames/``
(docs/conventions.md). Frames pair up by file name (both videos must have the same names and
size: nothing is resampled). RGBA frames are composited on white.

Masks (255 = inside): ``mask`` is the region of the masked PSNR/SSIM and of flicker (usually the
character's silhouette); ``sdi_mask`` the region of the secondary-motion figure. Each is a folder of
per-frame PNGs with the frames' names, or an animation folder (its ``guidance/silhouette`` and
``guidance/mask``). When not given they are taken from the reference's (else the prediction's)
``guidance/`` if there is one.

Report (JSON, ``format_version``): the inputs, ``metrics`` (means over frames), ``per_frame`` lists,
and ``not_computed`` naming metrics that need feature-network weights (LPIPS, FID, CLIP score):
these are not implemented, since no weights ship with rig2wave and nothing is downloaded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rig2wave import FORMAT_VERSION
from rig2wave.errors import InputError
from rig2wave.evaluation import metrics as M
from rig2wave.io.files import read_image

NOT_COMPUTED = {"lpips": "needs LPIPS network weights (not shipped, never downloaded)",
                "fid": "needs Inception weights (not shipped, never downloaded)",
                "clip_score": "needs CLIP weights (not shipped, never downloaded)"}


@dataclass
class EvaluateConfig:
    """pred / reference: video folders; mask / sdi_mask: mask folders or animation folders (None:
    from a guidance/ folder when present); secondary_motion: compute the optical-flow figure."""

    pred: str = ""
    reference: str = ""
    mask: str | None = None
    sdi_mask: str | None = None
    secondary_motion: bool = True


def frames_folder(folder: str | Path) -> Path:
    """The folder holding the PNG frames of a video folder (``frames/`` inside, or the folder itself)."""
    p = Path(folder)
    if not p.is_dir():
        raise InputError(f"video folder '{p}' does not exist")
    if (p / "frames").is_dir():
        return p / "frames"
    if any(p.glob("*.png")):
        return p
    raise InputError(f"'{p}' holds no PNG frames and no frames/ folder; give a frames folder or an animation folder")


def read_video(folder: str | Path, names: list[str] | None = None) -> tuple[np.ndarray, list[str]]:
    """(F, H, W, 3) uint8 frames (RGBA composited on white) and their file names, sorted."""
    src = frames_folder(folder)
    names = names or sorted(p.name for p in src.glob("*.png"))
    out = []
    for n in names:
        path = src / n
        if not path.is_file():
            raise InputError(f"'{path}' is missing: the videos must have the same frame names")
        img = read_image(path, what="video frame")
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        if img.shape[2] == 4:
            a = img[..., 3:4].astype(np.float32) / 255.0
            img = np.rint(img[..., :3] * a + 255.0 * (1.0 - a)).astype(np.uint8)
        out.append(img)
    shapes = {f.shape for f in out}
    if len(shapes) != 1:
        raise InputError(f"frames of '{src}' differ in size {sorted(shapes)}")
    return np.stack(out), list(names)


def _mask_folder(given: str | None, sub: str, candidates: list[Path]) -> Path | None:
    if given is not None:
        p = Path(given)
        if (p / "guidance" / sub).is_dir():
            return p / "guidance" / sub
        if not p.is_dir():
            raise InputError(f"mask folder '{p}' does not exist")
        return p
    for c in candidates:
        if (c / "guidance" / sub).is_dir():
            return c / "guidance" / sub
    return None


def read_masks(folder: Path, names: list[str], shape: tuple[int, int]) -> np.ndarray:
    """(F, H, W) bool masks (PNG > 127) with the frames' names; sizes must match the frames'."""
    from rig2wave.io.files import read_mask

    out = []
    for n in names:
        p = folder / n
        if not p.is_file():
            raise InputError(f"mask '{p}' is missing; the mask folder needs one PNG per frame, with the frames' names")
        m = read_mask(p, what="evaluation mask")
        if m.shape != shape:
            raise InputError(f"mask '{p}' is {m.shape[1]}x{m.shape[0]}, the frames {shape[1]}x{shape[0]}")
        out.append(m)
    return np.stack(out)


def evaluate(cfg: EvaluateConfig) -> dict[str, Any]:
    """Compute the report (see the module docstring)."""
    pred, names = read_video(cfg.pred)
    ref_names = sorted(p.name for p in frames_folder(cfg.reference).glob("*.png"))
    if ref_names != names:
        raise InputError(f"prediction '{cfg.pred}' has {len(names)} frames, reference '{cfg.reference}' {len(ref_names)} "
                         f"(or other names); evaluate videos of the same frames (first differing: "
                         f"{next((a, b) for a, b in zip(names + [None], ref_names + [None]) if a != b)})")
    ref, _ = read_video(cfg.reference, names)
    if pred.shape != ref.shape:
        raise InputError(f"prediction frames are {pred.shape[2]}x{pred.shape[1]}, reference {ref.shape[2]}x{ref.shape[1]}; "
                         f"render both at one size (nothing is resampled)")
    roots = [Path(cfg.reference), Path(cfg.pred)]
    mask_dir = _mask_folder(cfg.mask, "silhouette", roots)
    sdi_dir = _mask_folder(cfg.sdi_mask, "mask", roots)
    shape = pred.shape[1:3]
    mask = read_masks(mask_dir, names, shape) if mask_dir is not None else None
    sdi = read_masks(sdi_dir, names, shape) if sdi_dir is not None else None

    per_frame: dict[str, list[float]] = {"psnr": [], "ssim": []}
    if mask is not None:
        per_frame.update(psnr_masked=[], ssim_masked=[])
    for f in range(len(names)):
        per_frame["psnr"].append(M.psnr(pred[f], ref[f]))
        per_frame["ssim"].append(M.ssim(pred[f], ref[f]))
        if mask is not None:
            per_frame["psnr_masked"].append(M.psnr(pred[f], ref[f], mask[f]) if mask[f].any() else float("nan"))
            per_frame["ssim_masked"].append(M.ssim(pred[f], ref[f], mask[f]) if mask[f].any() else float("nan"))
    metrics: dict[str, Any] = {k: float(np.nanmean(v)) for k, v in per_frame.items()}
    if len(names) >= 2:
        metrics["flicker_pred"] = M.flicker(pred, mask)
        metrics["flicker_reference"] = M.flicker(ref, mask)
        if cfg.secondary_motion and sdi is not None and sdi[:-1].any():
            for label, video in (("pred", pred), ("reference", ref)):
                for k, v in M.secondary_motion(video, sdi, mask).items():
                    metrics[f"secondary_{k}_{label}"] = v
    return {"format_version": FORMAT_VERSION, "pred": str(cfg.pred), "reference": str(cfg.reference),
            "mask": None if mask_dir is None else str(mask_dir), "sdi_mask": None if sdi_dir is None else str(sdi_dir),
            "num_frames": len(names), "size": [int(shape[1]), int(shape[0])], "metrics": metrics,
            "per_frame": per_frame, "not_computed": NOT_COMPUTED}


def format_table(report: dict[str, Any]) -> str:
    """The report's metrics as an aligned text table (prediction vs reference where both exist)."""
    m = report["metrics"]
    rows = []
    done = set()
    for k, v in m.items():
        if k in done:
            continue
        if k.endswith("_pred"):
            base = k[: -len("_pred")]
            other = m.get(f"{base}_reference")
            rows.append((base, f"{v:.4f}", "" if other is None else f"{other:.4f}"))
            done |= {k, f"{base}_reference"}
        elif not k.endswith("_reference"):
            rows.append((k, f"{v:.4f}", ""))
            done.add(k)
    w = max(len(r[0]) for r in rows)
    lines = [f"{report['num_frames']} frames, {report['size'][0]}x{report['size'][1]}",
             f"{'metric':{w}s}  {'prediction':>12s}  {'reference':>12s}"]
    lines += [f"{a:{w}s}  {b:>12s}  {c:>12s}" for a, b, c in rows]
    return "\n".join(lines)
