"""``rig2wave evaluate RUN --reference REF``: the metrics of one method's output (one clip or a folder of clips).

A **clip** is a folder of PNG frames, or an animation / refine folder holding ``frames/``
(docs/conventions.md); ``OUT/guidance/coarse`` (the coarse render) is a clip too. A **dataset** is a folder
whose sub-folders are clips. The clip's ``guidance/`` folder is found in it or up to two levels above it.

The **reference** decides what is compared (``against``):

- ``image`` (the paper's protocol: "between the generated frames and the reference images"): every frame is
  compared with one reference image, by default the clip's own ``guidance/ref/image.png`` (the drawing in the
  animation's framing, mask ``guidance/ref/mask.png``); or an image file; or, for a dataset, ``REF/<clip>.png``
  or ``REF/<clip>/`` per clip. PSNR/SSIM are not computed (the poses differ).
- ``video``: a reference video folder with the same frame names and size (nothing is resampled): every
  figure is per frame pair, FID between the two frame sets.

Figures (``metrics``), means over frames unless said:

- ``lpips`` (AlexNet LPIPS v0.1, lower = closer), ``lpips_masked`` (its spatial map inside the character:
  frame silhouette ∪ reference silhouette);
- ``clip_similarity`` (cosine of OpenCLIP image embeddings, 1 = same), ``clip_similarity_masked`` (each image
  on white outside its own silhouette, cropped to the character's square box);
- ``fid`` over the clip's frames against the reference frames (video) or the reference image (a one-image set
  has covariance 0, see ``rig2wave.evaluation.fid``); a dataset's ``fid`` is over all its frames against all its
  references (the distinct reference images, or all reference frames);
- ``psnr``/``ssim`` (+ ``_masked``; video only), ``flicker_pred``/``flicker_reference`` (mean |x_{f+1} - x_f|
  inside the silhouette) and ``secondary_*`` (optical flow inside the SDI mask; see metrics.py).

The learned metrics need their networks (``rig2wave.evaluation.models``, local files only); without them they
are listed in ``not_computed`` with the reason. Values that are not finite (PSNR of identical frames is inf, a
mean over no pixels is NaN) are written as JSON ``null`` and listed in ``null_values``, so the JSON is strict.
Memory: a clip is read ``chunk_frames`` frames at a time and the networks see ``batch_size`` frames at a time,
so a long video needs no more memory than a short one (plus 2048 float64 FID features per frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig2wave import FORMAT_VERSION
from rig2wave.errors import ConfigError, InputError
from rig2wave.evaluation import metrics as M
from rig2wave.evaluation.deep import DeepConfig
from rig2wave.io.files import read_image

LEARNED = ("lpips", "fid", "clip")
AGAINST = ("auto", "image", "video")
NO_WEIGHTS = {"lpips": "needs the LPIPS networks: pass --metric-weights DIR with alex.pth and alexnet-owt-7be5be79.pth",
              "fid": "needs the FID Inception: pass --metric-weights DIR with pt_inception-2015-12-05-6726825d.pth",
              "clip": "needs OpenCLIP: pass --metric-weights DIR with open_clip_pytorch_model.bin (or --clip-weights)"}


@dataclass
class EvaluateConfig:
    """pred: a clip or a dataset folder; reference: a video folder, an image file, a dataset of references, or
    None (each clip's guidance/ref/image.png); against: auto (image file or image-only folder -> image, video
    folder -> video), image or video; mask / sdi_mask: mask folders or animation folders (None: from
    guidance/); secondary_motion: the optical-flow figure; metrics: the learned metrics to compute when their
    networks are given; masked: also the character-masked LPIPS / CLIP; deep: device, dtype, batch size;
    chunk_frames: frames read into memory at a time (long videos)."""

    pred: str = ""
    reference: str | None = None
    against: str = "auto"
    mask: str | None = None
    sdi_mask: str | None = None
    secondary_motion: bool = True
    metrics: tuple[str, ...] = LEARNED
    masked: bool = True
    deep: DeepConfig = field(default_factory=DeepConfig)
    chunk_frames: int = 32

    def validate(self) -> None:
        from rig2wave.config import check_range

        check_range("EvaluateConfig", "chunk_frames", self.chunk_frames, 2, 100_000)
        if self.against not in AGAINST:
            raise ConfigError(f"EvaluateConfig.against = {self.against!r}; choose one of {', '.join(AGAINST)}")
        bad = [m for m in self.metrics if m not in LEARNED]
        if bad:
            raise ConfigError(f"EvaluateConfig.metrics has {bad}; choose among {', '.join(LEARNED)}")
        self.deep.validate()


# ------------------------------------------------------------------------------------------------ reading
def is_video_folder(p: Path) -> bool:
    return p.is_dir() and ((p / "frames").is_dir() or any(p.glob("*.png")))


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


def frame_names(folder: str | Path) -> list[str]:
    return sorted(p.name for p in frames_folder(folder).glob("*.png"))


def _rgb(img: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: grey repeated, RGBA composited on white."""
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.shape[2] == 4:
        a = img[..., 3:4].astype(np.float32) / 255.0
        img = np.rint(img[..., :3] * a + 255.0 * (1.0 - a)).astype(np.uint8)
    return img[..., :3]


def read_video(folder: str | Path, names: list[str] | None = None) -> tuple[np.ndarray, list[str]]:
    """(F, H, W, 3) uint8 frames (RGBA composited on white) and their file names, sorted."""
    src = frames_folder(folder)
    names = names or sorted(p.name for p in src.glob("*.png"))
    out = []
    for n in names:
        path = src / n
        if not path.is_file():
            raise InputError(f"'{path}' is missing: the videos must have the same frame names")
        out.append(_rgb(read_image(path, what="video frame")))
    shapes = {f.shape for f in out}
    if len(shapes) != 1:
        raise InputError(f"frames of '{src}' differ in size {sorted(shapes)}")
    return np.stack(out), list(names)


def _mask_folder(given: str | None, sub: str, candidates: list[Path | None]) -> Path | None:
    if given is not None:
        p = Path(given)
        if (p / "guidance" / sub).is_dir():
            return p / "guidance" / sub
        if not p.is_dir():
            raise InputError(f"mask folder '{p}' does not exist")
        return p
    for c in candidates:
        if c is not None and (c / "guidance" / sub).is_dir():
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


def guidance_root(p: Path) -> Path | None:
    """The animation folder whose ``guidance/`` belongs to clip folder ``p`` (itself or up to 2 levels up)."""
    for c in (p, p.parent, p.parent.parent):
        if (c / "guidance").is_dir():
            return c
    return None


@dataclass
class Clip:
    name: str
    path: Path
    names: list[str]
    root: Path | None  # the animation folder holding guidance/


@dataclass
class ImageRef:
    path: Path
    mask: Path | None


def find_clips(run: str | Path) -> tuple[list[Clip], bool]:
    """The clips of a run folder and whether it is a dataset (a folder of clip folders)."""
    p = Path(run)
    if not p.is_dir():
        raise InputError(f"run folder '{p}' does not exist; give a clip (PNG frames or an animation folder) or a "
                         "folder of clips")
    if is_video_folder(p):
        return [Clip(p.name, p, frame_names(p), guidance_root(p))], False
    subs = sorted(d for d in p.iterdir() if is_video_folder(d))
    if not subs:
        raise InputError(f"'{p}' holds no PNG frames, no frames/ folder and no clip folders; give a clip or a "
                         "folder of clips")
    return [Clip(d.name, d, frame_names(d), guidance_root(d)) for d in subs], True


def _own_ref_image(root: Path | None, where: str) -> ImageRef:
    img = None if root is None else root / "guidance" / "ref" / "image.png"
    if img is None or not img.is_file():
        raise InputError(f"{where} has no guidance/ref/image.png to compare with; pass --reference IMAGE or a "
                         "reference video folder")
    mask = img.parent / "mask.png"
    return ImageRef(img, mask if mask.is_file() else None)


def resolve_reference(clip: Clip, reference: str | None, against: str, dataset: bool) -> ImageRef | Clip:
    """The reference of one clip: an ImageRef (image mode) or a Clip (video mode); see the module docstring."""
    if reference is None:
        if against == "video":
            raise InputError("--against video needs --reference VIDEO_DIR")
        return _own_ref_image(clip.root, f"clip '{clip.path}'")
    p = Path(reference)
    per_clip = False
    if dataset and p.is_dir():  # per-clip references first: a folder of <clip>.png images also looks like frames
        per_clip = True
        if (p / f"{clip.name}.png").is_file():
            p = p / f"{clip.name}.png"
        elif (p / clip.name).is_dir():
            p = p / clip.name
        elif is_video_folder(p):
            per_clip = False
        else:
            raise InputError(f"reference folder '{reference}' has neither {clip.name}.png nor {clip.name}/ for clip "
                             f"'{clip.path}'; a dataset's references are named after its clips")
    if p.is_file():
        if against == "video":
            raise InputError(f"--against video needs a video folder, '{p}' is a file")
        mask = p.parent / "mask.png" if p.name == "image.png" else None
        return ImageRef(p, mask if mask is not None and mask.is_file() else None)
    if not p.is_dir():
        raise InputError(f"reference '{p}' does not exist; give an image, a video folder or a folder of references")
    if against == "image" or (against == "auto" and not is_video_folder(p)):
        return _own_ref_image(guidance_root(p), f"reference '{p}'")
    if dataset and not per_clip:
        raise InputError(f"one reference video '{p}' for a dataset of clips; give a folder with one reference per "
                         "clip (REF/<clip>/ or REF/<clip>.png), or a reference image")
    return Clip(p.name, p, frame_names(p), guidance_root(p))


# ------------------------------------------------------------------------------------------------- figures
def _nanmean(v) -> float:
    a = np.asarray(v, dtype=np.float64)
    a = a[np.isfinite(a)] if a.size else a
    return float(a.mean()) if a.size else float("nan")


def _mean_inf_aware(v) -> float:
    """Mean of per-frame PSNRs ignoring NaN (frames with an empty mask); inf if a frame equals its reference."""
    a = np.asarray(v, dtype=np.float64)
    a = a[~np.isnan(a)]
    return float(a.mean()) if a.size else float("nan")


class _Learned:
    """Per-clip learned figures, fed chunk by chunk (the networks see at most batch_size frames at a time)."""

    def __init__(self, deep, cfg: EvaluateConfig, ref: np.ndarray | None, rmask: np.ndarray | None,
                 frame_shape: tuple[int, int]):
        """ref (1, h, w, 3) / rmask (1, h, w) or None: the reference image (image mode), else None (video)."""
        self.deep = deep
        self.cfg = cfg
        self.on = {m: deep is not None and deep.available[m] and m in cfg.metrics for m in LEARNED}
        self.image_mode = ref is not None
        self.resized = False  # the reference image was resampled to the frames' size for LPIPS
        self.per: dict[str, list[float]] = {}
        self.feats: dict[str, list[np.ndarray]] = {"pred": [], "ref": []}
        if not self.image_mode:
            return
        self.ref_lp = ref
        if self.on["lpips"] and ref.shape[1:3] != frame_shape:
            import cv2  # LPIPS compares same-size images: the reference image is resampled to the frames' size

            self.ref_lp = cv2.resize(ref[0], frame_shape[::-1], interpolation=cv2.INTER_AREA)[None]
            self.resized = True
        self.rmask = rmask
        self.lp_mask_ref = rmask if rmask is not None and rmask.shape[1:] == frame_shape else None
        if self.on["clip"]:
            self.e_ref = deep.clip(ref)
            self.e_ref_m = deep.clip(ref, rmask) if cfg.masked and rmask is not None else None
        if self.on["fid"]:
            self.feats["ref"].append(deep.inception(ref))

    def add(self, pred: np.ndarray, pmask: np.ndarray | None, ref: np.ndarray | None = None,
            rmask: np.ndarray | None = None) -> None:
        """One chunk: pred (B, H, W, 3) and its silhouettes; in video mode the paired reference frames."""
        masked, bs = self.cfg.masked, self.cfg.deep.batch_size
        for a in range(0, len(pred), bs):
            b = min(a + bs, len(pred))
            p = pred[a:b]
            pm = None if pmask is None else pmask[a:b]
            if self.image_mode:
                r, rm = np.repeat(self.ref_lp, b - a, axis=0), self.lp_mask_ref
            else:
                r, rm = ref[a:b], None if rmask is None else rmask[a:b]
            if self.on["lpips"]:
                lm = pm if rm is None else (rm if pm is None else pm | rm)  # frame ∪ reference silhouette
                d, dm = self.deep.lpips(p, r, lm if masked else None)
                self.per.setdefault("lpips", []).extend(map(float, d))
                if dm is not None:
                    self.per.setdefault("lpips_masked", []).extend(map(float, dm))
            if self.on["clip"]:
                e = self.deep.clip(p)
                er = self.e_ref if self.image_mode else self.deep.clip(r)
                self.per.setdefault("clip_similarity", []).extend(map(float, (e * er).sum(axis=1)))
                have_ref_mask = self.e_ref_m is not None if self.image_mode else rm is not None
                if masked and pm is not None and have_ref_mask:
                    erm = self.e_ref_m if self.image_mode else self.deep.clip(r, rm)
                    self.per.setdefault("clip_similarity_masked", []).extend(
                        map(float, (self.deep.clip(p, pm) * erm).sum(axis=1)))
            if self.on["fid"]:
                self.feats["pred"].append(self.deep.inception(p))
                if not self.image_mode:
                    self.feats["ref"].append(self.deep.inception(r))

    def result(self) -> tuple[dict[str, list[float]], dict[str, np.ndarray]]:
        """Per-frame lists and the inception features {"pred": (F, D), "ref": (F or 1, D)}."""
        return self.per, {k: np.concatenate(v) for k, v in self.feats.items() if v}


def _not_computed(deep, cfg: EvaluateConfig, image_mode: bool) -> dict[str, str]:
    out = {}
    for m in LEARNED:
        if m not in cfg.metrics:
            out[m] = "not asked for (--metrics)"
        elif deep is None or not deep.available[m]:
            out[m] = NO_WEIGHTS[m]
    if image_mode:
        out["psnr"] = out["ssim"] = "needs a reference video (frame-paired); against a reference image the poses differ"
    return out


def evaluate_clip(clip: Clip, ref: ImageRef | Clip, cfg: EvaluateConfig, deep=None) -> tuple[dict[str, Any], dict]:
    """One clip's report and its FID features ({"pred": (F, D), "ref": (N, D)}, empty without the network).
    The clip is read ``chunk_frames`` frames at a time (pairs across chunks share one frame), so memory does
    not grow with its length."""
    from rig2wave.io.files import read_mask

    image_mode = isinstance(ref, ImageRef)
    names = clip.names
    shape = _rgb(read_image(frames_folder(clip.path) / names[0], what="video frame")).shape[:2]
    ref_img = rmask = None
    if image_mode:
        ref_img = _rgb(read_image(ref.path, what="reference image"))[None]
        roots = [clip.root]
        if ref.mask is not None:
            rmask = read_mask(ref.mask, what="reference mask")[None]
            if rmask.shape[1:] != ref_img.shape[1:3]:
                raise InputError(f"reference mask '{ref.mask}' is {rmask.shape[2]}x{rmask.shape[1]}, the image "
                                 f"{ref_img.shape[2]}x{ref_img.shape[1]}")
    else:
        if ref.names != names:
            first = next((a, b) for a, b in zip(names + [None], ref.names + [None]) if a != b)
            raise InputError(f"prediction '{clip.path}' has {len(names)} frames, reference '{ref.path}' "
                             f"{len(ref.names)} (or other names); evaluate videos of the same frames (first "
                             f"differing: {first})")
        roots = [ref.root, clip.root]
    mask_dir = _mask_folder(cfg.mask, "silhouette", roots)
    sdi_dir = _mask_folder(cfg.sdi_mask, "mask", roots)
    learned = _Learned(deep, cfg, ref_img, rmask, shape)
    per_frame: dict[str, list[float]] = {}
    flick = {"pred": [0.0, 0], "reference": [0.0, 0]}
    motion: dict[str, list[dict[str, np.ndarray]]] = {"pred": [], "reference": []}
    prev = None  # (pred, ref, mask, sdi) of the previous chunk's last frame
    for a in range(0, len(names), cfg.chunk_frames):
        chunk = names[a:a + cfg.chunk_frames]
        pred, _ = read_video(clip.path, chunk)
        if pred.shape[1:3] != shape:
            raise InputError(f"frames of '{clip.path}' differ in size: {chunk[0]} is {pred.shape[2]}x{pred.shape[1]}, "
                             f"{names[0]} {shape[1]}x{shape[0]}")
        vref = None
        if not image_mode:
            vref, _ = read_video(ref.path, chunk)
            if vref.shape != pred.shape:
                raise InputError(f"prediction frames are {pred.shape[2]}x{pred.shape[1]}, reference "
                                 f"{vref.shape[2]}x{vref.shape[1]}; render both at one size (nothing is resampled)")
        mask = read_masks(mask_dir, chunk, shape) if mask_dir is not None else None
        sdi = read_masks(sdi_dir, chunk, shape) if sdi_dir is not None else None
        if vref is not None:
            for k in ("psnr", "ssim") + (("psnr_masked", "ssim_masked") if mask is not None else ()):
                per_frame.setdefault(k, [])
            for f in range(len(chunk)):
                per_frame["psnr"].append(M.psnr(pred[f], vref[f]))
                per_frame["ssim"].append(M.ssim(pred[f], vref[f]))
                if mask is not None:
                    inside = mask[f].any()
                    per_frame["psnr_masked"].append(M.psnr(pred[f], vref[f], mask[f]) if inside else float("nan"))
                    per_frame["ssim_masked"].append(M.ssim(pred[f], vref[f], mask[f]) if inside else float("nan"))
        learned.add(pred, mask, vref, mask)  # video mode: one silhouette per frame pair
        cur = (pred, vref, mask, sdi)
        if prev is not None:  # prepend the previous chunk's last frame: every consecutive pair counts once
            cur = tuple(None if c is None else np.concatenate([p[None], c]) for p, c in zip(prev, cur))
        if len(cur[0]) >= 2:
            for label, video in (("pred", cur[0]), ("reference", cur[1])):
                if video is None:
                    continue
                t = M.flicker_terms(video, cur[2])
                flick[label][0] += t[0]
                flick[label][1] += t[1]
                if cfg.secondary_motion and cur[3] is not None:
                    motion[label].append(M.secondary_motion_terms(video, cur[3], cur[2]))
        prev = tuple(None if c is None else c[-1] for c in (pred, vref, mask, sdi))
    per, feats = learned.result()
    per_frame.update(per)
    metrics: dict[str, Any] = {k: (_mean_inf_aware(v) if k.startswith("psnr") else _nanmean(v))
                               for k, v in per_frame.items()}
    if "pred" in feats:
        from rig2wave.evaluation.fid import fid_from_features

        metrics["fid"] = fid_from_features(feats["pred"], feats["ref"])
    if len(names) >= 2:
        for label in ("pred",) if image_mode else ("pred", "reference"):
            total, count = flick[label]
            metrics[f"flicker_{label}"] = total / count if count else float("nan")
        for label, terms in motion.items():
            if terms:
                joined = {k: np.concatenate([t[k] for t in terms]) for k in terms[0]}
                if joined["count"].sum() > 0:
                    for k, v in M.reduce_secondary_motion(joined, mask_dir is not None).items():
                        metrics[f"secondary_{k}_{label}"] = v
    report = {"format_version": FORMAT_VERSION, "pred": str(clip.path),
              "reference": str(ref.path), "against": "image" if image_mode else "video",
              "mask": None if mask_dir is None else str(mask_dir), "sdi_mask": None if sdi_dir is None else str(sdi_dir),
              "reference_mask": str(ref.mask) if image_mode and ref.mask is not None else None,
              "reference_resized_for_lpips": learned.resized,
              "num_frames": len(names), "size": [int(shape[1]), int(shape[0])], "metrics": metrics,
              "per_frame": per_frame, "not_computed": _not_computed(deep, cfg, image_mode)}
    return report, feats


def evaluate(cfg: EvaluateConfig, deep=None) -> dict[str, Any]:
    """The report of one run (see the module docstring): a clip's report, or for a dataset the dataset-level
    ``metrics`` (frame-weighted means; FID over all frames; flicker / secondary motion: means over clips) with
    the per-clip reports under ``clips``. ``deep``: a ``DeepMetrics`` (None: learned metrics not computed)."""
    import time

    cfg.validate()
    t0, c0 = time.perf_counter(), time.process_time()
    clips, dataset = find_clips(cfg.pred)
    reports, feats_all, refs_seen = [], {"pred": [], "ref": []}, {}
    for clip in clips:
        ref = resolve_reference(clip, cfg.reference, cfg.against, dataset)
        rep, feats = evaluate_clip(clip, ref, cfg, deep)
        reports.append(rep)
        if "pred" in feats:
            feats_all["pred"].append(feats["pred"])
            key = str(Path(ref.path).resolve())
            if isinstance(ref, ImageRef):
                refs_seen.setdefault(key, feats["ref"])  # each distinct reference image once
            else:
                feats_all["ref"].append(feats["ref"])
    extra = {"networks": None if deep is None else deep.describe(),
             "seconds": {"wall": round(time.perf_counter() - t0, 3), "cpu": round(time.process_time() - c0, 3)}}
    if not dataset:
        return json_safe({**reports[0], **extra})
    metrics: dict[str, Any] = {}
    keys = [k for k in reports[0]["per_frame"]]
    for k in keys:
        vals = [v for r in reports for v in r["per_frame"].get(k, [])]
        metrics[k] = _mean_inf_aware(vals) if k.startswith("psnr") else _nanmean(vals)
    if feats_all["pred"]:
        from rig2wave.evaluation.fid import fid_from_features

        ref_feats = feats_all["ref"] or list(refs_seen.values())
        metrics["fid"] = fid_from_features(np.concatenate(feats_all["pred"]), np.concatenate(ref_feats))
    for k in sorted({k for r in reports for k in r["metrics"] if k.startswith(("flicker", "secondary"))}):
        metrics[k] = _nanmean([r["metrics"][k] for r in reports if k in r["metrics"]])
    out = {"format_version": FORMAT_VERSION, "pred": str(cfg.pred), "reference": cfg.reference,
           "against": reports[0]["against"], "num_clips": len(reports),
           "num_frames": int(sum(r["num_frames"] for r in reports)), "metrics": metrics,
           "not_computed": reports[0]["not_computed"], **extra, "clips": reports}
    return json_safe(out)


# ------------------------------------------------------------------------------------------ strict JSON
def json_safe(report: dict[str, Any]) -> dict[str, Any]:
    """``report`` with every non-finite float replaced by None and listed in ``null_values`` (path -> what it
    was, per-frame lists summarised), so ``json.dumps(..., allow_nan=False)`` accepts it."""
    nulls: dict[str, str] = dict(report.get("null_values", {}))

    def clean(obj, path):
        if isinstance(obj, float) or isinstance(obj, np.floating):
            if math.isfinite(obj):
                return float(obj)
            nulls[path] = "inf" if obj > 0 else ("-inf" if obj < 0 else "nan")
            return None
        if isinstance(obj, dict):
            return {k: clean(v, f"{path}.{k}" if path else str(k)) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)):
            if obj and all(isinstance(v, (float, np.floating)) for v in obj):
                bad = [v for v in obj if not math.isfinite(v)]
                if bad:
                    n_inf = sum(1 for v in bad if v == float("inf"))
                    nulls[path] = f"{len(bad)} of {len(obj)} values not finite ({n_inf} inf, {len(bad) - n_inf} nan)"
                return [float(v) if math.isfinite(v) else None for v in obj]
            return [clean(v, f"{path}[{i}]") for i, v in enumerate(obj)]
        return obj

    out = clean({k: v for k, v in report.items() if k != "null_values"}, "")
    out["null_values"] = nulls
    if nulls:
        out["null_note"] = ("null = not finite: inf is the PSNR of identical frames, nan a mean over no pixels or "
                            "frames (e.g. an empty mask)")
    return out


def format_table(report: dict[str, Any]) -> str:
    """The report's metrics as an aligned text table (prediction vs reference where both exist)."""
    m = report["metrics"]
    rows = []
    done = set()

    def fmt(v):
        return "null" if v is None else f"{v:.4f}"

    for k, v in m.items():
        if k in done:
            continue
        if k.endswith("_pred"):
            base = k[: -len("_pred")]
            other = m.get(f"{base}_reference", "")
            rows.append((base, fmt(v), "" if other == "" else fmt(other)))
            done |= {k, f"{base}_reference"}
        elif not k.endswith("_reference"):
            rows.append((k, fmt(v), ""))
            done.add(k)
    for k, why in report.get("not_computed", {}).items():
        rows.append((k, "-", why))
    w = max([len(r[0]) for r in rows] + [6])
    size = f", {report['size'][0]}x{report['size'][1]}" if "size" in report else f", {report.get('num_clips')} clips"
    lines = [f"{report['num_frames']} frames{size}, against the reference {report.get('against', 'video')}",
             f"{'metric':{w}s}  {'prediction':>12s}  {'reference':>12s}"]
    lines += [f"{a:{w}s}  {b:>12s}  {c:>12s}" for a, b, c in rows]
    return "\n".join(lines)
