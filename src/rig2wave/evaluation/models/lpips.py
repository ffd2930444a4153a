"""LPIPS v0.1 with the AlexNet trunk (Zhang et al. 2018, "The Unreasonable Effectiveness of Deep Features as a
Perceptual Metric"), in plain torch, with the official files' state_dict keys.

Weights come from two files (``rig2wave.evaluation.models.weights``):

- the AlexNet trunk, torchvision's ``alexnet-owt-7be5be79.pth``: ``features.{0,3,6,8,10}.{weight,bias}``
  (convs 11x11/4, 5x5, 3x3, 3x3, 3x3 with 64, 192, 384, 256, 256 channels) and ``classifier.{1,4,6}.*`` (read
  for the shape check, then dropped: LPIPS never uses them);
- the linear heads, lpips' ``alex.pth``: ``lin{0..4}.model.1.weight`` of shape (1, C_l, 1, 1) (index 0 of each
  ``model`` is a parameter-free Dropout, inactive in eval mode).

The distance of two images x0, x1 (B, 3, H, W) in [-1, 1] (eq. 1 of the paper):

    d(x0, x1) = sum_l  mean_{h,w}  w_l . (y0_l - y1_l)^2,   y_l = f_l / (||f_l||_2 over channels + 1e-10)

where f_l is the l-th ReLU output (relu1..relu5) of AlexNet applied to the *scaled* input
``(x - shift) / scale`` (shift = (-.030, -.088, -.188), scale = (.458, .448, .450)). ``spatial=True`` returns
the per-pixel map instead: each layer's map upsampled bilinearly (align_corners=False) to (H, W) and summed,
so its mean over all pixels is close to (not exactly) the scalar distance; the masked LPIPS is that map's mean
inside a mask.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rig2wave.config import check_range

#: lpips' ScalingLayer constants (v0.1): x_scaled = (x - SHIFT) / SCALE, x in [-1, 1]
LPIPS_SHIFT = (-0.030, -0.088, -0.188)
LPIPS_SCALE = (0.458, 0.448, 0.450)
#: torchvision's AlexNet features: (out channels, kernel, stride, padding) of the 5 convs and their indices
ALEX_CONV_INDEX = (0, 3, 6, 8, 10)
ALEX_KERNELS = ((11, 4, 2), (5, 1, 2), (3, 1, 1), (3, 1, 1), (3, 1, 1))
NORM_EPS = 1e-10


@dataclass
class LPIPSConfig:
    """channels: the 5 conv widths of the AlexNet trunk (full: 64, 192, 384, 256, 256); classifier: the
    torchvision classifier widths (9216 = 256 x 6 x 6 -> 4096 -> 4096 -> 1000), only for the file check."""

    channels: tuple[int, int, int, int, int] = (64, 192, 384, 256, 256)
    classifier: tuple[int, int, int, int] = (9216, 4096, 4096, 1000)

    @classmethod
    def full(cls, **overrides) -> LPIPSConfig:
        """The official AlexNet LPIPS: trunk 2,469,696 parameters, heads 1,152."""
        cfg = cls(**overrides)
        cfg.validate()
        return cfg

    @classmethod
    def tiny(cls, **overrides) -> LPIPSConfig:
        base = dict(channels=(8, 12, 16, 12, 12), classifier=(12 * 36, 16, 16, 10))
        base.update(overrides)
        return cls.full(**base)

    def validate(self) -> None:
        self.channels = tuple(int(c) for c in self.channels)
        self.classifier = tuple(int(c) for c in self.classifier)
        if len(self.channels) != 5 or len(self.classifier) != 4:
            from rig2wave.errors import ConfigError

            raise ConfigError("LPIPSConfig: channels needs 5 widths and classifier 4")
        for i, c in enumerate(self.channels + self.classifier):
            check_range("LPIPSConfig", f"width[{i}]", c, 1)


class AlexNetFeatures(nn.Module):
    """torchvision's ``alexnet().features`` up to relu5 (the final max-pool is not needed), keys
    ``features.N.*``; ``forward`` returns the 5 ReLU outputs relu1..relu5."""

    def __init__(self, cfg: LPIPSConfig):
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for i, (c, (k, s, p)) in enumerate(zip(cfg.channels, ALEX_KERNELS)):
            if i in (1, 2):  # max-pools before conv2 and conv3 (indices 2 and 5)
                layers.append(nn.MaxPool2d(kernel_size=3, stride=2))
            layers += [nn.Conv2d(c_in, c, kernel_size=k, stride=s, padding=p), nn.ReLU(inplace=True)]
            c_in = c
        self.features = nn.Sequential(*layers)  # 0 conv 1 relu 2 pool 3 conv 4 relu 5 pool 6 conv ... 11 relu
        self.taps = (1, 4, 7, 9, 11)  # relu1..relu5

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        outs = []
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in self.taps:
                outs.append(x)
        return outs


class NetLinLayer(nn.Module):
    """lpips' head: ``model = [Dropout, Conv2d(C, 1, 1, bias=False)]`` (key ``model.1.weight``)."""

    def __init__(self, channels: int):
        super().__init__()
        self.model = nn.Sequential(OrderedDict([("0", nn.Dropout()), ("1", nn.Conv2d(channels, 1, 1, bias=False))]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x)


class LPIPS(nn.Module):
    """AlexNet LPIPS v0.1. State dict: ``net.features.*`` (trunk file, prefix ``net.``) + ``lin{0..4}.*`` (heads)."""

    def __init__(self, cfg: LPIPSConfig | None = None):
        super().__init__()
        cfg = dataclasses.replace(cfg or LPIPSConfig.full())
        cfg.validate()
        self.cfg = cfg
        self.net = AlexNetFeatures(cfg)
        for i, c in enumerate(cfg.channels):
            self.add_module(f"lin{i}", NetLinLayer(c))
        self.reset_constants()

    def reset_constants(self) -> None:
        """(Re)create the non-persistent ScalingLayer buffers (after a meta-device build, on the CPU)."""
        with torch.device("cpu"):
            self.register_buffer("shift", torch.tensor(LPIPS_SHIFT).view(1, 3, 1, 1), persistent=False)
            self.register_buffer("scale", torch.tensor(LPIPS_SCALE).view(1, 3, 1, 1), persistent=False)

    @property
    def lins(self) -> list[NetLinLayer]:
        return [getattr(self, f"lin{i}") for i in range(5)]

    @property
    def dtype(self) -> torch.dtype:
        return self.net.features[0].weight.dtype

    def features(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) in [-1, 1] -> the 5 channel-normalised ReLU maps y_l (B, C_l, H_l, W_l)."""
        x = ((x.to(self.shift.dtype) - self.shift) / self.scale).to(self.dtype)
        return [f / (torch.sqrt((f.float() ** 2).sum(dim=1, keepdim=True)) + NORM_EPS).to(f.dtype)
                for f in self.net(x)]

    def forward(self, x0: torch.Tensor, x1: torch.Tensor, spatial: bool = False) -> torch.Tensor:
        """Distance of (B, 3, H, W) images in [-1, 1] -> (B,) float32, or the (B, H, W) map with ``spatial``."""
        d, smap = self.distances(x0, x1, spatial)
        return smap if spatial else d

    def distances(self, x0: torch.Tensor, x1: torch.Tensor, spatial: bool = True
                  ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """One trunk pass: the (B,) distances and, with ``spatial``, the (B, H, W) per-pixel map."""
        if x0.shape != x1.shape or x0.dim() != 4 or x0.shape[1] != 3:
            raise ValueError(f"LPIPS takes two [B, 3, H, W] batches of one shape, got {tuple(x0.shape)} and "
                             f"{tuple(x1.shape)}")
        n = x0.shape[0]
        total, smap = None, None
        for lin, y in zip(self.lins, self.features(torch.cat([x0, x1]))):  # one trunk pass for both
            d = lin((y[:n] - y[n:]) ** 2).float()  # (B, 1, H_l, W_l)
            total = d.mean(dim=(1, 2, 3)) if total is None else total + d.mean(dim=(1, 2, 3))
            if spatial:
                up = F.interpolate(d, size=x0.shape[2:], mode="bilinear", align_corners=False)[:, 0]
                smap = up if smap is None else smap + up
        return total, smap


def alexnet_trunk_shapes(cfg: LPIPSConfig) -> dict[str, tuple[int, ...]]:
    """Keys and shapes of torchvision's AlexNet state dict (``alexnet-owt-7be5be79.pth``) for ``cfg``."""
    out: dict[str, tuple[int, ...]] = {}
    c_in = 3
    for idx, c, (k, _, _) in zip(ALEX_CONV_INDEX, cfg.channels, ALEX_KERNELS):
        out[f"features.{idx}.weight"] = (c, c_in, k, k)
        out[f"features.{idx}.bias"] = (c,)
        c_in = c
    widths = cfg.classifier
    for idx, (a, b) in zip((1, 4, 6), zip(widths[:-1], widths[1:])):
        out[f"classifier.{idx}.weight"] = (b, a)
        out[f"classifier.{idx}.bias"] = (b,)
    return out


__all__ = ["LPIPS", "LPIPSConfig", "LPIPS_SCALE", "LPIPS_SHIFT", "alexnet_trunk_shapes"]
