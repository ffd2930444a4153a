"""CLIP image embeddings for image-image similarity: the OpenCLIP vision tower of
``rig2wave.diffusion.models.clip`` (the same ``open_clip_pytorch_model.bin`` that ``refine`` reads) with
open_clip's own evaluation transform, not UniAnimate's squash:

    RGB uint8 -> resize the shorter side to image_size (bicubic, antialiased, rounded back to uint8 as PIL
    does) -> center crop image_size x image_size -> [0, 1] -> CLIP mean/std -> visual tower -> L2-normalise

so that ``cos(a, b) = <e_a, e_b>`` is the CLIP similarity of two images (1 for identical inputs).
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F
from torch import nn

from rig2wave.diffusion.models.clip import CLIP_MEAN, CLIP_STD, CLIPConfig, VisionTransformer


def resize_shorter_crop(images: torch.Tensor, size: int) -> torch.Tensor:
    """open_clip's Resize(size, bicubic) + CenterCrop(size) on (B, 3, H, W) float in [0, 255] -> (B, 3, size,
    size) float in [0, 255], rounded to integers (the transform works on PIL uint8 images)."""
    h, w = images.shape[-2:]
    short, long = (h, w) if h <= w else (w, h)
    new_long = int(size * long / short)  # torchvision's rule: truncate the long side
    nh, nw = (size, new_long) if h <= w else (new_long, size)
    if (nh, nw) != (h, w):
        images = F.interpolate(images, size=(nh, nw), mode="bicubic", align_corners=False, antialias=True)
        images = images.round().clamp(0, 255)
    top = int(round((nh - size) / 2.0))
    left = int(round((nw - size) / 2.0))
    return images[..., top:top + size, left:left + size]


class CLIPImageEncoder(nn.Module):
    """The ``visual.*`` part of OpenCLIP (keys as in the open_clip file); ``forward`` -> unit embeddings."""

    def __init__(self, cfg: CLIPConfig | None = None):
        super().__init__()
        cfg = dataclasses.replace(cfg or CLIPConfig.full())
        cfg.validate()
        self.cfg = cfg
        self.visual = VisionTransformer(cfg)
        self.reset_constants()

    def reset_constants(self) -> None:
        """(Re)create the non-persistent CLIP mean/std buffers (after a meta-device build, on the CPU)."""
        with torch.device("cpu"):
            self.register_buffer("mean", torch.tensor(CLIP_MEAN).view(1, 3, 1, 1), persistent=False)
            self.register_buffer("std", torch.tensor(CLIP_STD).view(1, 3, 1, 1), persistent=False)

    @property
    def dtype(self) -> torch.dtype:
        return self.visual.conv1.weight.dtype

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) uint8 RGB (or float in [0, 255]) -> (B, 3, S, S) normalised model input."""
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images have shape {tuple(images.shape)}; expected [B, 3, H, W] RGB")
        x = resize_shorter_crop(images.float(), self.cfg.image_size) / 255.0
        return ((x - self.mean) / self.std).to(self.dtype)

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) preprocessed input -> (B, embed_dim) float32, L2-normalised."""
        e = self.visual(x).float()
        return e / e.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) uint8 RGB -> (B, embed_dim) float32, L2-normalised."""
        return self.embed(self.preprocess(images))


__all__ = ["CLIPImageEncoder", "resize_shorter_crop"]
