"""Load the diffusion models from local files only (nothing downloads).

Two layouts of a weights folder are understood by ``load_models``:

1. **Official files** (users bring them), under their official names:
   ``unianimate_16f_32f_non_ema_223000.pth`` (u_theta), ``rigging2waving_non_ema_00040000.pth`` (v_theta),
   ``v2-1_512-ema-pruned.ckpt`` (SD 2.1; only its ``first_stage_model.*`` VAE keys are read) and
   ``open_clip_pytorch_model.bin`` (OpenCLIP ViT-H-14 laion2b_s32b_b79k; open_clip or Hugging Face CLIP keys).
2. **A rig2wave folder** written by ``save_pretrained``: ``config.json`` (``format_version``, the model
   configs) + ``v_theta/u_theta/vae/clip/zero_text.safetensors`` — tiny test models or converted weights.

Pickled files are read with ``torch.load(..., weights_only=True)``: a file holding arbitrary Python objects
is refused. A ``'state_dict'`` wrapper and ``module.`` prefixes are removed; every key and shape is checked
against the model (the R2W code loads with ``strict=False``, which would silently load nothing), and a
mismatch raises WeightsError naming the file, the first offending keys and the fix.
Full-size models are built on the meta device and take the file's tensors directly (no double memory).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from rig2wave.config import from_dict, to_dict
from rig2wave.errors import WeightsError, require
from rig2wave.io.files import atomic_dir

torch = require("torch", "diffusion")

from rig2wave.diffusion.models.clip import CLIPConfig, OpenCLIP, convert_hf_clip_state_dict  # noqa: E402
from rig2wave.diffusion.models.common import seeded_init, zero_  # noqa: E402
from rig2wave.diffusion.models.unet import FrameTransformer, PixelEncoder, UNetConfig, VideoUNet  # noqa: E402
from rig2wave.diffusion.models.vae import AutoencoderKL, VAEConfig  # noqa: E402

FORMAT_VERSION = 1
CONFIG_NAME = "config.json"
#: official file names, in the order they are reported when missing (alternatives accepted for CLIP)
OFFICIAL_FILES: dict[str, tuple[str, ...]] = {
    "v_theta": ("rigging2waving_non_ema_00040000.pth",),
    "u_theta": ("unianimate_16f_32f_non_ema_223000.pth",),
    "vae": ("v2-1_512-ema-pruned.ckpt",),
    "clip": ("open_clip_pytorch_model.bin", "open_clip_model.safetensors"),
}
PRETRAINED_FILES = {"v_theta": "v_theta.safetensors", "u_theta": "u_theta.safetensors",
                    "vae": "vae.safetensors", "clip": "clip.safetensors", "zero_text": "zero_text.safetensors"}
VAE_PREFIX = "first_stage_model."
_MAX_LISTED = 5


@dataclass
class Models:
    """The four networks of the diffusion stage plus the 77 empty-text context tokens.

    ``v_theta``: R2W UNet (coarse prior encoder); ``u_theta``: UniAnimate UNet; ``vae``: SD 2.1 VAE;
    ``clip``: OpenCLIP image + text towers; ``zero_text``: (1, 77, context_dim) float32, already set on both
    UNets as their ``zero_y`` buffer.
    """

    v_theta: VideoUNet
    u_theta: VideoUNet
    vae: AutoencoderKL
    clip: OpenCLIP
    zero_text: torch.Tensor

    @torch.no_grad()
    def encode_image(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) RGB in [0, 1] -> (B, 1, embed_dim) CLIP image embedding (UniAnimate preprocessing),
        on the CLIP model's device."""
        device = self.clip.visual.conv1.weight.device
        return self.clip.encode_image(images.to(device))[:, None]


# ------------------------------------------------------------------------------------------ file reading
def read_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """Tensors of a checkpoint file (.safetensors, or a pickle read with ``weights_only=True``), with a
    ``'state_dict'`` wrapper unwrapped and ``module.`` prefixes removed."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"weights file '{path}' does not exist; put the file there or pass the right folder")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        try:
            obj = load_file(str(path))
        except Exception as exc:  # noqa: BLE001 - any parse failure means a bad file
            raise WeightsError(f"weights file '{path}' is not a readable safetensors file ({exc}); "
                               "re-download or re-convert it") from None
    else:
        try:
            obj = _torch_load(path)
        except Exception as exc:  # noqa: BLE001
            if "Unsupported global" in str(exc) or "Weights only load failed" in str(exc):
                raise WeightsError(
                    f"weights file '{path}' was refused: it holds Python objects other than tensors, and "
                    "untrusted pickles are only read with weights_only=True. Use the official checkpoint, or "
                    "re-save its state_dict with torch.save(model.state_dict(), path) or as safetensors") from None
            # torch's messages run over many lines and its unpickling one advises weights_only=False: drop it
            first = "not a tensor pickle" if "Weights only load failed" in str(exc) else \
                (str(exc).strip().splitlines() or [""])[0][:200]
            raise WeightsError(f"weights file '{path}' cannot be read ({type(exc).__name__}: {first}); it may be "
                               "truncated or not a PyTorch checkpoint: re-download it") from None
    return unwrap_state_dict(obj, path)


def _torch_load(path: Path):
    """``torch.load`` restricted to tensors; memory-mapped when the file is in torch's zip format, so the
    unused parts of a big file (the SD 2.1 UNet beside its VAE) are never read."""
    import zipfile

    mmap = zipfile.is_zipfile(path)
    return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)


def unwrap_state_dict(obj, path: str | Path) -> dict[str, torch.Tensor]:
    """The tensors of a loaded checkpoint object: nested ``'state_dict'`` wrappers unwrapped, non-tensor
    entries (e.g. ``'step'``) skipped, ``module.`` (DDP) prefixes removed. ``path`` is only for messages."""
    while isinstance(obj, Mapping) and isinstance(obj.get("state_dict"), Mapping):
        obj = obj["state_dict"]
    if not isinstance(obj, Mapping):
        raise WeightsError(f"weights file '{path}' holds a {type(obj).__name__}, not a dict of tensors")
    out = {}
    for key, val in obj.items():
        if not torch.is_tensor(val):
            continue  # e.g. a stray 'step' counter beside the tensors
        while key.startswith("module."):
            key = key[len("module."):]
        out[key] = val
    if not out:
        raise WeightsError(f"weights file '{path}' holds no tensors; is it the right file?")
    return out


def check_state_dict(model: torch.nn.Module, state: Mapping[str, torch.Tensor], path: str | Path,
                     what: str, fix: str) -> None:
    """Raise WeightsError unless ``state`` has exactly the model's keys with the model's shapes."""
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    wrong = [f"{k}: file {tuple(state[k].shape)} vs model {expected[k]}"
             for k in expected if k in state and tuple(state[k].shape) != expected[k]]
    if not (missing or unexpected or wrong):
        return
    parts = [f"weights file '{path}' does not match the {what}:"]
    for label, items in (("missing", missing), ("unexpected", unexpected), ("wrong shape", wrong)):
        if items:
            more = f" (+{len(items) - _MAX_LISTED} more)" if len(items) > _MAX_LISTED else ""
            parts.append(f"{len(items)} {label} key(s), e.g. {items[:_MAX_LISTED]}{more};")
    parts.append(f"fix: {fix}")
    raise WeightsError(" ".join(parts))


def _assign(model: torch.nn.Module, state: Mapping[str, torch.Tensor], dtype: torch.dtype,
            device: str | torch.device) -> torch.nn.Module:
    """Load checked tensors into a (meta-built) model, cast to ``dtype``, and move it to ``device``."""
    model.load_state_dict({k: v.to(dtype) for k, v in state.items()}, strict=True, assign=True)
    for mod in model.modules():  # non-persistent buffers (the UNet's zero_y) are not in any file
        for name, buf in mod.named_buffers(recurse=False):
            if buf.is_meta:
                mod.register_buffer(name, torch.zeros(buf.shape, dtype=dtype), persistent=False)
    return model.to(device=device).eval()


def _meta(build):
    with torch.device("meta"):
        return build()


# ------------------------------------------------------------------------------------------------ loaders
def load_unet(path: str | Path, variant: str, cfg: UNetConfig | None = None, device: str | torch.device = "cpu",
              dtype: torch.dtype = torch.float32, init_coarse_from_unianimate: bool = False,
              seed: int = 0) -> VideoUNet:
    """Load a video UNet checkpoint (official .pth or safetensors).

    ``init_coarse_from_unianimate=True`` (variant "r2w" only) builds v_theta from the *UniAnimate* file, as
    R2W training starts: the 15 ``local_image_embedding*`` tensors are dropped and the coarse prior encoder
    starts fresh (default init with ``seed``; ``coarse_image_embedding_after`` all zeros).
    """
    cfg = cfg or UNetConfig.full()
    state = read_state_dict(path)
    model = _meta(lambda: VideoUNet(cfg, variant))
    if init_coarse_from_unianimate:
        if variant != "r2w":
            raise WeightsError("init_coarse_from_unianimate only applies to variant 'r2w'")
        state = {k: v for k, v in state.items() if not k.startswith("local_image_embedding")}
        with seeded_init(seed):
            model.coarse_image_embedding = PixelEncoder(4, cfg.concat_dim)
            model.coarse_image_embedding_after = zero_(FrameTransformer(cfg.concat_dim))
        for name in ("coarse_image_embedding", "coarse_image_embedding_after"):
            for k, v in getattr(model, name).state_dict().items():
                state[f"{name}.{k}"] = v
    check_unet_state_dict(model, state, path)
    return _assign(model, state, dtype, device)


def check_unet_state_dict(model: VideoUNet, state: Mapping[str, torch.Tensor], path: str | Path) -> None:
    """``check_state_dict`` for a UNet, recognising the other variant's checkpoint in the message."""
    names = {"unianimate": ("UniAnimate UNet (u_theta)", OFFICIAL_FILES["u_theta"][0]),
             "r2w": ("Rigging-to-Waving UNet (v_theta)", OFFICIAL_FILES["v_theta"][0])}
    what, official = names[model.variant]
    hint = ""
    if model.variant == "unianimate" and any(k.startswith("coarse_image_embedding") for k in state):
        hint = f"this looks like the R2W checkpoint; it belongs under the name {OFFICIAL_FILES['v_theta'][0]}. "
    if model.variant == "r2w" and any(k.startswith("local_image_embedding") for k in state):
        hint = (f"this looks like the UniAnimate checkpoint; it belongs under the name {OFFICIAL_FILES['u_theta'][0]}"
                " (to train v_theta from it, use init_coarse_from_unianimate). ")
    check_state_dict(model, state, path, what,
                     f"{hint}use the official '{official}' (complete, non-EMA) or a file saved by rig2wave with "
                     "the same config")


def load_vae(path: str | Path, cfg: VAEConfig | None = None, device: str | torch.device = "cpu",
             dtype: torch.dtype = torch.float32) -> AutoencoderKL:
    """SD 2.1 VAE from ``v2-1_512-ema-pruned.ckpt`` (keys under ``first_stage_model.``) or a bare VAE file."""
    cfg = cfg or VAEConfig.full()
    state = vae_state_dict(read_state_dict(path))
    model = _meta(lambda: AutoencoderKL(cfg))
    check_state_dict(model, state, path, "SD 2.1 VAE (AutoencoderKL)",
                     f"use the official '{OFFICIAL_FILES['vae'][0]}' (its first_stage_model.* keys are read)")
    return _assign(model, state, dtype, device)


def vae_state_dict(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The VAE part of a Stable Diffusion checkpoint: ``first_stage_model.*`` keys with the prefix cut (the
    UNet and text-encoder weights are dropped); a bare VAE state_dict is returned as it is."""
    if any(k.startswith(VAE_PREFIX) for k in state):
        return {k[len(VAE_PREFIX):]: v for k, v in state.items() if k.startswith(VAE_PREFIX)}
    return dict(state)


def load_clip(path: str | Path, cfg: CLIPConfig | None = None, device: str | torch.device = "cpu",
              dtype: torch.dtype = torch.float32) -> OpenCLIP:
    """OpenCLIP ViT-H-14 from open_clip's file, or from a Hugging Face CLIPModel file/folder
    (``model.safetensors`` / ``pytorch_model.bin``), converted with ``convert_hf_clip_state_dict``."""
    cfg = cfg or CLIPConfig.full()
    path = Path(path)
    if path.is_dir():
        found = [path / n for n in ("model.safetensors", "pytorch_model.bin") if (path / n).is_file()]
        if not found:
            raise WeightsError(f"CLIP folder '{path}' holds neither model.safetensors nor pytorch_model.bin")
        path = found[0]
    state = read_state_dict(path)
    if any(k.startswith(("text_model.", "vision_model.")) for k in state):
        state = convert_hf_clip_state_dict(state)
    model = _meta(lambda: OpenCLIP(cfg))
    check_state_dict(model, state, path, "OpenCLIP ViT-H-14 image/text encoder",
                     f"use open_clip's laion2b_s32b_b79k '{OFFICIAL_FILES['clip'][0]}' or a converted HF CLIPModel")
    return _assign(model, state, dtype, device)


def _attach_text(models_zero_text: torch.Tensor, *unets: VideoUNet) -> None:
    for unet in unets:
        unet.set_text_context(models_zero_text)


def load_models(weights_dir: str | Path, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                *, unet_config: UNetConfig | None = None, vae_config: VAEConfig | None = None,
                clip_config: CLIPConfig | None = None, vae_dtype: torch.dtype = torch.float32,
                clip_dtype: torch.dtype = torch.float32, v_theta_from_unianimate: bool = False) -> Models:
    """All models from ``weights_dir``: a rig2wave folder (``config.json`` present) or the official files.

    ``dtype`` applies to both UNets (fp16/bf16 on a GPU); the VAE and CLIP default to float32 as in
    UniAnimate. The ``*_config`` arguments override the official full sizes for official-layout folders.
    ``v_theta_from_unianimate=True`` (training from UniAnimate, as the paper does) builds v_theta from the
    UniAnimate file with a fresh coarse prior encoder when the R2W file is absent.
    """
    root = Path(weights_dir)
    if not root.is_dir():
        raise WeightsError(f"weights folder '{root}' does not exist; pass --weights DIR holding "
                           f"{', '.join(n[0] for n in OFFICIAL_FILES.values())} (or a rig2wave save_pretrained folder)")
    if (root / CONFIG_NAME).is_file() and (root / PRETRAINED_FILES["v_theta"]).is_file():
        return _load_pretrained(root, device, dtype, vae_dtype, clip_dtype)
    paths, missing = {}, []
    for slot, names in OFFICIAL_FILES.items():
        hit = next((root / n for n in names if (root / n).is_file()), None)
        if hit is None and not (slot == "v_theta" and v_theta_from_unianimate):
            missing.append(f"{names[0]} ({slot})")
        paths[slot] = hit
    if missing:
        raise WeightsError(f"weights folder '{root}' lacks {len(missing)} file(s): {', '.join(missing)}. "
                           "Put the official files there under these exact names (UniAnimate: "
                           "modelscope iic/unianimate; R2W: the paper's release; OpenCLIP ViT-H-14 laion2b_s32b_b79k), "
                           f"or point to a rig2wave folder ({CONFIG_NAME} + *.safetensors, see save_pretrained)")
    clip = load_clip(paths["clip"], clip_config, device, clip_dtype)
    zero_text = clip.encode_empty_text().float()
    if paths["v_theta"] is None:  # v_theta_from_unianimate
        v_theta = load_unet(paths["u_theta"], "r2w", unet_config, device, dtype, init_coarse_from_unianimate=True)
    else:
        v_theta = load_unet(paths["v_theta"], "r2w", unet_config, device, dtype)
    u_theta = load_unet(paths["u_theta"], "unianimate", unet_config, device, dtype)
    vae = load_vae(paths["vae"], vae_config, device, vae_dtype)
    _attach_text(zero_text, v_theta, u_theta)
    return Models(v_theta, u_theta, vae, clip, zero_text)


# ------------------------------------------------------------------------------------------ rig2wave folder
def save_pretrained(models: Models, out_dir: str | Path) -> Path:
    """Write ``models`` as safetensors + ``config.json`` (format_version, configs, dtypes), atomically."""
    from safetensors.torch import save_file

    out_dir = Path(out_dir)
    config = {"format_version": FORMAT_VERSION, "kind": "rig2wave-diffusion-models",
              "v_theta": to_dict(models.v_theta.cfg), "u_theta": to_dict(models.u_theta.cfg),
              "vae": to_dict(models.vae.cfg), "clip": to_dict(models.clip.cfg),
              "files": dict(PRETRAINED_FILES)}
    tensors = {"v_theta": models.v_theta.state_dict(), "u_theta": models.u_theta.state_dict(),
               "vae": models.vae.state_dict(), "clip": models.clip.state_dict(),
               "zero_text": {"zero_text": models.zero_text}}
    with atomic_dir(out_dir) as tmp:
        for slot, state in tensors.items():
            save_file({k: v.detach().cpu().contiguous() for k, v in state.items()}, str(tmp / PRETRAINED_FILES[slot]))
        (tmp / CONFIG_NAME).write_text(json.dumps(config, indent=2) + "\n")
    return out_dir


def _load_pretrained(root: Path, device, dtype, vae_dtype, clip_dtype) -> Models:
    cfg_path = root / CONFIG_NAME
    try:
        meta = json.loads(cfg_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise WeightsError(f"'{cfg_path}' cannot be read as JSON ({type(exc).__name__}: {str(exc)[:120]}); "
                           "re-create the folder with save_pretrained") from None
    if not isinstance(meta, dict):
        raise WeightsError(f"'{cfg_path}' must hold a JSON object (format_version, v_theta, u_theta, vae, clip); "
                           "re-create the folder with save_pretrained")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise WeightsError(f"'{cfg_path}' has format_version {version!r}; this rig2wave reads {FORMAT_VERSION}. "
                           "Re-save the models with this version's save_pretrained")
    missing = [n for n in PRETRAINED_FILES.values() if not (root / n).is_file()]
    if missing:
        raise WeightsError(f"rig2wave weights folder '{root}' lacks {missing}; re-create it with save_pretrained")
    bad = [k for k in ("v_theta", "u_theta", "vae", "clip") if k in meta and not isinstance(meta[k], dict)]
    if bad:
        raise WeightsError(f"'{cfg_path}': {', '.join(bad)} must be a mapping of the model's config (found "
                           f"{', '.join(type(meta[k]).__name__ for k in bad)}); re-create the folder with save_pretrained")
    try:
        cfgs = {"v_theta": from_dict(UNetConfig, meta["v_theta"], f"{cfg_path}:v_theta"),
                "u_theta": from_dict(UNetConfig, meta["u_theta"], f"{cfg_path}:u_theta"),
                "vae": from_dict(VAEConfig, meta["vae"], f"{cfg_path}:vae"),
                "clip": from_dict(CLIPConfig, meta["clip"], f"{cfg_path}:clip")}
    except KeyError as exc:
        raise WeightsError(f"'{cfg_path}' lacks the {exc} config; re-create the folder with save_pretrained") from None
    v_theta = load_unet(root / PRETRAINED_FILES["v_theta"], "r2w", cfgs["v_theta"], device, dtype)
    u_theta = load_unet(root / PRETRAINED_FILES["u_theta"], "unianimate", cfgs["u_theta"], device, dtype)
    vae = load_vae(root / PRETRAINED_FILES["vae"], cfgs["vae"], device, vae_dtype)
    clip = load_clip(root / PRETRAINED_FILES["clip"], cfgs["clip"], device, clip_dtype)
    zt = read_state_dict(root / PRETRAINED_FILES["zero_text"]).get("zero_text")
    want = (1, cfgs["v_theta"].text_tokens, cfgs["v_theta"].context_dim)
    if zt is None or tuple(zt.shape) != want:
        raise WeightsError(f"'{root / PRETRAINED_FILES['zero_text']}' must hold 'zero_text' of shape {want}")
    zero_text = zt.float().to(device)
    _attach_text(zero_text, v_theta, u_theta)
    return Models(v_theta, u_theta, vae, clip, zero_text)


def tiny_models(seed: int = 0, zero_init: bool = False) -> Models:
    """Random tiny models of the same classes (for tests, benchmarks and CPU demos), deterministic in ``seed``.

    ``zero_init=False`` (default) gives every layer random weights, so outputs depend on every input; the
    official zero-init would make a fresh UNet output exactly zero.
    """
    ucfg = UNetConfig.tiny(zero_init=zero_init)
    with seeded_init(seed):
        v_theta = VideoUNet(ucfg, "r2w").eval()
        u_theta = VideoUNet(ucfg, "unianimate").eval()
        vae = AutoencoderKL(VAEConfig.tiny()).eval()
        clip = OpenCLIP(CLIPConfig.tiny(embed_dim=ucfg.y_dim, text_width=ucfg.context_dim)).eval()
    zero_text = clip.encode_empty_text().float()
    _attach_text(zero_text, v_theta, u_theta)
    return Models(v_theta, u_theta, vae, clip, zero_text)


__all__ = ["FORMAT_VERSION", "Models", "OFFICIAL_FILES", "check_state_dict", "check_unet_state_dict", "load_clip", "load_models",
           "load_unet", "load_vae", "read_state_dict", "save_pretrained", "tiny_models", "unwrap_state_dict",
           "vae_state_dict"]
