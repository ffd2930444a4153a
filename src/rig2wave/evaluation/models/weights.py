"""Load the metric networks from local files only (nothing downloads).

``--metric-weights DIR`` holds the official files under their official names:

| metric | file | from |
|---|---|---|
| LPIPS heads | ``alex.pth`` | the lpips package (``lpips/weights/v0.1/alex.pth``) |
| LPIPS trunk | ``alexnet-owt-7be5be79.pth`` | torchvision's ImageNet AlexNet (IMAGENET1K_V1) |
| FID | ``pt_inception-2015-12-05-6726825d.pth`` | pytorch-fid's release ``fid_weights`` |
| CLIP | ``open_clip_pytorch_model.bin`` (or ``open_clip_model.safetensors``) | OpenCLIP ViT-H-14 laion2b_s32b_b79k, the file ``refine`` reads |

Files are read with ``weights_only=True`` (or safetensors) by ``rig2wave.diffusion.weights.read_state_dict``,
and every key and shape is checked against the network built on the meta device (a mismatch is one
WeightsError naming the file, the first offending keys and the fix). Another OpenCLIP ViT file can be given
by path (``clip_path``): its config is read from its tensor shapes.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import torch

from rig2wave.diffusion.models.clip import CLIPConfig, OpenCLIP, convert_hf_clip_state_dict
from rig2wave.diffusion.models.common import seeded_init
from rig2wave.diffusion.weights import check_state_dict, read_state_dict
from rig2wave.errors import WeightsError
from rig2wave.evaluation.models.clip_image import CLIPImageEncoder
from rig2wave.evaluation.models.inception import FIDInceptionV3, InceptionConfig
from rig2wave.evaluation.models.lpips import LPIPS, LPIPSConfig, alexnet_trunk_shapes

METRIC_FILES: dict[str, tuple[str, ...]] = {
    "lpips": ("alex.pth",),
    "alexnet": ("alexnet-owt-7be5be79.pth",),
    "fid": ("pt_inception-2015-12-05-6726825d.pth",),
    "clip": ("open_clip_pytorch_model.bin", "open_clip_model.safetensors"),
}
#: which files each metric needs
METRIC_NEEDS = {"lpips": ("lpips", "alexnet"), "fid": ("fid",), "clip": ("clip",)}
WHERE = {"lpips": "the lpips package's lpips/weights/v0.1/alex.pth",
         "alexnet": "torchvision's AlexNet IMAGENET1K_V1 weights",
         "fid": "pytorch-fid's GitHub release 'fid_weights'",
         "clip": "OpenCLIP ViT-H-14 laion2b_s32b_b79k (the file refine reads)"}


def _meta(build):
    with torch.device("meta"):
        return build()


def _assign(model: torch.nn.Module, state: Mapping[str, torch.Tensor], dtype: torch.dtype,
            device: str | torch.device) -> torch.nn.Module:
    """Checked tensors into a meta-built model (floating tensors cast to ``dtype``, BatchNorm counters kept
    integer); the non-persistent normalisation constants are rebuilt by the model's ``reset_constants``."""
    model.load_state_dict({k: v.to(dtype) if v.is_floating_point() else v for k, v in state.items()},
                          strict=True, assign=True)
    if hasattr(model, "reset_constants"):
        model.reset_constants()
    return model.to(device=device).eval()

# ---------------------------------------------------------------------------------------------- LPIPS
def lpips_state_dict(heads: Mapping[str, torch.Tensor], trunk: Mapping[str, torch.Tensor], cfg: LPIPSConfig,
                     trunk_path: str | Path) -> dict[str, torch.Tensor]:
    """The LPIPS module's state dict from the heads file (``lin{l}.model.1.weight``) and torchvision's AlexNet
    file (``features.*`` -> ``net.features.*``; ``classifier.*`` shape-checked, then dropped)."""
    expected = alexnet_trunk_shapes(cfg)
    trunk = dict(trunk)
    if any(k.startswith("net.features.") for k in trunk):  # an LPIPS module's own state dict
        trunk = {k[len("net."):]: v for k, v in trunk.items() if k.startswith("net.")}
    missing = [k for k in expected if k.startswith("features.") and k not in trunk]
    unexpected = [k for k in trunk if k not in expected]
    wrong = [f"{k}: file {tuple(v.shape)} vs {expected[k]}" for k, v in trunk.items()
             if k in expected and tuple(v.shape) != expected[k]]
    if missing or unexpected or wrong:
        raise WeightsError(f"weights file '{trunk_path}' is not torchvision's AlexNet: "
                           f"{len(missing)} missing {missing[:3]}, {len(unexpected)} unexpected {unexpected[:3]}, "
                           f"{len(wrong)} wrong shape {wrong[:3]}; fix: use '{METRIC_FILES['alexnet'][0]}' "
                           "(torchvision AlexNet IMAGENET1K_V1)")
    out = {f"net.{k}": v for k, v in trunk.items() if k.startswith("features.")}
    out.update(heads)
    return out


def load_lpips(heads_path: str | Path, trunk_path: str | Path, cfg: LPIPSConfig | None = None,
               device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> LPIPS:
    """AlexNet LPIPS v0.1 from lpips' ``alex.pth`` and torchvision's ``alexnet-owt-7be5be79.pth``."""
    cfg = cfg or LPIPSConfig.full()
    heads = read_state_dict(heads_path)
    state = lpips_state_dict(heads, read_state_dict(trunk_path), cfg, trunk_path)
    model = _meta(lambda: LPIPS(cfg))
    check_state_dict(model, state, heads_path, "LPIPS AlexNet linear heads (v0.1)",
                     f"use lpips' '{METRIC_FILES['lpips'][0]}' (keys lin0..lin4.model.1.weight), not vgg.pth or "
                     "squeeze.pth")
    return _assign(model, state, dtype, device)


# ------------------------------------------------------------------------------------------------ FID
def load_inception(path: str | Path, cfg: InceptionConfig | None = None, device: str | torch.device = "cpu",
                   dtype: torch.dtype = torch.float32) -> FIDInceptionV3:
    """pytorch-fid's FID Inception from ``pt_inception-2015-12-05-6726825d.pth`` (BatchNorm
    ``num_batches_tracked`` counters may be absent from the file; they are unused in eval mode)."""
    cfg = cfg or InceptionConfig.full()
    state = read_state_dict(path)
    model = _meta(lambda: FIDInceptionV3(cfg))
    for k, v in model.state_dict().items():
        if k.endswith("num_batches_tracked") and k not in state:
            state[k] = torch.zeros((), dtype=torch.long)
    check_state_dict(model, state, path, "FID Inception (pt_inception-2015-12-05)",
                     f"use pytorch-fid's '{METRIC_FILES['fid'][0]}'; torchvision's inception_v3 ImageNet weights "
                     "are a different network and give different FIDs")
    return _assign(model, state, dtype, device)


# ----------------------------------------------------------------------------------------------- CLIP
_HEAD_WIDTH = {1280: 80, 1408: 88, 1664: 104}  # ViT-H, ViT-g, ViT-bigG (open_clip configs); others 64


def clip_config_from_state_dict(state: Mapping[str, torch.Tensor], path: str | Path) -> CLIPConfig:
    """An OpenCLIP ViT's config read from its tensor shapes (GELU towers; class-token pooling)."""
    try:
        conv = state["visual.conv1.weight"]
        w = int(conv.shape[0])
        patch = int(conv.shape[-1])
        grid = round((state["visual.positional_embedding"].shape[0] - 1) ** 0.5)
        layers = {int(m.group(1)) for k in state if (m := re.match(r"visual\.transformer\.resblocks\.(\d+)\.", k))}
        tlayers = {int(m.group(1)) for k in state if (m := re.match(r"transformer\.resblocks\.(\d+)\.", k))}
        tw = int(state["ln_final.weight"].shape[0])
        mlp = state["visual.transformer.resblocks.0.mlp.c_fc.weight"].shape[0] / w
        cfg = CLIPConfig(embed_dim=int(state["visual.proj"].shape[1]), image_size=grid * patch, patch_size=patch,
                         vision_width=w, vision_layers=len(layers), vision_heads=w // _HEAD_WIDTH.get(w, 64),
                         text_width=tw, text_layers=len(tlayers), text_heads=max(1, tw // 64),
                         context_length=int(state["positional_embedding"].shape[0]),
                         vocab_size=int(state["token_embedding.weight"].shape[0]), mlp_ratio=int(round(mlp)))
    except (KeyError, IndexError) as exc:
        raise WeightsError(f"weights file '{path}' is not an OpenCLIP ViT checkpoint (no {exc}); give an open_clip "
                           "ViT file such as ViT-H-14's open_clip_pytorch_model.bin") from None
    if abs(mlp - cfg.mlp_ratio) > 1e-6:
        raise WeightsError(f"weights file '{path}': MLP ratio {mlp:.4f} is not an integer; this OpenCLIP "
                           "architecture is not supported (use ViT-B/L/H-14 style files)")
    cfg.sot_id, cfg.eot_id = cfg.vocab_size - 2, cfg.vocab_size - 1
    cfg.validate()
    return cfg


def load_clip_image(path: str | Path, cfg: CLIPConfig | None = None, device: str | torch.device = "cpu",
                    dtype: torch.dtype = torch.float32) -> CLIPImageEncoder:
    """The vision tower of an OpenCLIP file (open_clip or Hugging Face CLIPModel keys). The whole file is
    checked against OpenCLIP (both towers) with ``cfg`` (None: ViT-H-14 when the shapes are ViT-H-14's, else
    read from the file); only ``visual.*`` is kept."""
    path = Path(path)
    if path.is_dir():
        hit = next((path / n for n in ("model.safetensors", "pytorch_model.bin", *METRIC_FILES["clip"])
                    if (path / n).is_file()), None)
        if hit is None:
            raise WeightsError(f"CLIP folder '{path}' holds none of {METRIC_FILES['clip']}, model.safetensors, "
                               "pytorch_model.bin")
        path = hit
    state = read_state_dict(path)
    if any(k.startswith(("text_model.", "vision_model.")) for k in state):
        state = convert_hf_clip_state_dict(state)
    cfg = cfg or clip_config_from_state_dict(state, path)
    full = _meta(lambda: OpenCLIP(cfg))
    check_state_dict(full, state, path, f"OpenCLIP ViT (width {cfg.vision_width}, {cfg.vision_layers} layers)",
                     f"use open_clip's '{METRIC_FILES['clip'][0]}' (ViT-H-14 laion2b_s32b_b79k) or another "
                     "open_clip ViT file")
    model = _meta(lambda: CLIPImageEncoder(cfg))
    return _assign(model, {k: v for k, v in state.items() if k.startswith("visual.")}, dtype, device)


# ------------------------------------------------------------------------------------------- together
@dataclass
class MetricNets:
    """The loaded networks (None: that metric is not computed)."""

    lpips: LPIPS | None = None
    inception: FIDInceptionV3 | None = None
    clip: CLIPImageEncoder | None = None


def find_metric_files(weights_dir: str | Path, metrics: Iterable[str]) -> dict[str, Path]:
    """The official files the ``metrics`` need in ``weights_dir``; WeightsError listing the missing ones."""
    root = Path(weights_dir)
    if not root.is_dir():
        raise WeightsError(f"--metric-weights '{root}' is not a folder; give the folder holding "
                           f"{', '.join(n[0] for n in METRIC_FILES.values())}")
    found, missing = {}, []
    for metric in metrics:
        for slot in METRIC_NEEDS[metric]:
            hit = next((root / n for n in METRIC_FILES[slot] if (root / n).is_file()), None)
            if hit is None:
                missing.append(f"{METRIC_FILES[slot][0]} ({metric}: {WHERE[slot]})")
            found[slot] = hit
    if missing:
        raise WeightsError(f"--metric-weights '{root}' lacks {'; '.join(missing)}; put the official files there "
                           "under these exact names (nothing is downloaded), or leave that metric out with --metrics")
    return found


def load_metric_nets(weights_dir: str | Path | None, metrics: Iterable[str] = ("lpips", "fid", "clip"),
                     clip_path: str | Path | None = None, device: str | torch.device = "cpu",
                     dtype: torch.dtype = torch.float32) -> MetricNets:
    """The networks of ``metrics`` from ``weights_dir`` (official names); ``clip_path`` overrides the CLIP file."""
    metrics = list(metrics)
    need_dir = [m for m in metrics if not (m == "clip" and clip_path is not None)]
    files = find_metric_files(weights_dir, need_dir) if need_dir else {}
    nets = MetricNets()
    if "lpips" in metrics:
        nets.lpips = load_lpips(files["lpips"], files["alexnet"], device=device, dtype=dtype)
    if "fid" in metrics:
        nets.inception = load_inception(files["fid"], device=device, dtype=dtype)
    if "clip" in metrics:
        nets.clip = load_clip_image(clip_path if clip_path is not None else files["clip"], device=device, dtype=dtype)
    return nets


def tiny_metric_nets(seed: int = 0) -> MetricNets:
    """Random tiny networks of the same classes (tests, demos), deterministic in ``seed``. The tiny Inception's
    BatchNorm statistics are calibrated on one seeded random batch (otherwise the activations of a default-
    initialised 20-layer trunk shrink to ~1e-8 and every FID is ~0)."""
    with seeded_init(seed):
        lp = LPIPS(LPIPSConfig.tiny()).eval()
        for lin in lp.lins:  # the official heads are non-negative (clamped in training)
            with torch.no_grad():
                lin.model[1].weight.abs_()
        inc = FIDInceptionV3(InceptionConfig.tiny())
        bns = [m for m in inc.modules() if isinstance(m, torch.nn.BatchNorm2d)]
        for m in bns:
            m.reset_running_stats()
            m.momentum = None  # cumulative average: the statistics of the calibration batch
        with torch.no_grad():
            inc.train()(torch.rand(8, 3, 64, 64))
        for m in bns:
            m.momentum = 0.1
        inc.eval()
        clip = CLIPImageEncoder(CLIPConfig.tiny()).eval()
    return MetricNets(lp, inc, clip)


__all__ = ["METRIC_FILES", "MetricNets", "clip_config_from_state_dict", "find_metric_files", "load_clip_image",
           "load_inception", "load_lpips", "load_metric_nets", "lpips_state_dict", "tiny_metric_nets"]
