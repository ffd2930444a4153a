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
is encoded from C_inpainted too). The VAE encodes with the posterior mean by default (``vae_posterior``;
the released code samples, which ``"sample"`` does from a stream seeded by the run's seed).

Presets: ``RefineConfig()`` is our default, ``RefineConfig.released()`` the released inference entry; the
README lists every difference. Device and memory: models load on the CPU, the estimated peak device memory
(:mod:`rig2wave.diffusion.memory`) is printed and checked, then the models move to ``device``; with
``offload`` only the UNet being called is on the GPU.

Output folder (default ``ANIMATION_DIR/refined``), written atomically::

    frames/0000.png       refined frames at the guidance size
    video.mp4             the same as a video (guidance fps)
    inpainted/0000.png    C_inpainted (variant bld_rs_rd), at the guidance size
    preview.png           a few frames: coarse C / C_inpainted / refined, one row each
    preview_x0/wNN/SS_stage_tTTT.png   decoded clean estimate of every step (--preview-x0), frames side by side
    run.json              config, seed, windows, UNet forward counts, tau values, timings
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig2wave.config import check_range, to_dict, validate
from rig2wave.diffusion.sdi import VARIANTS, Reference, SDIConfig, SDIInputs, sample_sdi
from rig2wave.diffusion.windows import OverlapAverager, plan_windows, select_frames
from rig2wave.errors import ConfigError, InputError, WeightsError, require, shorten
from rig2wave.io.files import (atomic_dir, check_out_dir, check_writable_dir, read_image, read_mask, write_image,
                               write_run_json)
from rig2wave.runtime import Timings, info, progress, run_record

torch = require("torch", "diffusion")

DTYPES = {"fp32": torch.float32, "fp16": torch.float16, "bf16": torch.bfloat16}
RESIZE_MODES = ("nearest", "bilinear")
RESAMPLE_MODES = ("ours", "released")
POSTERIORS = ("mean", "sample")


@dataclass
class RefineConfig:
    """Settings of ``rig2wave refine``; ``model_size`` is (W, H) pixels, multiples of 64."""

    sdi: SDIConfig = field(default_factory=SDIConfig)
    context: int = 16  # frames per window
    overlap: int = 4  # frames shared by consecutive windows
    model_size: tuple[int, int] = (512, 768)
    mask_background: bool = True  # model mask M = SDI ∪ background
    frame_interval: int = 1  # use every n-th guidance frame (released: 2)
    max_frames: int | None = None  # at most this many frames from the start (released: 32); None: all
    pose_resize: str = "nearest"  # pose maps to the model size: nearest (as released) | bilinear
    resample: str = "ours"  # image resizing: "ours" (cv2, CLIP from the model-size reference) | "released" (PIL)
    vae_posterior: str = "mean"  # VAE encoding: "mean" (deterministic) | "sample" (released; seeded)
    output_size: tuple[int, int] | None = None  # (W, H) of the written frames; None: the guidance size
    device: str = "cpu"  # cpu | cuda | cuda:N
    precision: str = "fp32"  # UNets in fp32 | fp16 (CUDA) | bf16, run (and the VAE decode) under autocast
    vae_chunk: int = 1  # frames per VAE encode/decode call (1: frame by frame, the smallest peak)
    offload: bool = False  # GPU: only the UNet being called on the device; CLIP on the CPU; VAE visits
    preview_x0: bool = False  # save the decoded clean estimate of every step

    @classmethod
    def released(cls, **overrides) -> "RefineConfig":
        """The released inference entry (``inference_rigging2waving_entrance`` with configs/inference.yaml):
        alpha 0.8 / beta 0.6, 32 frames in one pass taking every 2nd guidance frame, NEAREST pose/mask
        resizing and PIL-bilinear images, the CLIP input resized straight to 224, cv2.seamlessClone
        Poisson blending, sampled VAE posteriors, frames written at 512x512 (torch bilinear).
        ``overrides``: keys of RefineConfig or of its ``sdi`` (as :func:`replace`)."""
        base = cls(sdi=SDIConfig(alpha=0.8, beta=0.6, poisson="seamless-clone"), context=32, overlap=0,
                   frame_interval=2, max_frames=32, pose_resize="nearest", resample="released",
                   vae_posterior="sample", output_size=(512, 512))
        return replace(base, **overrides)

    def validate(self) -> None:
        check_range("refine", "frame_interval", self.frame_interval, 1)
        if self.max_frames is not None:
            check_range("refine", "max_frames", self.max_frames, 1)
        for name, value, allowed in (("pose_resize", self.pose_resize, RESIZE_MODES),
                                     ("resample", self.resample, RESAMPLE_MODES),
                                     ("vae_posterior", self.vae_posterior, POSTERIORS)):
            if value not in allowed:
                raise ConfigError(f"refine.{name} = {value!r}; choose one of {list(allowed)}")
        if self.output_size is not None and (len(self.output_size) != 2 or any(int(s) < 1 for s in self.output_size)):
            raise ConfigError(f"refine.output_size = {self.output_size!r}; give W, H in pixels (or leave it unset "
                              f"for the guidance size)")
        if len(self.model_size) != 2 or any(int(s) % 64 or int(s) < 64 for s in self.model_size):
            raise ConfigError(f"refine.model_size = {tuple(self.model_size)}; give W, H as multiples of 64 "
                              f"(the paper uses 512 768)")
        if self.precision not in DTYPES:
            raise ConfigError(f"refine.precision = {self.precision!r}; choose one of {sorted(DTYPES)}")
        check_range("refine", "vae_chunk", self.vae_chunk, 1)
        plan_windows(max(self.context, 1), self.context, self.overlap)  # checks context / overlap
        if not isinstance(self.device, str) or not re.fullmatch(r"cpu|cuda(:\d{1,2})?", self.device):
            raise ConfigError(f"refine.device = {shorten(self.device)}; refine runs on cpu, cuda or cuda:N "
                              f"(N = 0..99, e.g. cuda:0); use one of those")
        if self.device == "cpu" and self.precision == "fp16":
            raise ConfigError("refine.precision = 'fp16' needs a CUDA device; on the CPU use bf16 or fp32")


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
        return self.frames_at(seq, range(start, stop))

    def frames_at(self, seq: str, indices) -> np.ndarray:
        """Like :meth:`frames` for the guidance frames ``indices`` (in that order)."""
        out = []
        for f in indices:
            p = self._path(seq, f)
            if seq in ("mask", "silhouette"):
                out.append(self._check(read_mask(p, what=f"guidance {seq}"), p))
            else:
                out.append(self._check(self._rgb(p), p))
        return np.stack(out)

    def ref(self, name: str) -> np.ndarray:
        p = self.root / "guidance" / "ref" / name
        return self._check(self._rgb(p), p)


def resize(img: np.ndarray, size: tuple[int, int], nearest: bool = False, backend: str = "cv2") -> np.ndarray:
    """Resize (H, W[, C]) uint8 or bool to ``size`` = (W, H).

    ``backend="cv2"`` (ours): nearest for masks, area when shrinking, else bilinear. ``backend="pil"`` (the
    released loader): PIL ``Image.resize`` with NEAREST or BILINEAR (PIL's bilinear widens its filter when
    shrinking, and its nearest samples pixel centres).
    """
    import cv2

    if (img.shape[1], img.shape[0]) == tuple(size):
        return img
    if backend == "pil":
        from PIL import Image

        src = img.astype(np.uint8) * 255 if img.dtype == np.bool_ else img
        out = np.array(Image.fromarray(src).resize(tuple(int(s) for s in size),
                                                     Image.NEAREST if nearest else Image.BILINEAR))
        return out > 127 if img.dtype == np.bool_ else out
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
def _to(module, device) -> None:
    if hasattr(module, "to"):
        module.to(device)


class _Autocast:
    """``torch.autocast`` for the precision (a no-op for fp32): the released code runs both UNets (cast to
    fp16) and the VAE decode under autocast; VAE encoding and CLIP stay float32."""

    def __init__(self, device: "torch.device", precision: str) -> None:
        self.device_type, self.dtype, self.enabled = device.type, DTYPES[precision], precision != "fp32"

    def __call__(self):
        if not self.enabled:
            return contextlib.nullcontext()
        return torch.autocast(self.device_type, dtype=self.dtype)


class _UNetPool:
    """The two UNets and where they live. ``offload``: only the UNet being called is on the device, the other
    waits on the CPU (u_theta is needed in stage 2 only, v_theta in every stage)."""

    def __init__(self, models: dict, device: "torch.device", offload: bool) -> None:
        self.models, self.device, self.offload = models, device, offload
        self.active: str | None = None
        for m in models.values():
            _to(m, torch.device("cpu") if offload else device)

    def activate(self, name: str):
        if self.offload and self.active != name:
            for other, m in self.models.items():
                if other != name:
                    _to(m, "cpu")
            _to(self.models[name], self.device)
            self.active = name
        return self.models[name]


class _Runner:
    """Call one UNet of the pool under autocast; the output comes back as float32."""

    def __init__(self, pool: _UNetPool, name: str, autocast: _Autocast) -> None:
        self.pool, self.name, self.autocast = pool, name, autocast

    def __call__(self, x, t, **cond):
        model = self.pool.activate(self.name)
        with self.autocast():
            return model(x, t, **cond).float()


class _Codec:
    """VAE + CLIP with optional CPU offload: ``encode`` (1, 3, F, H, W) [0, 1] -> (1, 4, F, h, w) latents,
    ``decode`` latents -> (F, H, W, 3) float in [0, 1], ``clip`` (1, 3, H, W) [0, 1] -> (1, 1, 1024)."""

    def __init__(self, models, device, offload: bool, chunk: int, autocast: "_Autocast | None" = None) -> None:
        self.vae, self.encode_image = models.vae, models.encode_image
        self.autocast = autocast or (lambda: contextlib.nullcontext())
        self.device, self.offload, self.chunk = torch.device(device), offload, chunk
        #: torch.Generator for sampled VAE posteriors (vae_posterior="sample"); None: posterior mean
        self.generator: torch.Generator | None = None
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
        """Posterior mean, or a posterior sample drawn from ``self.generator`` when it is set."""
        self._vae_on(self.device)
        try:
            z = self.vae.encode_video(video.to(self.device) * 2.0 - 1.0, chunk=self.chunk,
                                      sample=self.generator is not None, generator=self.generator)
        finally:
            self._vae_on(self.home)
        return z.float().to(self.device)

    @torch.no_grad()
    def decode(self, z: "torch.Tensor", size: tuple[int, int] | None = None) -> np.ndarray:
        """(1, 4, F, h, w) -> (F, H, W, 3) in [0, 1]; ``size`` = (W, H): resized first with torch bilinear
        (align_corners=False, no antialiasing) in [-1, 1], as the released entry resizes to 512x512."""
        self._vae_on(self.device)
        try:
            with self.autocast():
                x = self.vae.decode_video(z.to(self.device), chunk=self.chunk)
        finally:
            self._vae_on(self.home)
        x = x.float()
        if size is not None and tuple(x.shape[-2:]) != (size[1], size[0]):
            b, c, f, hh, ww = x.shape
            x = x.transpose(1, 2).reshape(b * f, c, hh, ww)
            x = torch.nn.functional.interpolate(x, size=(size[1], size[0]), mode="bilinear", align_corners=False)
            x = x.reshape(b, f, c, size[1], size[0]).transpose(1, 2)
        x = ((x + 1.0) / 2.0).clamp(0.0, 1.0)
        return x[0].permute(1, 2, 3, 0).cpu().numpy()

    @torch.no_grad()
    def clip(self, image: "torch.Tensor") -> "torch.Tensor":
        dev = self.home
        return self.encode_image(image.to(dev)).float().to(self.device)


def load_models(weights_dir: str | Path | None, device: str, precision: str):
    """D's loader (``rig2wave.diffusion.weights.load_models``), with a clear error for a missing folder."""
    if weights_dir is None:
        raise WeightsError("no weights folder given; pass --weights DIR")
    weights_dir = Path(weights_dir)
    if not weights_dir.is_dir():
        raise WeightsError(f"--weights '{weights_dir}' is not a directory; give the folder holding the model "
                           f"weights (see rig2wave.diffusion.weights for the expected files)")
    from rig2wave.diffusion import weights

    return weights.load_models(weights_dir, device=device, dtype=DTYPES[precision])


def check_device(device: str) -> "torch.device":
    """The torch device for ``refine.device``, or a one-line ConfigError when it is not there."""
    if not isinstance(device, str) or not re.fullmatch(r"cpu|cuda(:\d{1,2})?", device):
        raise ConfigError(f"refine.device = {shorten(device)}; refine runs on cpu, cuda or cuda:N (N = 0..99, "
                          f"e.g. cuda:0); use one of those")
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            build = f"built for CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
            raise ConfigError(f"refine.device = {device!r}, but torch {torch.__version__} ({build}) sees no CUDA "
                              f"device; use --device cpu")
        count = torch.cuda.device_count()
        index = int(device.split(":")[1]) if ":" in device else 0  # parsed here: torch.device wraps 300 to 44
        if index >= count:
            raise ConfigError(f"refine.device = {device!r}, but torch sees {count} CUDA device(s) "
                              f"(cuda:0..cuda:{count - 1}); pick one of those")
        return torch.device("cuda", index)
    return torch.device(device)


def memory_estimate(models, cfg: RefineConfig, frames: int):
    """:class:`rig2wave.diffusion.memory.RefineMemory` of one window, or None for models without configs."""
    cfgs = [getattr(getattr(models, n, None), "cfg", None) for n in ("v_theta", "vae", "clip")]
    if any(c is None for c in cfgs):
        return None
    from rig2wave.diffusion.memory import estimate_refine_peak

    return estimate_refine_peak(*cfgs, frames=frames, size=tuple(cfg.model_size), precision=DTYPES[cfg.precision],
                                vae_chunk=cfg.vae_chunk, offload=cfg.offload and cfg.device != "cpu")


def available_bytes(device: "torch.device") -> int | None:
    """Free memory of a CUDA device, or the machine's physical memory for the CPU (None if unknown)."""
    if device.type == "cuda":
        free, _total = torch.cuda.mem_get_info(device)
        return int(free)
    try:
        import os

        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(models, cfg: RefineConfig, frames: int, device: "torch.device") -> None:
    """Print the estimated peak memory; refuse (ConfigError) when it exceeds what the device has."""
    from rig2wave.diffusion.memory import GIB

    est = memory_estimate(models, cfg, frames)
    if est is None:
        return
    info(f"refine: {est.summary()} for {frames} frames at {cfg.model_size[0]}x{cfg.model_size[1]}, "
         f"{cfg.precision}, on {device}")
    have = available_bytes(device)
    if have is not None and est.peak > have:
        hints = [h for h, ok in (("--offload", not est.offload and device.type == "cuda"),
                                 ("--precision fp16", device.type == "cuda" and cfg.precision == "fp32"),
                                 ("--precision bf16", device.type == "cpu" and cfg.precision == "fp32"),
                                 ("a smaller --context", True), ("a smaller --model-size", True)) if ok]
        where = "free on " + str(device) if device.type == "cuda" else "of memory on this machine"
        raise ConfigError(f"refine needs an estimated {est.peak / GIB:.1f} GiB but there are {have / GIB:.1f} GiB "
                          f"{where}; try {', '.join(hints)}")


# ------------------------------------------------------------------------------------------ refine
def refine(animation_dir: str | Path, weights_dir: str | Path | None, cfg: RefineConfig | None = None,
           out_dir: str | Path | None = None, seed: int = 0, timings: Timings | None = None,
           models: Any = None) -> Path:
    """Refine the animation in ``animation_dir``; returns the output folder.

    ``models``: an object with ``v_theta, u_theta, vae, encode_image`` (as ``weights.load_models`` returns);
    loaded from ``weights_dir`` when None (on the CPU, then moved to ``cfg.device`` once the estimated peak
    memory is printed and found to fit).
    """
    cfg = validate(cfg or RefineConfig())
    device = check_device(cfg.device)  # first: a missing GPU is told before any file is read
    timings = timings or Timings()
    guidance = Guidance(animation_dir)
    out_dir = Path(out_dir) if out_dir is not None else guidance.root / "refined"
    protect = [guidance.root] + ([] if weights_dir is None else [weights_dir])
    check_out_dir(out_dir, protect)  # before the models load: never replace the inputs or foreign files
    check_writable_dir(out_dir.parent)
    W, H = (int(s) for s in cfg.model_size)
    N = guidance.num_frames
    sel = select_frames(N, cfg.frame_interval, cfg.max_frames)  # guidance frame of each refined frame
    n_out = len(sel)
    offload = cfg.offload and device.type != "cpu"

    if models is None:
        with timings("load_models"):  # on the CPU first: the memory check comes before the device fills
            models = load_models(weights_dir, "cpu", cfg.precision)
        check_memory(models, cfg, min(cfg.context, n_out), device)
    # models given by the caller (training's validation video) are already placed: no estimate, no refusal
    autocast = _Autocast(device, cfg.precision)
    pool = _UNetPool({"v": models.v_theta, **({"u": models.u_theta} if models.u_theta is not None else {})},
                     device, offload)
    v_theta = _Runner(pool, "v", autocast)
    u_theta = _Runner(pool, "u", autocast) if models.u_theta is not None else None
    codec = _Codec(models, device, offload, cfg.vae_chunk, autocast)
    if not offload:
        for module in (models.vae, getattr(models, "clip", None)):
            _to(module, device)
        if hasattr(models, "zero_text") and torch.is_tensor(models.zero_text):
            models.zero_text = models.zero_text.to(device)

    fps = guidance.fps / (sel[1] - sel[0]) if n_out > 1 else guidance.fps
    out_size = tuple(int(v) for v in cfg.output_size) if cfg.output_size is not None else guidance.size
    backend = "pil" if cfg.resample == "released" else "cv2"
    pose_nearest = cfg.pose_resize == "nearest"
    if cfg.vae_posterior == "sample":  # its own stream, so the initial noise does not depend on it
        codec.generator = torch.Generator().manual_seed(int(np.random.SeedSequence([int(seed), 1]).generate_state(1)[0]))

    with timings("encode_references"):
        refs = {}
        for key, name in (("ref", "image.png"), ("ref_nc", "image_nc.png")):
            ref_img = guidance.ref(name)
            img = _video(resize(ref_img, (W, H), backend=backend)[None], device)  # (1, 3, 1, H, W)
            if cfg.resample == "released":  # CLIP input: the reference straight to 224 (PIL bilinear)
                s224 = getattr(getattr(getattr(models, "clip", None), "cfg", None), "image_size", 224)
                clip_in = _video(resize(ref_img, (s224, s224), backend="pil")[None], device)[:, :, 0]
            else:  # the model-size reference, resized to 224 by the CLIP preprocessing
                clip_in = img[:, :, 0]
            refs[key] = Reference(codec.clip(clip_in), codec.encode(img))
        P_ref = _video(resize(guidance.ref("pose.png"), (W, H), nearest=pose_nearest, backend=backend)[None], device)

    windows = plan_windows(n_out, cfg.context, cfg.overlap)
    generator = torch.Generator().manual_seed(int(seed))
    record_windows = []
    with atomic_dir(out_dir, protect) as stage:
        from rig2wave.io.video import VideoWriter

        (stage / "frames").mkdir()
        video = VideoWriter(stage / "video.mp4", fps)
        try:
            averager = OverlapAverager()
            inpainted: dict[int, torch.Tensor] = {}  # latest C_inpainted (3, H, W) of frames ahead
            written_inpainted = 0
            for w, (a, b) in enumerate(progress(windows, "refining windows", total=len(windows))):
                next_start = windows[w + 1][0] if w + 1 < len(windows) else None
                src = sel[a:b]  # guidance frames of this window
                with timings("read_guidance"):
                    coarse = _video(np.stack([resize(c, (W, H), backend=backend)
                                              for c in guidance.frames_at("coarse", src)]), device)
                    pose = _video(np.stack([resize(p, (W, H), nearest=pose_nearest, backend=backend)
                                            for p in guidance.frames_at("pose", src)]), device)
                    sdi_m = np.stack([resize(m, (W, H), nearest=True, backend=backend)
                                      for m in guidance.frames_at("mask", src)])
                    sil = np.stack([resize(m, (W, H), nearest=True, backend=backend)
                                    for m in guidance.frames_at("silhouette", src)])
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
                record_windows.append({"frames": [a, b], "guidance_frames": [src[0], src[-1]],
                                       "forwards": res.forwards, "tau2": res.tau2, "tau1": res.tau1})
                if res.C_inpainted is not None:
                    (stage / "inpainted").mkdir(exist_ok=True)
                    for k in range(b - a):
                        inpainted[a + k] = res.C_inpainted[0, :, k]
                    while written_inpainted < b:
                        k = written_inpainted - a
                        img = res.C_inpainted[0, :, k].permute(1, 2, 0).cpu().numpy()
                        write_image(stage / "inpainted" / f"{written_inpainted:04d}.png",
                                    resize(_to_u8(img), out_size))
                        written_inpainted += 1
                    inpainted = {f: c for f, c in inpainted.items() if next_start is not None and f >= next_start}
                done = averager.add(a, list(res.z0[0].unbind(1)), next_start)
                with timings("decode_write"):
                    for i in range(0, len(done), cfg.vae_chunk):
                        part = done[i:i + cfg.vae_chunk]
                        z = torch.stack([z for _, z in part], dim=1)[None]
                        if cfg.resample == "released":  # torch bilinear in [-1, 1], then to uint8
                            rgb = [_to_u8(img) for img in codec.decode(z, size=out_size)]
                        else:
                            rgb = [resize(_to_u8(img), out_size) for img in codec.decode(z)]
                        for (f, _), frame in zip(part, rgb):
                            write_image(stage / "frames" / f"{f:04d}.png", frame)
                            video.append(frame)
        except BaseException:
            video.abort()
            raise
        video.close()
        record = run_record("refine", {"refine": to_dict(cfg), "seed": int(seed),
                                       "animation_dir": str(guidance.root),
                                       "weights_dir": None if weights_dir is None else str(weights_dir)},
                            timings, windows=record_windows, num_frames=n_out, guidance_frames=sel, fps=fps,
                            forwards_total=sum(sum(r["forwards"].values()) for r in record_windows),
                            mask="M = SDI ∪ background" if cfg.mask_background else "M = SDI",
                            variant=cfg.sdi.resolved_variant)
        write_image(stage / "preview.png", _preview(stage, guidance, sel))
        write_run_json(stage, record)
    info(f"refined {n_out} frames -> {out_dir}")
    return out_dir


def _preview(stage: Path, guidance: Guidance, sel: list[int], count: int = 4) -> np.ndarray:
    """Up to ``count`` evenly spaced refined frames at the guidance size; rows: coarse C, C_inpainted (if any),
    refined. ``sel``: the guidance frame of each refined frame."""
    n = len(sel)
    picks = sorted({int(round(f)) for f in np.linspace(0, n - 1, min(count, n))})
    rows = [np.concatenate([guidance.frames_at("coarse", [sel[f]])[0] for f in picks], axis=1)]
    for folder in ("inpainted", "frames"):
        if (stage / folder).is_dir():
            rows.append(np.concatenate([resize(read_image(stage / folder / f"{f:04d}.png", mode="RGB"), guidance.size)
                                        for f in picks], axis=1))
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
