"""``refine``: the animation folder's guidance sequences -> SDI-refined frames and video.

Reads ``guidance/`` as written by ``rig2wave animate`` (docs/conventions.md), resizes it to the model size
(the paper stretches 512 x 512 to 512 wide x 768 high; masks and pose maps with nearest, as the released
loader does, so the pose colours stay the palette's; images bilinear), encodes the
references with CLIP and the VAE, and samples the video window by window (:mod:`rig2wave.diffusion.windows`)
with the SDI sampler (:mod:`rig2wave.diffusion.sdi`). Frames whose latents are final are decoded (VAE, in
chunks of frames), resized back to the guidance size and streamed to disk, so memory does not grow with the
video length.

Model mask: ``M = SDI ∪ background`` (``mask_background``, default, as the released training code marks the
background for regeneration) or ``M = SDI`` alone. M = 1 regenerate; PNG masks are never inverted.

Long videos: for every window after the first, frames it shares with an earlier window are conditioned on
that window's C_inpainted: their coarse input becomes C_inpainted and their mask 0 (known frames), so the
Poisson step keeps them and the windows agree on the shared coarse content (the noise prior of those frames
is encoded from C_inpainted too). The VAE encodes with the posterior mean (deterministic; the released code
samples).

Output folder (default ``ANIMATION_DIR/refined``), written atomically::

    frames/0000.png       refined frames at the guidance size
    video.mp4             the same as a video (guidance fps)
    inpainted/0000.png    C_inpainted (variant bld_rs_rd), at the guidance size
    preview.png           a few frames: coarse C / C_inpainted / refined, one row each
    preview_x0/wNN/SS_stage_tTTT.png   decoded clean estimate of every step (--preview-x0), frames side by side
    run.json              config, seed, windows, UNet forward counts, tau values, timings
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig2wave.config import check_range, to_dict, validate
from rig2wave.diffusion.sdi import VARIANTS, Reference, SDIConfig, SDIInputs, sample_sdi
from rig2wave.diffusion.windows import OverlapAverager, plan_windows
from rig2wave.errors import ConfigError, InputError, WeightsError, require
from rig2wave.io.files import (atomic_dir, check_out_dir, check_writable_dir, read_image, read_mask, write_image,
                               write_run_json)
from rig2wave.runtime import Timings, info, progress, run_record

torch = require("torch", "diffusion")

DTYPES = {"fp32": torch.float32, "fp16": torch.float16, "bf16": torch.bfloat16}


@dataclass
class RefineConfig:
    """Settings of ``rig2wave refine``; ``model_size`` is (W, H) pixels, multiples of 64."""

    sdi: SDIConfig = field(default_factory=SDIConfig)
    context: int = 16  # frames per window
    overlap: int = 4  # frames shared by consecutive windows
    model_size: tuple[int, int] = (512, 768)
    mask_background: bool = True  # model mask M = SDI ∪ background
    device: str = "cpu"
    dtype: str = "fp32"  # UNet/VAE precision: fp32 | fp16 | bf16
    vae_chunk: int = 4  # frames per VAE encode/decode call
    offload: bool = False  # keep CLIP/VAE on the CPU while the UNets run (GPU only)
    preview_x0: bool = False  # save the decoded clean estimate of every step

    def validate(self) -> None:
        if len(self.model_size) != 2 or any(int(s) % 64 or int(s) < 64 for s in self.model_size):
            raise ConfigError(f"refine.model_size = {tuple(self.model_size)}; give W, H as multiples of 64 "
                              f"(the paper uses 512 768)")
        if self.dtype not in DTYPES:
            raise ConfigError(f"refine.dtype = {self.dtype!r}; choose one of {sorted(DTYPES)}")
        check_range("refine", "vae_chunk", self.vae_chunk, 1)
        plan_windows(max(self.context, 1), self.context, self.overlap)  # checks context / overlap
        if not (self.device == "cpu" or self.device.startswith(("cuda", "mps"))):
            raise ConfigError(f"refine.device = {self.device!r}; use cpu, cuda or cuda:N")


# ------------------------------------------------------------------------------------------ guidance
class Guidance:
    """Lazy reader of an animation folder's ``guidance/`` (docs/conventions.md)."""

    SEQUENCES = ("coarse", "mask", "pose", "silhouette")
    REFS = ("image.png", "image_nc.png", "pose.png")

    def __init__(self, animation_dir: str | Path) -> None:
        self.root = Path(animation_dir)
        g = self.root / "guidance"
        meta_path = g / "meta.json"
        if not meta_path.is_file():
            raise InputError(f"'{meta_path}' does not exist; '{self.root}' is not an animation folder. "
                             f"Make one with: rig2wave animate ... --out {self.root}")
        try:
            self.meta = json.loads(meta_path.read_text())
            self.num_frames = int(self.meta["num_frames"])
            self.fps = float(self.meta["fps"])
            self.size = tuple(int(v) for v in self.meta["size"])  # (W, H)
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"'{meta_path}' is not a valid guidance meta.json ({exc!r}); re-run rig2wave animate") from None
        self.background = tuple(self.meta.get("background", (255, 255, 255)))
        missing = [str(g / s / f"{f:04d}.png") for s in self.SEQUENCES for f in range(self.num_frames)
                   if not (g / s / f"{f:04d}.png").is_file()]
        missing += [str(g / "ref" / r) for r in self.REFS if not (g / "ref" / r).is_file()]
        if missing:
            raise InputError(f"the guidance folder '{g}' is incomplete: {len(missing)} file(s) missing, e.g. "
                             f"{missing[:3]}; re-run rig2wave animate")

    def _path(self, seq: str, f: int) -> Path:
        return self.root / "guidance" / seq / f"{f:04d}.png"

    def _rgb(self, path: Path) -> np.ndarray:
        img = read_image(path, what="guidance image")
        if img.ndim == 2:
            return np.repeat(img[..., None], 3, axis=2)
        if img.shape[2] == 4:  # composite on the guidance background
            a = img[..., 3:4].astype(np.float32) / 255.0
            bg = np.asarray(self.background, np.float32)
            return np.rint(img[..., :3] * a + bg * (1.0 - a)).astype(np.uint8)
        return img

    def _check(self, img: np.ndarray, path: Path) -> np.ndarray:
        if (img.shape[1], img.shape[0]) != self.size:
            raise InputError(f"'{path}' is {img.shape[1]}x{img.shape[0]} pixels but meta.json says "
                             f"{self.size[0]}x{self.size[1]}; re-run rig2wave animate")
        return img

    def frames(self, seq: str, start: int, stop: int) -> np.ndarray:
        """(F, H, W, 3) uint8 for coarse / pose; (F, H, W) bool for mask / silhouette."""
        out = []
        for f in range(start, stop):
            p = self._path(seq, f)
            if seq in ("mask", "silhouette"):
                out.append(self._check(read_mask(p, what=f"guidance {seq}"), p))
            else:
                out.append(self._check(self._rgb(p), p))
        return np.stack(out)

    def ref(self, name: str) -> np.ndarray:
        p = self.root / "guidance" / "ref" / name
        return self._check(self._rgb(p), p)


def resize(img: np.ndarray, size: tuple[int, int], nearest: bool = False) -> np.ndarray:
    """Resize (H, W[, C]) to ``size`` = (W, H): nearest for masks, area when shrinking, else bilinear."""
    import cv2

    if (img.shape[1], img.shape[0]) == tuple(size):
        return img
    if nearest:
        interp = cv2.INTER_NEAREST
    elif size[0] * size[1] < img.shape[0] * img.shape[1]:
        interp = cv2.INTER_AREA
    else:
        interp = cv2.INTER_LINEAR
    src = img.astype(np.uint8) if img.dtype == np.bool_ else img
    out = cv2.resize(src, tuple(int(s) for s in size), interpolation=interp)
    return out.astype(bool) if img.dtype == np.bool_ else out


def model_mask(sdi: np.ndarray, silhouette: np.ndarray, mask_background: bool) -> np.ndarray:
    """M (F, H, W) bool, True = regenerate: the SDI region, plus the background when ``mask_background``."""
    return sdi | ~silhouette if mask_background else sdi.copy()


def _video(frames_u8: np.ndarray, device) -> "torch.Tensor":
    """(F, H, W, 3) uint8 -> (1, 3, F, H, W) float32 in [0, 1]."""
    return torch.from_numpy(frames_u8).to(device).permute(3, 0, 1, 2)[None].float() / 255.0


def _to_u8(x: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)


# ------------------------------------------------------------------------------------------ models
class _Cast:
    """Run a denoiser in ``dtype``: tensor inputs are cast, the output comes back as float32."""

    def __init__(self, model, dtype) -> None:
        self.model, self.dtype = model, dtype

    def __call__(self, x, t, **cond):
        cond = {k: (v.to(self.dtype) if v is not None and v.is_floating_point() else v) for k, v in cond.items()}
        return self.model(x.to(self.dtype), t, **cond).float()


class _Codec:
    """VAE + CLIP with optional CPU offload: ``encode`` (1, 3, F, H, W) [0, 1] -> (1, 4, F, h, w) latents,
    ``decode`` latents -> (F, H, W, 3) float in [0, 1], ``clip`` (1, 3, H, W) [0, 1] -> (1, 1, 1024)."""

    def __init__(self, models, device, offload: bool, chunk: int) -> None:
        self.vae, self.encode_image = models.vae, models.encode_image
        self.device, self.offload, self.chunk = torch.device(device), offload, chunk
        self.home = torch.device("cpu") if offload else self.device
        if offload:  # CLIP runs on the CPU (two images per run); the VAE visits the GPU only to encode/decode
            for module in (self.vae, getattr(models, "clip", None)):
                if hasattr(module, "to"):
                    module.to("cpu")

    def _vae_on(self, dev):
        if hasattr(self.vae, "to"):
            self.vae.to(dev)

    @torch.no_grad()
    def encode(self, video: "torch.Tensor") -> "torch.Tensor":
        self._vae_on(self.device)
        try:
            z = self.vae.encode_video(video.to(self.device) * 2.0 - 1.0, chunk=self.chunk)
        finally:
            self._vae_on(self.home)
        return z.float().to(self.device)

    @torch.no_grad()
    def decode(self, z: "torch.Tensor") -> np.ndarray:
        self._vae_on(self.device)
        try:
            x = self.vae.decode_video(z.to(self.device), chunk=self.chunk)
        finally:
            self._vae_on(self.home)
        x = ((x.float() + 1.0) / 2.0).clamp(0.0, 1.0)
        return x[0].permute(1, 2, 3, 0).cpu().numpy()

    @torch.no_grad()
    def clip(self, image: "torch.Tensor") -> "torch.Tensor":
        dev = self.home
        return self.encode_image(image.to(dev)).float().to(self.device)


def load_models(weights_dir: str | Path | None, device: str, dtype: str):
    """D's loader (``rig2wave.diffusion.weights.load_models``), with a clear error for a missing folder."""
    if weights_dir is None:
        raise WeightsError("no weights folder given; pass --weights DIR")
    weights_dir = Path(weights_dir)
    if not weights_dir.is_dir():
        raise WeightsError(f"--weights '{weights_dir}' is not a directory; give the folder holding the model "
                           f"weights (see rig2wave.diffusion.weights for the expected files)")
    from rig2wave.diffusion import weights

    return weights.load_models(weights_dir, device=device, dtype=DTYPES[dtype])


# ------------------------------------------------------------------------------------------ refine
def refine(animation_dir: str | Path, weights_dir: str | Path | None, cfg: RefineConfig | None = None,
           out_dir: str | Path | None = None, seed: int = 0, timings: Timings | None = None,
           models: Any = None) -> Path:
    """Refine the animation in ``animation_dir``; returns the output folder.

    ``models``: an object with ``v_theta, u_theta, vae, encode_image`` (as ``weights.load_models`` returns);
    loaded from ``weights_dir`` when None.
    """
    cfg = validate(cfg or RefineConfig())
    timings = timings or Timings()
    guidance = Guidance(animation_dir)
    out_dir = Path(out_dir) if out_dir is not None else guidance.root / "refined"
    protect = [guidance.root] + ([] if weights_dir is None else [weights_dir])
    check_out_dir(out_dir, protect)  # before the models load: never replace the inputs or foreign files
    check_writable_dir(out_dir.parent)
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"refine.device = {cfg.device!r} but torch sees no CUDA device; use --device cpu")
    device = torch.device(cfg.device)
    W, H = (int(s) for s in cfg.model_size)
    N = guidance.num_frames

    if models is None:
        with timings("load_models"):
            models = load_models(weights_dir, cfg.device, cfg.dtype)
    dt = DTYPES[cfg.dtype]
    v_theta = _Cast(models.v_theta, dt)
    u_theta = _Cast(models.u_theta, dt) if models.u_theta is not None else None
    codec = _Codec(models, device, cfg.offload and device.type != "cpu", cfg.vae_chunk)

    with timings("encode_references"):
        refs = {}
        for key, name in (("ref", "image.png"), ("ref_nc", "image_nc.png")):
            img = _video(resize(guidance.ref(name), (W, H))[None], device)  # (1, 3, 1, H, W)
            refs[key] = Reference(codec.clip(img[:, :, 0]), codec.encode(img))
        P_ref = _video(resize(guidance.ref("pose.png"), (W, H), nearest=True)[None], device)

    windows = plan_windows(N, cfg.context, cfg.overlap)
    generator = torch.Generator().manual_seed(int(seed))
    record_windows = []
    with atomic_dir(out_dir, protect) as stage:
        from rig2wave.io.video import VideoWriter

        (stage / "frames").mkdir()
        video = VideoWriter(stage / "video.mp4", guidance.fps)
        try:
            averager = OverlapAverager()
            inpainted: dict[int, torch.Tensor] = {}  # latest C_inpainted (3, H, W) of frames ahead
            written_inpainted = 0
            for w, (a, b) in enumerate(progress(windows, "refining windows", total=len(windows))):
                next_start = windows[w + 1][0] if w + 1 < len(windows) else None
                with timings("read_guidance"):
                    coarse = _video(np.stack([resize(c, (W, H)) for c in guidance.frames("coarse", a, b)]), device)
                    pose = _video(np.stack([resize(p, (W, H), nearest=True) for p in guidance.frames("pose", a, b)]),
                                  device)
                    sdi_m = np.stack([resize(m, (W, H), nearest=True) for m in guidance.frames("mask", a, b)])
                    sil = np.stack([resize(m, (W, H), nearest=True) for m in guidance.frames("silhouette", a, b)])
                    M = torch.from_numpy(model_mask(sdi_m, sil, cfg.mask_background)).to(device)[None, None].float()
                for k in range(b - a):  # frames shared with an earlier window: known, from its C_inpainted
                    if a + k in inpainted:
                        coarse[0, :, k] = inpainted[a + k]
                        M[0, :, k] = 0.0
                with timings("encode_prior"):
                    prior = codec.encode(coarse) if cfg.sdi.noise_prior_t is not None else None
                inp = SDIInputs(coarse=coarse, mask=M, dwpose=torch.cat([P_ref, pose], dim=2), ref=refs["ref"],
                                ref_nc=refs["ref_nc"], prior=prior)
                on_x0 = _preview_writer(stage / "preview_x0" / f"w{w:02d}", codec, guidance.size) \
                    if cfg.preview_x0 else None
                with torch.no_grad():
                    res = sample_sdi(v_theta, u_theta, inp, cfg.sdi, generator, codec.decode, on_x0, timings)
                record_windows.append({"frames": [a, b], "forwards": res.forwards, "tau2": res.tau2,
                                       "tau1": res.tau1})
                if res.C_inpainted is not None:
                    (stage / "inpainted").mkdir(exist_ok=True)
                    for k in range(b - a):
                        inpainted[a + k] = res.C_inpainted[0, :, k]
                    while written_inpainted < b:
                        k = written_inpainted - a
                        img = res.C_inpainted[0, :, k].permute(1, 2, 0).cpu().numpy()
                        write_image(stage / "inpainted" / f"{written_inpainted:04d}.png",
                                    resize(_to_u8(img), guidance.size))
                        written_inpainted += 1
                    inpainted = {f: c for f, c in inpainted.items() if next_start is not None and f >= next_start}
                done = averager.add(a, list(res.z0[0].unbind(1)), next_start)
                with timings("decode_write"):
                    for i in range(0, len(done), cfg.vae_chunk):
                        part = done[i:i + cfg.vae_chunk]
                        rgb = codec.decode(torch.stack([z for _, z in part], dim=1)[None])
                        for (f, _), img in zip(part, rgb):
                            frame = resize(_to_u8(img), guidance.size)
                            write_image(stage / "frames" / f"{f:04d}.png", frame)
                            video.append(frame)
        except BaseException:
            video.abort()
            raise
        video.close()
        record = run_record("refine", {"refine": to_dict(cfg), "seed": int(seed),
                                       "animation_dir": str(guidance.root),
                                       "weights_dir": None if weights_dir is None else str(weights_dir)},
                            timings, windows=record_windows, num_frames=N,
                            forwards_total=sum(sum(r["forwards"].values()) for r in record_windows),
                            mask="M = SDI ∪ background" if cfg.mask_background else "M = SDI",
                            variant=cfg.sdi.resolved_variant)
        write_image(stage / "preview.png", _preview(stage, guidance))
        write_run_json(stage, record)
    info(f"refined {N} frames -> {out_dir}")
    return out_dir


def _preview(stage: Path, guidance: Guidance, count: int = 4) -> np.ndarray:
    """Up to ``count`` evenly spaced frames; rows: coarse C, C_inpainted (if any), refined."""
    picks = sorted({int(round(f)) for f in np.linspace(0, guidance.num_frames - 1, min(count, guidance.num_frames))})
    rows = [np.concatenate([guidance.frames("coarse", f, f + 1)[0] for f in picks], axis=1)]
    for folder in ("inpainted", "frames"):
        if (stage / folder).is_dir():
            rows.append(np.concatenate([read_image(stage / folder / f"{f:04d}.png", mode="RGB") for f in picks], axis=1))
    return np.concatenate(rows, axis=0)


def _preview_writer(folder: Path, codec: _Codec, size: tuple[int, int]):
    """on_x0 callback: decode the clean estimate and save the window's frames side by side (quarter size)."""
    small = (max(size[0] // 4, 16), max(size[1] // 4, 16))

    def on_x0(stage: str, i: int, t: int, x0) -> None:
        rgb = codec.decode(x0)
        strip = np.concatenate([resize(_to_u8(f), small) for f in rgb], axis=1)
        write_image(folder / f"{i:02d}_{stage}_t{t:03d}.png", strip)

    return on_x0


def replace(cfg: RefineConfig, **changes) -> RefineConfig:
    """A validated copy of ``cfg`` with ``changes`` (keys of RefineConfig or of its ``sdi``)."""
    sdi_keys = {f.name for f in dataclasses.fields(SDIConfig)}
    sdi = dataclasses.replace(cfg.sdi, **{k: v for k, v in changes.items() if k in sdi_keys})
    rest = {k: v for k, v in changes.items() if k not in sdi_keys}
    return validate(dataclasses.replace(cfg, sdi=sdi, **rest))


__all__ = ["RefineConfig", "Guidance", "refine", "replace", "model_mask", "resize", "VARIANTS"]
