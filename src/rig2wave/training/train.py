"""Fine-tuning of v_theta (paper: Implementation Details, Eq. 4's v-prediction loss).

Only the spatial transformers and the coarse prior encoder train; every other parameter is
frozen (and stays bit-identical). One readable loop, ``fit``, owns the algorithm:

    for step in steps:
        sample clips (seeded by (seed, step, rank), so a resumed run draws the same data)
        z0 = E(gt);  eps = N(0, I) + offset_noise * N(0, I) per (frame, channel)
        t ~ U{0..999};  z_t = alpha_t z0 + sigma_t eps;  v = alpha_t eps - sigma_t z0
        loss = || v_theta(z_t, t, I_ref, [P_ref, P_1..N], [C(1-M), M]) - v ||^2
        AdamW step (lr 2e-5, weight decay 0.01), warmup + cosine schedule

Condition dropout for classifier-free guidance is done by the UNet itself in training mode
(misc_dropout / p_all_zero / p_all_keep). Multi-GPU and multi-node: launch with ``torchrun``;
the trainer reads WORLD_SIZE/RANK/LOCAL_RANK and wraps the model in DistributedDataParallel.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig2wave import FORMAT_VERSION
from rig2wave.config import check_range, to_dict, validate
from rig2wave.errors import ConfigError, InputError, Rig2WaveError, require, shorten
from rig2wave.runtime import Timings, info, progress
from rig2wave.training.data import ClipDataset, DataConfig

torch = require("torch", "train")


@dataclass
class TrainConfig:
    dataset: str = ""
    out: str = "runs/train"
    weights: str | None = None  # None: tiny random models (CPU); else a load_models() folder (official or rig2wave)
    init_from_unianimate: bool = False  # v_theta from the UniAnimate file in ``weights`` (coarse encoder fresh)
    steps: int = 40000
    batch_size: int = 1
    lr: float = 2e-5
    weight_decay: float = 0.01
    warmup_steps: int = 10
    min_lr_ratio: float = 0.0
    grad_clip: float = 1.0
    offset_noise: float = 0.1
    train_layers: str = "spatial"  # "spatial" (paper) or "all"
    train_pose: bool = False
    precision: str = "fp32"  # "fp32" | "bf16" | "fp16" (fp16 uses a GradScaler, CUDA only)
    grad_checkpointing: bool = False
    ema_decay: float | None = None
    save_every: int = 1000
    val_every: int = 500
    val_samples: int = 4
    log_every: int = 10
    keep_checkpoints: int = 2
    video_every: int = 0  # steps between validation videos (0 = none): out/val/step_XXXXXXXX.gif
    video_steps: int = 10  # DDIM steps of the validation sampler
    video_frames: int = 8  # frames of the held-out clip sampled
    verify: str = "exists"  # dataset check at start: "exists", "checksums" or "none"
    cache_mb: float = 1024.0  # decoded clips kept in memory per split
    threads: int | None = None  # torch CPU threads (None: 1 for tiny models on the CPU, else torch's default)
    device: str = "auto"
    seed: int = 0
    data: DataConfig = field(default_factory=DataConfig)

    def validate(self) -> None:
        check_range("train", "steps", self.steps, 1)
        check_range("train", "batch_size", self.batch_size, 1, 64)
        check_range("train", "lr", self.lr, 0.0, 1.0)
        check_range("train", "offset_noise", self.offset_noise, 0.0, 1.0)
        if self.train_layers not in ("spatial", "all"):
            raise ConfigError(f"train.train_layers = {self.train_layers!r}; use 'spatial' or 'all'")
        import re

        if not isinstance(self.device, str) or not re.fullmatch(r"auto|cpu|cuda(:\d{1,2})?", self.device):
            raise ConfigError(f"train.device = {shorten(self.device)}; use auto, cpu, cuda or cuda:N")
        if self.precision not in PRECISIONS:
            raise ConfigError(f"train.precision = {self.precision!r}; use one of {sorted(PRECISIONS)}")
        if self.ema_decay is not None:
            check_range("train", "ema_decay", self.ema_decay, 0.0, 1.0)
        for name in ("save_every", "val_every", "log_every", "keep_checkpoints", "video_steps", "video_frames"):
            check_range("train", name, getattr(self, name), 1)
        check_range("train", "video_every", self.video_every, 0)
        check_range("train", "val_samples", self.val_samples, 1)
        if self.verify not in ("exists", "checksums", "none"):
            raise ConfigError(f"train.verify = {self.verify!r}; use 'exists', 'checksums' or 'none'")
        if self.threads is not None:
            check_range("train", "threads", self.threads, 1, 1024)


PRECISIONS = {"fp32": None, "bf16": "bfloat16", "fp16": "float16"}


# ------------------------------------------------------------------------------------------ setup
@dataclass
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup_distributed(device: str) -> tuple[Dist, "torch.device"]:
    """Read torchrun's environment; init the process group when WORLD_SIZE > 1."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if device == "auto":
        device = f"cuda:{local}" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda"):
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        index = int(device.split(":")[1]) if ":" in device else local
        if index >= n:
            raise ConfigError(f"train.device = {device!r} but torch sees {n} CUDA device(s)"
                              f"{'' if n else ' (no CUDA)'}; use --device cpu" + (f" or cuda:0..{n - 1}" if n else ""))
    dev = torch.device(device)
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if dev.type == "cuda" else "gloo"
        torch.distributed.init_process_group(backend=backend)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    return Dist(rank, world, local), dev


def select_trainable(unet, train_layers: str, train_pose: bool) -> list[str]:
    """Freeze ``unet`` and unfreeze the paper's selection; returns the trainable parameter names."""
    from rig2wave.diffusion.models.unet import spatial_trainable_parameter_names

    names = set(n for n, _ in unet.named_parameters()) if train_layers == "all" else \
        set(spatial_trainable_parameter_names(unet))
    if train_pose:
        names |= {n for n, _ in unet.named_parameters() if n.startswith(("dwpose_embedding", "randomref_pose2"))}
    for n, p in unet.named_parameters():
        p.requires_grad_(n in names)
    return [n for n, _ in unet.named_parameters() if n in names]


def lr_factor(step: int, warmup: int, total: int, min_ratio: float) -> float:
    """Linear warmup over ``warmup`` steps, then cosine decay to ``min_ratio`` at ``total``."""
    if step < warmup:
        return (step + 1) / warmup
    progress_ = min(1.0, (step - warmup) / max(1, total - warmup))
    return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * progress_))


def weights_digest(unet, names: list[str]) -> str:
    """sha256 of the named parameters' bytes (float32, in name order)."""
    import hashlib

    h = hashlib.sha256()
    params = dict(unet.named_parameters())
    for n in names:
        h.update(params[n].detach().float().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def ranks_agree(unet, names: list[str]) -> bool:
    """True when every DDP rank holds bit-identical trainable weights (all-gathered digests)."""
    digest = weights_digest(unet, names)
    gathered = [None] * torch.distributed.get_world_size()
    torch.distributed.all_gather_object(gathered, digest)
    return len(set(gathered)) == 1


# ------------------------------------------------------------------------------------------ batches
def encode_reference(ref: "torch.Tensor", models) -> tuple["torch.Tensor", "torch.Tensor"]:
    """(B, 3, H, W) reference in [0, 1] -> (VAE latent (B, 4, 1, h, w), CLIP embedding (B, 1, D))."""
    with torch.no_grad():
        latent = models.vae.encode(ref * 2 - 1).float()[:, :, None]
        emb = models.encode_image(ref).float().to(ref.device)
    return latent, emb


def to_model_inputs(samples: list[dict[str, Any]], models, device,
                    ref_cache: dict | None = None) -> tuple["torch.Tensor", dict[str, "torch.Tensor"]]:
    """Numpy samples -> (z0 (B, 4, F, h, w), UNet conditions), with the frozen VAE and CLIP.

    ``ref_cache``: clip name -> encoded reference. A clip's reference is resized, never augmented
    (data.py), so its VAE latent and CLIP embedding are the same for every sample and are encoded once."""
    def video(key):  # (B, 3, F, H, W) in [0, 1]
        arr = np.stack([s[key] for s in samples]).astype(np.float32) / 255.0
        return torch.from_numpy(arr).permute(0, 4, 1, 2, 3).to(device)

    def image(key):  # (B, 3, H, W) in [0, 1]
        arr = np.stack([s[key] for s in samples]).astype(np.float32) / 255.0
        return torch.from_numpy(arr).permute(0, 3, 1, 2).to(device)

    gt, coarse, pose = video("gt"), video("coarse"), video("pose")
    M = torch.from_numpy(np.stack([s["mask"] for s in samples]).astype(np.float32))[:, None].to(device)
    ref_pose = image("ref_pose")
    with torch.no_grad():
        z0 = models.vae.encode_video(gt * 2 - 1).float()
    refs = []
    for i, s in enumerate(samples):
        key = (s["clip"], s["ref_image"].shape)
        if ref_cache is None or key not in ref_cache:
            one = torch.from_numpy(s["ref_image"][None].astype(np.float32) / 255.0).permute(0, 3, 1, 2).to(device)
            enc = encode_reference(one, models)
            if ref_cache is None:
                refs.append(enc)
                continue
            ref_cache[key] = enc
        refs.append(ref_cache[key])
    ref_latent = torch.cat([r[0] for r in refs]).to(device)
    clip_emb = torch.cat([r[1] for r in refs]).to(device)
    conds = {
        "image": clip_emb,
        "dwpose": torch.cat([ref_pose[:, :, None], pose], dim=2),
        "randomref": ref_latent,
        "coarse_image": torch.cat([coarse * (1 - M), M], dim=1),
    }
    return z0, conds


def diffusion_loss(unet, z0, conds, abar: "torch.Tensor", gen: "torch.Generator", offset_noise: float,
                   autocast_dtype=None) -> "torch.Tensor":
    """v-prediction MSE (Eq. 4) at random timesteps, with offset noise."""
    B, C, F = z0.shape[:3]
    noise = torch.randn(z0.shape, generator=gen).to(z0.device)
    if offset_noise > 0:
        noise = noise + offset_noise * torch.randn((B, C, F, 1, 1), generator=gen).to(z0.device)
    t = torch.randint(0, abar.numel(), (B,), generator=gen).to(z0.device)
    a = abar.to(z0.device)[t].sqrt().view(B, 1, 1, 1, 1)
    s = (1 - abar.to(z0.device)[t]).sqrt().view(B, 1, 1, 1, 1)
    z_t = a * z0 + s * noise
    v = a * noise - s * z0
    with torch.autocast(device_type=z0.device.type, dtype=autocast_dtype, enabled=autocast_dtype is not None):
        pred = unet(z_t, t, **conds)
    return torch.nn.functional.mse_loss(pred.float(), v)


# ------------------------------------------------------------------------------------------ checkpoints
CKPT_PREFIX = "step_"


def _ckpt_dirs(out: Path) -> list[Path]:
    return sorted((out / "checkpoints").glob(f"{CKPT_PREFIX}*"))


def save_checkpoint(out: Path, step: int, unet, trainable: list[str], opt, ema: dict | None, keep: int) -> Path:
    """checkpoints/step_XXXXXXXX/{trainable.safetensors, optimizer.pt, ema.safetensors, state.json}; atomic."""
    from safetensors.torch import save_file

    from rig2wave.io.files import atomic_dir

    state = dict(unet.named_parameters())
    path = out / "checkpoints" / f"{CKPT_PREFIX}{step:08d}"
    with atomic_dir(path) as tmp:
        save_file({n: state[n].detach().float().cpu().contiguous() for n in trainable}, str(tmp / "trainable.safetensors"))
        torch.save(opt.state_dict(), tmp / "optimizer.pt")
        if ema is not None:
            save_file({n: t.cpu().contiguous() for n, t in ema.items()}, str(tmp / "ema.safetensors"))
        (tmp / "state.json").write_text(json.dumps({"format_version": FORMAT_VERSION, "step": step,
                                                    "trainable": len(trainable)}) + "\n")
    for old in _ckpt_dirs(out)[:-keep]:
        import shutil

        shutil.rmtree(old, ignore_errors=True)
    return path


def load_checkpoint(path: Path, unet, trainable: list[str], opt, ema: dict | None) -> int:
    from safetensors.torch import load_file

    try:
        st = json.loads((path / "state.json").read_text())
        weights = load_file(str(path / "trainable.safetensors"))
        opt_state = torch.load(path / "optimizer.pt", map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file means a corrupt checkpoint
        raise InputError(f"checkpoint '{path}' cannot be read ({exc}); delete it to resume from the previous one") from None
    if sorted(weights) != sorted(trainable):
        raise InputError(f"checkpoint '{path}' holds {len(weights)} trainable tensors, this run trains {len(trainable)}; "
                         f"resume with the same --train-layers/--train-pose or start a new --out")
    params = dict(unet.named_parameters())
    with torch.no_grad():
        for n in trainable:
            params[n].copy_(weights[n].to(params[n].dtype))
    opt.load_state_dict(opt_state)
    if ema is not None and (path / "ema.safetensors").is_file():
        for n, t in load_file(str(path / "ema.safetensors")).items():
            ema[n].copy_(t)
    return int(st["step"])


# ------------------------------------------------------------------------------------------ logging
def append_csv(path: Path, row: dict[str, Any]) -> None:
    new = not path.is_file()
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)


def read_csv(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def truncate_csv(path: Path, step: int) -> None:
    """Drop rows after ``step`` (a resumed run continues the curve without duplicates)."""
    rows = [r for r in read_csv(path) if int(r["step"]) <= step]
    if path.is_file():
        path.unlink()
    for r in rows:
        append_csv(path, r)


def plot_losses(csv_path: Path, png_path: Path, size: tuple[int, int] = (640, 360)) -> None:
    """A small loss plot (train loss, and validation loss where logged) drawn with OpenCV."""
    import cv2

    from rig2wave.io.files import write_image

    rows = read_csv(csv_path)
    W, H = size
    img = np.full((H, W, 3), 255, np.uint8)
    pad = 40
    cv2.rectangle(img, (pad, 10), (W - 10, H - pad), (0, 0, 0), 1)
    series = {"loss": (200, 80, 30), "val_loss": (30, 80, 200)}
    pts = {k: [(int(r["step"]), float(r[k])) for r in rows if r.get(k) not in (None, "", "nan")] for k in series}
    allv = [v for p in pts.values() for _, v in p]
    if allv:
        steps = [s for p in pts.values() for s, _ in p]
        s0, s1 = min(steps), max(max(steps), min(steps) + 1)
        lo, hi = min(allv), max(allv)
        hi = hi if hi > lo else lo + 1e-6
        for key, colour in series.items():
            xy = [(pad + (s - s0) / (s1 - s0) * (W - 10 - pad), H - pad - (v - lo) / (hi - lo) * (H - pad - 10))
                  for s, v in pts[key]]
            if len(xy) > 1:
                cv2.polylines(img, [np.round(np.array(xy)).astype(np.int32)], False, colour, 1, cv2.LINE_AA)
            elif xy:
                cv2.circle(img, tuple(np.round(xy[0]).astype(int)), 3, colour, -1)
        cv2.putText(img, f"{hi:.4g}", (2, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
        cv2.putText(img, f"{lo:.4g}", (2, H - pad), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
        cv2.putText(img, f"step {s0}..{s1}  loss (blue)  val_loss (red)", (pad, H - 12),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    write_image(png_path, img[..., ::-1].copy())


# ------------------------------------------------------------------------------------------ the loop
def build_models(cfg: TrainConfig, device):
    """Frozen VAE/CLIP/u_theta and the v_theta to train: tiny random models without ``weights``; else
    the diffusion stage's loader, and with ``init_from_unianimate`` v_theta built from the official
    UniAnimate checkpoint as the paper's training starts (the R2W file is then not needed)."""
    from rig2wave.diffusion import weights as W

    if cfg.weights is None:
        if cfg.init_from_unianimate:
            raise ConfigError("train.init_from_unianimate needs --weights DIR holding the UniAnimate checkpoint")
        models = W.tiny_models(seed=cfg.seed)
    elif cfg.init_from_unianimate:
        root = Path(cfg.weights)
        paths = {slot: next((root / n for n in names if (root / n).is_file()), None)
                 for slot, names in W.OFFICIAL_FILES.items() if slot != "v_theta"}
        missing = [W.OFFICIAL_FILES[k][0] for k, v in paths.items() if v is None]
        if missing:
            raise InputError(f"--weights '{root}' lacks {missing}; --init-from-unianimate needs the official "
                             f"UniAnimate, SD 2.1 VAE and OpenCLIP files under these names")
        clip = W.load_clip(paths["clip"], device=device)
        zero_text = clip.encode_empty_text().float()
        v_theta = W.load_unet(paths["u_theta"], "r2w", device=device, init_coarse_from_unianimate=True, seed=cfg.seed)
        u_theta = W.load_unet(paths["u_theta"], "unianimate", device=device)
        for unet in (v_theta, u_theta):  # the empty-text context, as load_models attaches it
            unet.set_text_context(zero_text)
        models = W.Models(v_theta, u_theta, W.load_vae(paths["vae"], device=device), clip, zero_text)
    else:
        models = W.load_models(cfg.weights, device=device)
    for m in (models.vae, models.clip, models.u_theta):
        m.requires_grad_(False).eval()
    models.vae.to(device)
    models.clip.to(device)
    return models


def validation_inputs(models, dataset: ClipDataset, cfg: TrainConfig, device) -> list:
    """The fixed held-out samples of ``validation_loss``, encoded once (kept on the CPU)."""
    out = []
    for i in range(cfg.val_samples):
        rng = np.random.default_rng([cfg.seed, 10_000_019, i])
        z0, conds = to_model_inputs([dataset.sample(i, rng)], models, device)
        out.append((z0.cpu(), {k: v.cpu() for k, v in conds.items()}))
    return out


@torch.no_grad()
def validation_loss(unet, inputs: list, cfg: TrainConfig, abar, device) -> float:
    """Mean diffusion loss on fixed held-out samples with fixed noise (and fixed timesteps): comparable
    across steps and runs. ``inputs`` from ``validation_inputs``."""
    was_training = unet.training
    unet.eval()
    losses = []
    for i, (z0, conds) in enumerate(inputs):
        gen = torch.Generator().manual_seed(cfg.seed * 7919 + i)
        losses.append(float(diffusion_loss(unet, z0.to(device), {k: v.to(device) for k, v in conds.items()},
                                           abar, gen, cfg.offset_noise)))
    unet.train(was_training)
    return float(np.mean(losses))


def _short_animation(clip_dir: Path, num_frames: int, dest: Path) -> int:
    """Copy the first ``num_frames`` frames of an animation folder's guidance (and its references) to
    ``dest`` with a matching meta.json, so the sampler sees a short clip; returns the frame count."""
    import shutil

    meta = json.loads((clip_dir / "guidance" / "meta.json").read_text())
    n = min(int(meta["num_frames"]), num_frames)
    shutil.copytree(clip_dir / "guidance" / "ref", dest / "guidance" / "ref")
    for seq in ("coarse", "mask", "pose", "silhouette"):
        (dest / "guidance" / seq).mkdir(parents=True)
        for f in range(n):
            shutil.copy(clip_dir / "guidance" / seq / f"{f:04d}.png", dest / "guidance" / seq / f"{f:04d}.png")
    meta["num_frames"] = n
    (dest / "guidance" / "meta.json").write_text(json.dumps(meta))
    return n


def validation_video(models, dataset: ClipDataset, cfg: TrainConfig, step: int, out: Path, device) -> Path:
    """Sample the first held-out clip with the current v_theta (the diffusion stage's ``refine``, plain
    sampling without SDI so the video shows v_theta alone) and write ``out/val/step_XXXXXXXX.gif``:
    ground truth (left) beside the sample (right)."""
    import tempfile

    from rig2wave.diffusion.pipeline import RefineConfig, refine
    from rig2wave.diffusion.sdi import SDIConfig
    from rig2wave.io.files import read_image
    from rig2wave.io.video import write_video

    rec = dataset.records[0]
    clip_dir = dataset.root / rec["path"]
    W, H = (max(64, int(round(s / 64)) * 64) for s in cfg.data.augment.size)
    unet = models.v_theta
    was_training = unet.training
    unet.eval()
    try:
        with tempfile.TemporaryDirectory(dir=out, prefix=".val.") as tmp:
            n = _short_animation(clip_dir, cfg.video_frames, Path(tmp) / "clip")
            rcfg = RefineConfig(sdi=SDIConfig(steps=cfg.video_steps, alpha=0.0), context=n, overlap=0,
                                model_size=(W, H), device=str(device))
            res = refine(Path(tmp) / "clip", None, rcfg, Path(tmp) / "refined", seed=cfg.seed, models=models)
            frames = []
            for f in range(n):
                gt = read_image(clip_dir / "frames" / f"{f:04d}.png")[..., :3]
                frames.append(np.concatenate([gt, read_image(res / "frames" / f"{f:04d}.png")[..., :3]], axis=1))
        return write_video(frames, out / "val" / f"step_{step:08d}.gif", float(rec.get("fps", 8)))
    finally:
        unet.train(was_training)


def fit(cfg: TrainConfig, resume: bool = True) -> dict[str, Any]:
    """Train ``cfg.steps`` steps (resuming from the newest checkpoint in ``cfg.out``); returns a summary."""
    from rig2wave.diffusion.schedule import DDIMSchedule
    from rig2wave.io.files import TRAIN_MARKERS, check_out_dir, check_writable_dir, write_json

    validate(cfg)
    dist, device = setup_distributed(cfg.device)
    threads = cfg.threads
    if threads is None and cfg.weights is None and device.type == "cpu":
        threads = 1  # tiny models: ops too small for intra-op threads, which only contend (bench_train.py)
    if threads is not None:
        torch.set_num_threads(threads)
    check_out_dir(cfg.out, [cfg.dataset, cfg.weights], markers=TRAIN_MARKERS)  # a run is resumed; others refused
    if dist.world > 1:  # every rank judges the folder as it was before any rank wrote into it (probes included)
        torch.distributed.barrier()
    out = check_writable_dir(cfg.out)
    timings = Timings()
    train_set = ClipDataset(cfg.dataset, "train", cfg.data, verify=cfg.verify, cache_mb=cfg.cache_mb)
    val_set = ClipDataset(cfg.dataset, "eval", cfg.data, verify=cfg.verify, cache_mb=cfg.cache_mb)
    models = build_models(cfg, device)
    unet = models.v_theta.to(device)
    unet.cfg.use_checkpoint = cfg.grad_checkpointing
    trainable = select_trainable(unet, cfg.train_layers, cfg.train_pose)
    n_train = sum(p.numel() for p in unet.parameters() if p.requires_grad)
    n_total = sum(p.numel() for p in unet.parameters())
    info(f"trainable parameters: {n_train:,} of {n_total:,} ({len(trainable)} tensors, layers={cfg.train_layers})")
    params = [p for p in unet.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    ema = {n: p.detach().clone().float() for n, p in unet.named_parameters() if p.requires_grad} \
        if cfg.ema_decay is not None else None
    start = 0
    ckpts = _ckpt_dirs(out)
    if resume and ckpts:
        start = load_checkpoint(ckpts[-1], unet, trainable, opt, ema)
        truncate_csv(out / "loss.csv", start)
        info(f"resumed from {ckpts[-1]} at step {start}")
    model = unet
    if dist.world > 1:
        # find_unused_parameters: condition dropout can drop the coarse input, leaving its encoder unused
        model = torch.nn.parallel.DistributedDataParallel(unet, device_ids=[device.index] if device.type == "cuda" else None,
                                                          find_unused_parameters=True)
    abar = torch.from_numpy(DDIMSchedule().abar).float()
    amp = getattr(torch, PRECISIONS[cfg.precision]) if PRECISIONS[cfg.precision] else None
    scaler = torch.amp.GradScaler("cuda") if cfg.precision == "fp16" and device.type == "cuda" else None
    for g in opt.param_groups:
        g["initial_lr"] = cfg.lr
    if dist.main and start == 0:
        write_json(out / "train_config.json", {"format_version": FORMAT_VERSION, "config": to_dict(cfg),
                                               "trainable_parameters": n_train, "total_parameters": n_total})
    val0 = None
    ref_cache: dict = {}
    val_inputs = validation_inputs(models, val_set, cfg, device) if dist.main else []
    if dist.main and start == 0:
        val0 = validation_loss(unet, val_inputs, cfg, abar, device)
        append_csv(out / "loss.csv", {"step": 0, "lr": 0.0, "loss": "", "val_loss": f"{val0:.6f}"})
    model.train()
    last_loss = float("nan")
    for step in progress(range(start, cfg.steps), desc="train", total=cfg.steps - start):
        lr = cfg.lr * lr_factor(step, cfg.warmup_steps, cfg.steps, cfg.min_lr_ratio)
        for g in opt.param_groups:
            g["lr"] = lr
        rng = np.random.default_rng([cfg.seed, step, dist.rank])
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        torch.manual_seed(int(rng.integers(2**62)))  # nn.Dropout layers draw from the global generator
        unet.dropout_generator = torch.Generator().manual_seed(int(rng.integers(2**62)))
        with timings("data"):
            idx = rng.integers(0, len(train_set), cfg.batch_size)
            samples = [train_set.sample(int(i), rng) for i in idx]
        with timings("step"):
            try:
                z0, conds = to_model_inputs(samples, models, device, ref_cache)
                loss = diffusion_loss(model, z0, conds, abar, gen, cfg.offset_noise, amp)
                opt.zero_grad(set_to_none=True)
                if scaler is not None:
                    scaler.scale(loss).backward()
                    scaler.unscale_(opt)
                else:
                    loss.backward()
                if cfg.grad_clip > 0:
                    torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
                if scaler is not None:
                    scaler.step(opt)
                    scaler.update()
                else:
                    opt.step()
            except torch.OutOfMemoryError:
                raise Rig2WaveError(
                    f"out of memory at step {step} (batch {cfg.batch_size}, {cfg.data.num_frames} frames at "
                    f"{cfg.data.augment.size[0]}x{cfg.data.augment.size[1]}); lower --batch-size/--num-frames/--size "
                    f"or add --grad-checkpointing. The last checkpoint in {out / 'checkpoints'} is intact") from None
        if ema is not None:
            with torch.no_grad():
                for n, p in unet.named_parameters():
                    if n in ema:
                        ema[n].mul_(cfg.ema_decay).add_(p.detach().float(), alpha=1 - cfg.ema_decay)
        last_loss = float(loss.detach())
        if not math.isfinite(last_loss):
            raise Rig2WaveError(f"loss became {last_loss} at step {step}; lower --lr or use --precision fp32. "
                                f"The last checkpoint in {out / 'checkpoints'} is intact")
        done = step + 1
        if dist.main:
            row = {"step": done, "lr": f"{lr:.3e}", "loss": f"{last_loss:.6f}", "val_loss": ""}
            if done % cfg.val_every == 0 or done == cfg.steps:
                with timings("validation"):
                    row["val_loss"] = f"{validation_loss(unet, val_inputs, cfg, abar, device):.6f}"
            if cfg.video_every and (done % cfg.video_every == 0 or done == cfg.steps):
                with timings("validation_video"):
                    validation_video(models, val_set, cfg, done, out, device)
            if done % cfg.log_every == 0 or row["val_loss"] or done == cfg.steps:
                append_csv(out / "loss.csv", row)
            if done % cfg.save_every == 0 or done == cfg.steps:
                save_checkpoint(out, done, unet, trainable, opt, ema, cfg.keep_checkpoints)
                plot_losses(out / "loss.csv", out / "loss.png")
    ranks_identical = None
    if dist.world > 1:
        torch.distributed.barrier()
        ranks_identical = ranks_agree(unet, trainable)
        if not ranks_identical:
            raise Rig2WaveError("DDP ranks ended with different trainable weights; this is a bug in the "
                                "distributed setup (check that every rank runs the same rig2wave and config)")
    rows = read_csv(out / "loss.csv")
    vals = [float(r["val_loss"]) for r in rows if r.get("val_loss")]
    summary = {"steps": cfg.steps, "start_step": start, "last_loss": last_loss,
               "val_loss_initial": vals[0] if vals else val0, "val_loss_final": vals[-1] if vals else None,
               "trainable_parameters": n_train, "total_parameters": n_total, "timings_s": timings.seconds,
               "world_size": dist.world, "rank": dist.rank, "ranks_identical": ranks_identical,
               "trainable_sha256": weights_digest(unet, trainable)}
    if dist.main:
        write_json(out / "summary.json", summary)
    return summary


def export_trained(cfg: TrainConfig, checkpoint: Path, out_dir: Path) -> Path:
    """Write a ``load_models``-readable folder: the base models with the trained tensors applied
    (EMA weights when present), so ``rig2wave refine --weights out_dir`` uses the fine-tuned v_theta."""
    from safetensors.torch import load_file

    from rig2wave.diffusion.weights import save_pretrained

    models = build_models(cfg, torch.device("cpu"))
    src = checkpoint / ("ema.safetensors" if (checkpoint / "ema.safetensors").is_file() else "trainable.safetensors")
    trained = load_file(str(src))
    params = dict(models.v_theta.named_parameters())
    with torch.no_grad():
        for n, t in trained.items():
            params[n].copy_(t.to(params[n].dtype))
    return save_pretrained(models, out_dir)
