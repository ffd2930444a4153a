"""The FID Inception network (TensorFlow's ``inception-2015-12-05`` graph as ported by pytorch-fid,
``pt_inception-2015-12-05-6726825d.pth``), in plain torch, with that file's state_dict keys.

It is torchvision's Inception-v3 layout (``Conv2d_1a_3x3`` ... ``Mixed_7c``, ``fc`` with 1008 classes, no
``AuxLogits``; every conv is ``BasicConv2d`` = conv without bias + BatchNorm(eps=0.001) + ReLU, keys
``.conv.weight``, ``.bn.{weight,bias,running_mean,running_var}``) with the FID patches:

- ``Mixed_5b/5c/5d`` (FIDInceptionA), ``Mixed_6b..6e`` (FIDInceptionC), ``Mixed_7b`` (FIDInceptionE_1): the
  pooling branch averages with ``count_include_pad=False`` (TensorFlow ignores the zero padding);
- ``Mixed_7c`` (FIDInceptionE_2): the pooling branch is a 3x3 *max* pool (stride 1, padding 1).

``forward`` gives pytorch-fid's pool3 features: (B, 3, H, W) RGB in [0, 1] (uint8 / 255, as pytorch-fid reads
PNGs) -> bilinear resize to 299x299 (align_corners=False, no antialiasing) -> 2x - 1 -> the blocks up to
``Mixed_7c`` -> global average pool -> (B, 2048). ``fc`` is in the file and checked but not used.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rig2wave.config import check_range

BN_EPS = 0.001


@dataclass
class InceptionConfig:
    """width_div: every channel count is divided by it (1 = the official network; tiny variants use 16);
    num_classes: width of ``fc`` (1008 in the FID file); input_size: the resize before the trunk (299)."""

    width_div: int = 1
    num_classes: int = 1008
    input_size: int = 299

    @classmethod
    def full(cls, **overrides) -> InceptionConfig:
        """The FID Inception: 23,850,960 parameters (+ BatchNorm running statistics); pool3 width 2048."""
        cfg = cls(**overrides)
        cfg.validate()
        return cfg

    @classmethod
    def tiny(cls, **overrides) -> InceptionConfig:
        base = dict(width_div=16, num_classes=10)
        base.update(overrides)
        return cls.full(**base)

    def validate(self) -> None:
        check_range("InceptionConfig", "width_div", self.width_div, 1, 64)
        check_range("InceptionConfig", "num_classes", self.num_classes, 1)
        check_range("InceptionConfig", "input_size", self.input_size, 75, 4096)

    def c(self, channels: int) -> int:
        """A channel count of the official network at this config's width."""
        return max(2, channels // int(self.width_div))


class BasicConv2d(nn.Module):
    def __init__(self, c_in: int, c_out: int, **kw):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, bias=False, **kw)
        self.bn = nn.BatchNorm2d(c_out, eps=BN_EPS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.bn(self.conv(x)))


def _avg3(x: torch.Tensor) -> torch.Tensor:
    """The FID patch: 3x3 average pool, stride 1, padding 1, padded zeros not counted."""
    return F.avg_pool2d(x, kernel_size=3, stride=1, padding=1, count_include_pad=False)


class FIDInceptionA(nn.Module):
    def __init__(self, cfg: InceptionConfig, c_in: int, pool_features: int):
        super().__init__()
        c = cfg.c
        self.branch1x1 = BasicConv2d(c_in, c(64), kernel_size=1)
        self.branch5x5_1 = BasicConv2d(c_in, c(48), kernel_size=1)
        self.branch5x5_2 = BasicConv2d(c(48), c(64), kernel_size=5, padding=2)
        self.branch3x3dbl_1 = BasicConv2d(c_in, c(64), kernel_size=1)
        self.branch3x3dbl_2 = BasicConv2d(c(64), c(96), kernel_size=3, padding=1)
        self.branch3x3dbl_3 = BasicConv2d(c(96), c(96), kernel_size=3, padding=1)
        self.branch_pool = BasicConv2d(c_in, c(pool_features), kernel_size=1)
        self.out_channels = 2 * c(64) + c(96) + c(pool_features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b5 = self.branch5x5_2(self.branch5x5_1(x))
        b3 = self.branch3x3dbl_3(self.branch3x3dbl_2(self.branch3x3dbl_1(x)))
        return torch.cat([self.branch1x1(x), b5, b3, self.branch_pool(_avg3(x))], 1)


class InceptionB(nn.Module):
    """torchvision's InceptionB (``Mixed_6a``): stride-2 reduction, max-pool branch."""

    def __init__(self, cfg: InceptionConfig, c_in: int):
        super().__init__()
        c = cfg.c
        self.branch3x3 = BasicConv2d(c_in, c(384), kernel_size=3, stride=2)
        self.branch3x3dbl_1 = BasicConv2d(c_in, c(64), kernel_size=1)
        self.branch3x3dbl_2 = BasicConv2d(c(64), c(96), kernel_size=3, padding=1)
        self.branch3x3dbl_3 = BasicConv2d(c(96), c(96), kernel_size=3, stride=2)
        self.out_channels = c(384) + c(96) + c_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b3 = self.branch3x3dbl_3(self.branch3x3dbl_2(self.branch3x3dbl_1(x)))
        return torch.cat([self.branch3x3(x), b3, F.max_pool2d(x, kernel_size=3, stride=2)], 1)


class FIDInceptionC(nn.Module):
    def __init__(self, cfg: InceptionConfig, c_in: int, channels_7x7: int):
        super().__init__()
        c = cfg.c
        c7 = c(channels_7x7)
        self.branch1x1 = BasicConv2d(c_in, c(192), kernel_size=1)
        self.branch7x7_1 = BasicConv2d(c_in, c7, kernel_size=1)
        self.branch7x7_2 = BasicConv2d(c7, c7, kernel_size=(1, 7), padding=(0, 3))
        self.branch7x7_3 = BasicConv2d(c7, c(192), kernel_size=(7, 1), padding=(3, 0))
        self.branch7x7dbl_1 = BasicConv2d(c_in, c7, kernel_size=1)
        self.branch7x7dbl_2 = BasicConv2d(c7, c7, kernel_size=(7, 1), padding=(3, 0))
        self.branch7x7dbl_3 = BasicConv2d(c7, c7, kernel_size=(1, 7), padding=(0, 3))
        self.branch7x7dbl_4 = BasicConv2d(c7, c7, kernel_size=(7, 1), padding=(3, 0))
        self.branch7x7dbl_5 = BasicConv2d(c7, c(192), kernel_size=(1, 7), padding=(0, 3))
        self.branch_pool = BasicConv2d(c_in, c(192), kernel_size=1)
        self.out_channels = 4 * c(192)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b7 = self.branch7x7_3(self.branch7x7_2(self.branch7x7_1(x)))
        d = x
        for i in range(1, 6):
            d = getattr(self, f"branch7x7dbl_{i}")(d)
        return torch.cat([self.branch1x1(x), b7, d, self.branch_pool(_avg3(x))], 1)


class InceptionD(nn.Module):
    """torchvision's InceptionD (``Mixed_7a``): stride-2 reduction, max-pool branch."""

    def __init__(self, cfg: InceptionConfig, c_in: int):
        super().__init__()
        c = cfg.c
        self.branch3x3_1 = BasicConv2d(c_in, c(192), kernel_size=1)
        self.branch3x3_2 = BasicConv2d(c(192), c(320), kernel_size=3, stride=2)
        self.branch7x7x3_1 = BasicConv2d(c_in, c(192), kernel_size=1)
        self.branch7x7x3_2 = BasicConv2d(c(192), c(192), kernel_size=(1, 7), padding=(0, 3))
        self.branch7x7x3_3 = BasicConv2d(c(192), c(192), kernel_size=(7, 1), padding=(3, 0))
        self.branch7x7x3_4 = BasicConv2d(c(192), c(192), kernel_size=3, stride=2)
        self.out_channels = c(320) + c(192) + c_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b3 = self.branch3x3_2(self.branch3x3_1(x))
        b7 = x
        for i in range(1, 5):
            b7 = getattr(self, f"branch7x7x3_{i}")(b7)
        return torch.cat([b3, b7, F.max_pool2d(x, kernel_size=3, stride=2)], 1)


class FIDInceptionE(nn.Module):
    """FIDInceptionE_1 (``max_pool=False``: average pool without padding) or FIDInceptionE_2 (max pool)."""

    def __init__(self, cfg: InceptionConfig, c_in: int, max_pool: bool):
        super().__init__()
        c = cfg.c
        self.max_pool = max_pool
        self.branch1x1 = BasicConv2d(c_in, c(320), kernel_size=1)
        self.branch3x3_1 = BasicConv2d(c_in, c(384), kernel_size=1)
        self.branch3x3_2a = BasicConv2d(c(384), c(384), kernel_size=(1, 3), padding=(0, 1))
        self.branch3x3_2b = BasicConv2d(c(384), c(384), kernel_size=(3, 1), padding=(1, 0))
        self.branch3x3dbl_1 = BasicConv2d(c_in, c(448), kernel_size=1)
        self.branch3x3dbl_2 = BasicConv2d(c(448), c(384), kernel_size=3, padding=1)
        self.branch3x3dbl_3a = BasicConv2d(c(384), c(384), kernel_size=(1, 3), padding=(0, 1))
        self.branch3x3dbl_3b = BasicConv2d(c(384), c(384), kernel_size=(3, 1), padding=(1, 0))
        self.branch_pool = BasicConv2d(c_in, c(192), kernel_size=1)
        self.out_channels = c(320) + 4 * c(384) + c(192)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b3 = self.branch3x3_1(x)
        b3 = torch.cat([self.branch3x3_2a(b3), self.branch3x3_2b(b3)], 1)
        d = self.branch3x3dbl_2(self.branch3x3dbl_1(x))
        d = torch.cat([self.branch3x3dbl_3a(d), self.branch3x3dbl_3b(d)], 1)
        pool = F.max_pool2d(x, kernel_size=3, stride=1, padding=1) if self.max_pool else _avg3(x)
        return torch.cat([self.branch1x1(x), b3, d, self.branch_pool(pool)], 1)


class FIDInceptionV3(nn.Module):
    """pytorch-fid's ``fid_inception_v3()`` (see the module docstring); ``forward`` -> pool3 (B, 2048)."""

    def __init__(self, cfg: InceptionConfig | None = None):
        super().__init__()
        cfg = dataclasses.replace(cfg or InceptionConfig.full())
        cfg.validate()
        self.cfg = cfg
        c = cfg.c
        self.Conv2d_1a_3x3 = BasicConv2d(3, c(32), kernel_size=3, stride=2)
        self.Conv2d_2a_3x3 = BasicConv2d(c(32), c(32), kernel_size=3)
        self.Conv2d_2b_3x3 = BasicConv2d(c(32), c(64), kernel_size=3, padding=1)
        self.Conv2d_3b_1x1 = BasicConv2d(c(64), c(80), kernel_size=1)
        self.Conv2d_4a_3x3 = BasicConv2d(c(80), c(192), kernel_size=3)
        self.Mixed_5b = FIDInceptionA(cfg, c(192), pool_features=32)
        self.Mixed_5c = FIDInceptionA(cfg, self.Mixed_5b.out_channels, pool_features=64)
        self.Mixed_5d = FIDInceptionA(cfg, self.Mixed_5c.out_channels, pool_features=64)
        self.Mixed_6a = InceptionB(cfg, self.Mixed_5d.out_channels)
        self.Mixed_6b = FIDInceptionC(cfg, self.Mixed_6a.out_channels, channels_7x7=128)
        self.Mixed_6c = FIDInceptionC(cfg, self.Mixed_6b.out_channels, channels_7x7=160)
        self.Mixed_6d = FIDInceptionC(cfg, self.Mixed_6c.out_channels, channels_7x7=160)
        self.Mixed_6e = FIDInceptionC(cfg, self.Mixed_6d.out_channels, channels_7x7=192)
        self.Mixed_7a = InceptionD(cfg, self.Mixed_6e.out_channels)
        self.Mixed_7b = FIDInceptionE(cfg, self.Mixed_7a.out_channels, max_pool=False)
        self.Mixed_7c = FIDInceptionE(cfg, self.Mixed_7b.out_channels, max_pool=True)
        self.feature_dim = self.Mixed_7c.out_channels
        self.fc = nn.Linear(self.feature_dim, cfg.num_classes)

    @property
    def dtype(self) -> torch.dtype:
        return self.Conv2d_1a_3x3.conv.weight.dtype

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) RGB in [0, 1] -> (B, feature_dim) float32 pool3 features."""
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images have shape {tuple(images.shape)}; expected [B, 3, H, W] RGB in [0, 1]")
        s = self.cfg.input_size
        x = F.interpolate(images.float(), size=(s, s), mode="bilinear", align_corners=False)
        x = (2 * x - 1).to(self.dtype)
        x = self.Conv2d_2b_3x3(self.Conv2d_2a_3x3(self.Conv2d_1a_3x3(x)))
        x = F.max_pool2d(x, kernel_size=3, stride=2)
        x = self.Conv2d_4a_3x3(self.Conv2d_3b_1x1(x))
        x = F.max_pool2d(x, kernel_size=3, stride=2)
        for name in ("5b", "5c", "5d", "6a", "6b", "6c", "6d", "6e", "7a", "7b", "7c"):
            x = getattr(self, f"Mixed_{name}")(x)
        return x.float().mean(dim=(2, 3))


__all__ = ["FIDInceptionV3", "InceptionConfig"]
