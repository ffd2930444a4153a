"""SD 2.1 KL-f8 autoencoder (LDM layout), in plain torch.

The state_dict matches ../shared/interfaces/sd21_vae.tsv key for key (stored in ``v2-1_512-ema-pruned.ckpt``
under ``first_stage_model.``). Images are (N, 3, H, W) in [-1, 1]; latents (N, 4, H/8, W/8) already scaled by
``scale_factor`` (0.18215), i.e. what the UNet consumes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rig2wave.config import check_range
from rig2wave.errors import ConfigError


@dataclass
class VAEConfig:
    ch: int = 128
    ch_mult: tuple[int, ...] = (1, 2, 4, 4)  # len 4 -> 8× spatial downsampling
    num_res_blocks: int = 2
    in_channels: int = 3
    out_ch: int = 3
    z_channels: int = 4
    num_groups: int = 32
    scale_factor: float = 0.18215

    @classmethod
    def full(cls, **overrides) -> VAEConfig:
        """SD 2.1 sizes: 83,653,863 parameters."""
        cfg = cls(**overrides)
        cfg.validate()
        return cfg

    @classmethod
    def tiny(cls, **overrides) -> VAEConfig:
        """Same 8× factor and classes, ~100 K parameters."""
        base = dict(ch=16, ch_mult=(1, 1, 2, 2), num_res_blocks=1, num_groups=4)
        base.update(overrides)
        return cls.full(**base)

    def validate(self) -> None:
        self.ch_mult = tuple(self.ch_mult)
        for name in ("ch", "num_res_blocks", "in_channels", "out_ch", "z_channels", "num_groups"):
            check_range("VAEConfig", name, getattr(self, name), 1)
        check_range("VAEConfig", "scale_factor", self.scale_factor, 1e-6)
        if not self.ch_mult or any((self.ch * m) % self.num_groups for m in self.ch_mult):
            raise ConfigError(f"VAEConfig: every ch·ch_mult must be divisible by num_groups={self.num_groups}")

    @property
    def downsample_factor(self) -> int:
        return 2 ** (len(self.ch_mult) - 1)


def _norm(c: int, groups: int) -> nn.GroupNorm:
    return nn.GroupNorm(groups, c, eps=1e-6)


class ResnetBlock(nn.Module):
    def __init__(self, cin: int, cout: int, groups: int):
        super().__init__()
        self.norm1 = _norm(cin, groups)
        self.conv1 = nn.Conv2d(cin, cout, 3, padding=1)
        self.norm2 = _norm(cout, groups)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.nin_shortcut = nn.Conv2d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.conv1(F.silu(self.norm1(x)))
        h = self.conv2(F.silu(self.norm2(h)))
        return self.nin_shortcut(x) + h


class AttnBlock(nn.Module):
    """Single-head self-attention over the h·w positions with 1×1-conv projections."""

    def __init__(self, c: int, groups: int):
        super().__init__()
        self.norm = _norm(c, groups)
        self.q, self.k, self.v = nn.Conv2d(c, c, 1), nn.Conv2d(c, c, 1), nn.Conv2d(c, c, 1)
        self.proj_out = nn.Conv2d(c, c, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, c, h, w = x.shape
        y = self.norm(x)
        q, k, v = (m(y).reshape(n, 1, c, h * w).transpose(-1, -2) for m in (self.q, self.k, self.v))
        out = F.scaled_dot_product_attention(q, k, v).transpose(-1, -2).reshape(n, c, h, w)
        return x + self.proj_out(out)


class Downsample(nn.Module):
    """Stride-2 3×3 conv after padding (0, 1, 0, 1) (right/bottom), as in LDM."""

    def __init__(self, c: int):
        super().__init__()
        self.conv = nn.Conv2d(c, c, 3, stride=2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(F.pad(x, (0, 1, 0, 1)))


class Upsample(nn.Module):
    def __init__(self, c: int):
        super().__init__()
        self.conv = nn.Conv2d(c, c, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(F.interpolate(x, scale_factor=2.0, mode="nearest"))


class _Mid(nn.Module):
    def __init__(self, c: int, groups: int):
        super().__init__()
        self.block_1 = ResnetBlock(c, c, groups)
        self.attn_1 = AttnBlock(c, groups)
        self.block_2 = ResnetBlock(c, c, groups)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block_2(self.attn_1(self.block_1(x)))


class _Level(nn.Module):
    """One resolution level: ``block`` ResnetBlocks then an optional ``downsample``/``upsample``."""

    def __init__(self, blocks: list[nn.Module], resample: nn.Module | None, name: str):
        super().__init__()
        self.block = nn.ModuleList(blocks)
        self._resample_name = name if resample is not None else None
        if resample is not None:
            setattr(self, name, resample)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for blk in self.block:
            x = blk(x)
        return getattr(self, self._resample_name)(x) if self._resample_name else x


class Encoder(nn.Module):
    def __init__(self, cfg: VAEConfig):
        super().__init__()
        G, ch = cfg.num_groups, cfg.ch
        self.conv_in = nn.Conv2d(cfg.in_channels, ch, 3, padding=1)
        levels, cin = [], ch
        for i, m in enumerate(cfg.ch_mult):
            cout = ch * m
            blocks = []
            for _ in range(cfg.num_res_blocks):
                blocks.append(ResnetBlock(cin, cout, G))
                cin = cout
            last = i == len(cfg.ch_mult) - 1
            levels.append(_Level(blocks, None if last else Downsample(cout), "downsample"))
        self.down = nn.ModuleList(levels)
        self.mid = _Mid(cin, G)
        self.norm_out = _norm(cin, G)
        self.conv_out = nn.Conv2d(cin, 2 * cfg.z_channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.conv_in(x)
        for level in self.down:
            h = level(h)
        return self.conv_out(F.silu(self.norm_out(self.mid(h))))


class Decoder(nn.Module):
    def __init__(self, cfg: VAEConfig):
        super().__init__()
        G, ch = cfg.num_groups, cfg.ch
        cin = ch * cfg.ch_mult[-1]
        self.conv_in = nn.Conv2d(cfg.z_channels, cin, 3, padding=1)
        self.mid = _Mid(cin, G)
        levels: list[nn.Module] = []
        for i in reversed(range(len(cfg.ch_mult))):  # built coarse -> fine, stored fine (up.0) -> coarse
            cout = ch * cfg.ch_mult[i]
            blocks = []
            for _ in range(cfg.num_res_blocks + 1):
                blocks.append(ResnetBlock(cin, cout, G))
                cin = cout
            levels.insert(0, _Level(blocks, Upsample(cout) if i else None, "upsample"))
        self.up = nn.ModuleList(levels)
        self.norm_out = _norm(cin, G)
        self.conv_out = nn.Conv2d(cin, cfg.out_ch, 3, padding=1)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        h = self.mid(self.conv_in(z))
        for level in reversed(self.up):
            h = level(h)
        return self.conv_out(F.silu(self.norm_out(h)))


class AutoencoderKL(nn.Module):
    """KL autoencoder: ``encode`` images in [-1, 1] to scaled latents, ``decode`` them back."""

    def __init__(self, cfg: VAEConfig | None = None):
        super().__init__()
        cfg = dataclasses.replace(cfg or VAEConfig.full())
        cfg.validate()
        self.cfg = cfg
        self.encoder = Encoder(cfg)
        self.decoder = Decoder(cfg)
        self.quant_conv = nn.Conv2d(2 * cfg.z_channels, 2 * cfg.z_channels, 1)
        self.post_quant_conv = nn.Conv2d(cfg.z_channels, cfg.z_channels, 1)

    @property
    def dtype(self) -> torch.dtype:
        return self.post_quant_conv.weight.dtype

    def encode(self, x: torch.Tensor, sample: bool = False, generator: torch.Generator | None = None) -> torch.Tensor:
        """(N, 3, H, W) in [-1, 1] -> (N, z, H/8, W/8) latents × scale_factor.

        ``sample=False`` returns the posterior mean (deterministic); ``sample=True`` draws
        mean + std·ε with ``generator`` (the official loaders sample; the difference is small).
        H and W must be multiples of 8.
        """
        f = self.cfg.downsample_factor
        if x.dim() != 4 or x.shape[-1] % f or x.shape[-2] % f:
            raise ValueError(f"VAE input has shape {tuple(x.shape)}; expected [N, 3, H, W] with H, W multiples of {f}")
        mean, logvar = self.quant_conv(self.encoder(x.to(self.dtype))).chunk(2, dim=1)
        z = mean
        if sample:
            std = torch.exp(0.5 * logvar.clamp(-30.0, 20.0))
            eps = torch.randn(mean.shape, generator=generator, device=generator.device if generator else mean.device,
                              dtype=mean.dtype).to(mean.device)
            z = mean + std * eps
        return z * self.cfg.scale_factor

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """(N, z, h, w) scaled latents -> (N, 3, 8h, 8w) images, roughly in [-1, 1] (not clamped)."""
        return self.decoder(self.post_quant_conv(z.to(self.dtype) / self.cfg.scale_factor))

    def encode_video(self, video: torch.Tensor, chunk: int = 8, sample: bool = False,
                     generator: torch.Generator | None = None) -> torch.Tensor:
        """(B, 3, F, H, W) in [-1, 1] -> (B, z, F, H/8, W/8), ``chunk`` frames per encoder call."""
        b, c, f, h, w = video.shape
        frames = video.transpose(1, 2).reshape(b * f, c, h, w)
        z = torch.cat([self.encode(frames[i:i + chunk], sample, generator) for i in range(0, b * f, chunk)])
        return z.reshape(b, f, *z.shape[1:]).transpose(1, 2)

    def decode_video(self, z: torch.Tensor, chunk: int = 4) -> torch.Tensor:
        """(B, z, F, h, w) -> (B, 3, F, 8h, 8w), ``chunk`` frames per decoder call (bounds peak memory)."""
        b, c, f, h, w = z.shape
        frames = z.transpose(1, 2).reshape(b * f, c, h, w)
        x = torch.cat([self.decode(frames[i:i + chunk]) for i in range(0, b * f, chunk)])
        return x.reshape(b, f, *x.shape[1:]).transpose(1, 2)
