"""The UniAnimate video UNet (u_theta) and the Rigging-to-Waving variant (v_theta), in plain torch.

Written from the checkpoint manifests (../shared/interfaces/unianimate_unet.tsv, r2w_unet.tsv) and the
design notes (paper-code-notes.md §1.3, §1.4, §2.2): the state_dict has the official key names and shapes,
so ``unianimate_16f_32f_non_ema_223000.pth`` and ``rigging2waving_non_ema_00040000.pth`` load strictly.

Structure (full size): an SD2.1-style UNet (channels 320/640/1280/1280, 2 ResBlocks per level) that runs on
B·(F+1) frames; every ResBlock ends with a temporal conv block, the three highest resolutions and the middle
block carry a SpatialTransformer (self + cross attention on 77 empty-text + 4 CLIP-image tokens) and a
TemporalTransformer (self-attention over frames, no positional encoding), and a TemporalTransformer follows
the input conv. The reference (its latent + its pose) is prepended as frame 0 and dropped from the output.

Input assembly (paper Method "Coarse Animation Refinement"):
    concat = E_pose(P_1..N) [+ E_local(I_ref) (u_theta) | + E_coarse([C·(1−M), M]) (v_theta)]   (B, 8, F, h, w)
    frames 1..F: [z_t ‖ concat]  (12 ch)
    frame 0: T_ref(E_ref(z_ref)) + T_refpose(E_refpose(P_ref))  (12 ch), each encoder with its own frame
             transformer T (``randomref_embedding_after2``, ``randomref_pose2_embedding_after``), as released

Empty-text tokens: the 77 context tokens (OpenCLIP penultimate layer for "") live in the non-persistent
buffer ``zero_y`` (1, 77, context_dim) — not a state_dict entry, as in the official code. Set it with
``set_text_context(zero_text)`` (``weights.load_models`` does) or pass ``text_context=`` to ``forward``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.checkpoint import checkpoint

from rig2wave.config import check_range
from rig2wave.errors import ConfigError
from rig2wave.diffusion.models.common import zero_

VARIANTS = ("unianimate", "r2w")
#: width of the hidden convs of the pixel-space condition encoders (fixed in the official class code)
_ENC_HIDDEN = 32
#: dropout inside the per-pixel condition transformers (official Transformer_v2 settings)
_ADAPTER_DROPOUT = 0.05


@dataclass
class UNetConfig:
    """Video UNet hyper-parameters. ``full()`` gives the official UniAnimate / R2W sizes."""

    in_dim: int = 4  # latent channels of z_t
    dim: int = 320  # base channels; time-embedding width is 4·dim
    dim_mult: tuple[int, ...] = (1, 2, 4, 4)
    num_res_blocks: int = 2
    attn_scales: tuple[float, ...] = (1.0, 0.5, 0.25)  # resolutions (1 = latent size) with attention
    head_dim: int = 64  # every attention layer uses channels // head_dim heads ...
    num_heads: int = 8  # ... except the temporal transformer after the input conv (num_heads × head_dim)
    context_dim: int = 1024  # cross-attention token width (OpenCLIP ViT-H-14: 1024)
    y_dim: int = 1024  # CLIP image-embedding width
    num_tokens: int = 4  # image tokens made from the CLIP embedding
    text_tokens: int = 77  # empty-text context tokens
    concat_dim: int = 8  # channels of the pose / local / coarse condition embedding
    out_dim: int = 4  # v-prediction channels
    num_groups: int = 32  # GroupNorm groups (not stored in checkpoints)
    dropout: float = 0.1
    misc_dropout: float = 0.5  # training: per-condition drop probability (classifier-free guidance)
    p_all_zero: float = 0.1  # training: fraction of samples with every condition dropped
    p_all_keep: float = 0.1  # training: fraction of samples with every condition kept
    use_checkpoint: bool = False  # gradient checkpointing of every block while training
    zero_init: bool = True  # official zero-init of residual output layers; False gives a non-trivial random net

    @classmethod
    def full(cls, **overrides) -> UNetConfig:
        """Official sizes (1,416,564,300 parameters for u_theta, 1,416,564,588 for v_theta)."""
        return _validated(cls(**overrides))

    @classmethod
    def tiny(cls, **overrides) -> UNetConfig:
        """A few hundred K parameters, same classes; runs on a CPU in a fraction of a second."""
        base = dict(dim=16, dim_mult=(1, 2), num_res_blocks=1, attn_scales=(1.0, 0.5), head_dim=8, num_heads=2,
                    context_dim=32, y_dim=32, num_groups=4, dropout=0.0)
        base.update(overrides)
        return _validated(cls(**base))

    def validate(self) -> None:
        where = "UNetConfig"
        for name in ("in_dim", "dim", "num_res_blocks", "head_dim", "num_heads", "context_dim", "y_dim",
                     "num_tokens", "text_tokens", "concat_dim", "out_dim", "num_groups"):
            check_range(where, name, getattr(self, name), 1)
        for name in ("dropout", "misc_dropout", "p_all_zero", "p_all_keep"):
            check_range(where, name, getattr(self, name), 0.0, 1.0)
        if not self.dim_mult or any(m < 1 for m in self.dim_mult):
            raise ConfigError(f"{where}.dim_mult = {self.dim_mult!r} must be a non-empty tuple of ints >= 1")
        if self.p_all_zero + self.p_all_keep > 1:
            raise ConfigError(f"{where}: p_all_zero + p_all_keep = {self.p_all_zero + self.p_all_keep} exceeds 1")
        for c in {self.dim * m for m in self.dim_mult}:
            if c % self.num_groups:
                raise ConfigError(f"{where}: channels {c} not divisible by num_groups={self.num_groups}")
            if c % self.head_dim:
                raise ConfigError(f"{where}: channels {c} not divisible by head_dim={self.head_dim}")

    @property
    def embed_dim(self) -> int:
        return 4 * self.dim


def _validated(cfg: UNetConfig) -> UNetConfig:
    cfg.dim_mult = tuple(cfg.dim_mult)
    cfg.attn_scales = tuple(float(s) for s in cfg.attn_scales)
    cfg.validate()
    return cfg


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding ``[cos(t·ω_k), sin(t·ω_k)]``, ω_k = 10000^(−k/(dim/2)); (B,) -> (B, dim) float32."""
    half = dim // 2
    freqs = torch.pow(10000.0, -torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=1)
    return F.pad(emb, (0, dim % 2))


@dataclass
class _Ctx:
    """What every UNet layer may read besides its input: time embedding, context, frame count."""

    emb: torch.Tensor  # (B·F', E)
    context: torch.Tensor  # (B·F', L, context_dim)
    frames: int  # F' = F + 1 (reference frame included)
    skip_size: tuple[int, int] | None = None  # spatial size an Upsample must reach (next skip tensor)


# ----------------------------------------------------------------------------------------------- attention
#: attention calls are split along the batch axis above this many sequences: the temporal layers attend
#: over B·h·w sequences (12,288 for CFG at 768x512), and some CUDA kernels cap the batch grid at 65,535
_MAX_ATTN_BATCH = 32768


def _sdpa(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, dropout_p: float = 0.0) -> torch.Tensor:
    """scaled_dot_product_attention on (N, heads, L, d), in batch chunks of at most _MAX_ATTN_BATCH."""
    if q.shape[0] <= _MAX_ATTN_BATCH:
        return F.scaled_dot_product_attention(q, k, v, dropout_p=dropout_p)
    return torch.cat([F.scaled_dot_product_attention(q[i:i + _MAX_ATTN_BATCH], k[i:i + _MAX_ATTN_BATCH],
                                                     v[i:i + _MAX_ATTN_BATCH], dropout_p=dropout_p)
                      for i in range(0, q.shape[0], _MAX_ATTN_BATCH)])


class CrossAttention(nn.Module):
    """Multi-head attention; keys ``to_q/to_k/to_v`` (no bias) and ``to_out.0``. x: (N, L, query_dim)."""

    def __init__(self, query_dim: int, context_dim: int | None, heads: int, dim_head: int, dropout: float):
        super().__init__()
        inner = heads * dim_head
        self.heads = heads
        self.to_q = nn.Linear(query_dim, inner, bias=False)
        self.to_k = nn.Linear(context_dim or query_dim, inner, bias=False)
        self.to_v = nn.Linear(context_dim or query_dim, inner, bias=False)
        self.to_out = nn.Sequential(nn.Linear(inner, query_dim), nn.Dropout(dropout))

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        context = x if context is None else context
        n, lq, _ = x.shape
        q, k, v = self.to_q(x), self.to_k(context), self.to_v(context)
        q, k, v = (u.reshape(n, u.shape[1], self.heads, -1).transpose(1, 2) for u in (q, k, v))
        out = _sdpa(q, k, v)  # softmax(q kᵀ / sqrt(dim_head)) v
        return self.to_out(out.transpose(1, 2).reshape(n, lq, -1))


class GEGLU(nn.Module):
    def __init__(self, dim_in: int, dim_out: int):
        super().__init__()
        self.proj = nn.Linear(dim_in, dim_out * 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x, gate = self.proj(x).chunk(2, dim=-1)
        return x * F.gelu(gate)


class FeedForward(nn.Module):
    """GEGLU feed-forward with 4× inner width; keys ``net.0.proj``, ``net.2``."""

    def __init__(self, dim: int, dropout: float):
        super().__init__()
        self.net = nn.Sequential(GEGLU(dim, 4 * dim), nn.Dropout(dropout), nn.Linear(4 * dim, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class BasicTransformerBlock(nn.Module):
    """Pre-LN block: self-attention, attention on ``context`` (itself when None), GEGLU feed-forward."""

    def __init__(self, dim: int, heads: int, dim_head: int, context_dim: int | None, dropout: float):
        super().__init__()
        self.attn1 = CrossAttention(dim, None, heads, dim_head, dropout)
        self.ff = FeedForward(dim, dropout)
        self.attn2 = CrossAttention(dim, context_dim, heads, dim_head, dropout)
        self.norm1 = nn.LayerNorm(dim)
        self.norm2 = nn.LayerNorm(dim)
        self.norm3 = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        x = self.attn1(self.norm1(x)) + x
        x = self.attn2(self.norm2(x), context) + x
        return self.ff(self.norm3(x)) + x


class SpatialTransformer(nn.Module):
    """Per-frame transformer over the h·w tokens with cross-attention on the context (linear projections).

    Input (B·F', C, h, w); output the same shape. These are the layers R2W fine-tunes.
    """

    def __init__(self, channels: int, heads: int, dim_head: int, context_dim: int, groups: int, dropout: float,
                 zero_init: bool):
        super().__init__()
        inner = heads * dim_head
        self.norm = nn.GroupNorm(groups, channels, eps=1e-6)
        self.proj_in = nn.Linear(channels, inner)
        self.transformer_blocks = nn.ModuleList([BasicTransformerBlock(inner, heads, dim_head, context_dim, dropout)])
        self.proj_out = zero_(nn.Linear(inner, channels), zero_init)

    def forward(self, x: torch.Tensor, ctx: _Ctx) -> torch.Tensor:
        n, c, h, w = x.shape
        y = self.norm(x).permute(0, 2, 3, 1).reshape(n, h * w, c)
        y = self.proj_in(y)
        for block in self.transformer_blocks:
            y = block(y, ctx.context)
        y = self.proj_out(y).reshape(n, h, w, c).permute(0, 3, 1, 2)
        return x + y


class TemporalTransformer(nn.Module):
    """Self-attention along frames for every pixel (Conv1d 1×1 projections, no positional encoding).

    Input (B·F', C, h, w) viewed as (B, C, F', h, w); GroupNorm normalises over (C/groups, F', h, w).
    """

    def __init__(self, channels: int, heads: int, dim_head: int, groups: int, dropout: float, zero_init: bool):
        super().__init__()
        inner = heads * dim_head
        self.norm = nn.GroupNorm(groups, channels, eps=1e-6)
        self.proj_in = nn.Conv1d(channels, inner, 1)
        self.transformer_blocks = nn.ModuleList([BasicTransformerBlock(inner, heads, dim_head, None, dropout)])
        self.proj_out = zero_(nn.Conv1d(inner, channels, 1), zero_init)

    def forward(self, x: torch.Tensor, ctx: _Ctx) -> torch.Tensor:
        nf, c, h, w = x.shape
        f = ctx.frames
        b = nf // f
        x5 = x.reshape(b, f, c, h, w).transpose(1, 2)  # (B, C, F', h, w)
        y = self.norm(x5).permute(0, 3, 4, 2, 1).reshape(b * h * w, f, c)  # (B·h·w, F', C)
        y = F.linear(y, self.proj_in.weight[..., 0], self.proj_in.bias)
        for block in self.transformer_blocks:
            y = block(y)
        y = F.linear(y, self.proj_out.weight[..., 0], self.proj_out.bias)
        y = y.reshape(b, h, w, f, c).permute(0, 3, 4, 1, 2).reshape(nf, c, h, w)
        return x + y


# ---------------------------------------------------------------------------------------------- res blocks
class TemporalConvBlock(nn.Module):
    """Four (GroupNorm, SiLU, [Dropout], Conv3d k=(3,1,1)) layers along frames, residual; last conv zero-init."""

    def __init__(self, channels: int, groups: int, dropout: float, zero_init: bool):
        super().__init__()

        def conv() -> nn.Conv3d:
            return nn.Conv3d(channels, channels, (3, 1, 1), padding=(1, 0, 0))

        self.conv1 = nn.Sequential(nn.GroupNorm(groups, channels), nn.SiLU(), conv())
        self.conv2 = nn.Sequential(nn.GroupNorm(groups, channels), nn.SiLU(), nn.Dropout(dropout), conv())
        self.conv3 = nn.Sequential(nn.GroupNorm(groups, channels), nn.SiLU(), nn.Dropout(dropout), conv())
        self.conv4 = nn.Sequential(nn.GroupNorm(groups, channels), nn.SiLU(), nn.Dropout(dropout), conv())
        zero_(self.conv4[-1], zero_init)

    def forward(self, x5: torch.Tensor) -> torch.Tensor:
        return x5 + self.conv4(self.conv3(self.conv2(self.conv1(x5))))


class ResBlock(nn.Module):
    """Conv ResBlock with additive time embedding, then a temporal conv block (key ``temopral_conv`` [sic])."""

    def __init__(self, cin: int, cout: int, emb_dim: int, groups: int, dropout: float, zero_init: bool):
        super().__init__()
        self.in_layers = nn.Sequential(nn.GroupNorm(groups, cin), nn.SiLU(), nn.Conv2d(cin, cout, 3, padding=1))
        self.emb_layers = nn.Sequential(nn.SiLU(), nn.Linear(emb_dim, cout))
        self.out_layers = nn.Sequential(nn.GroupNorm(groups, cout), nn.SiLU(), nn.Dropout(dropout),
                                        zero_(nn.Conv2d(cout, cout, 3, padding=1), zero_init))
        self.skip_connection = nn.Conv2d(cin, cout, 1) if cin != cout else nn.Identity()
        self.temopral_conv = TemporalConvBlock(cout, groups, dropout, zero_init)

    def forward(self, x: torch.Tensor, ctx: _Ctx) -> torch.Tensor:
        h = self.in_layers(x) + self.emb_layers(ctx.emb)[:, :, None, None]
        h = self.skip_connection(x) + self.out_layers(h)
        nf, c, hh, ww = h.shape
        f = ctx.frames
        h5 = h.reshape(nf // f, f, c, hh, ww).transpose(1, 2)
        return self.temopral_conv(h5).transpose(1, 2).reshape(nf, c, hh, ww)


class Downsample(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.op = nn.Conv2d(channels, channels, 3, stride=2, padding=1)

    def forward(self, x: torch.Tensor, ctx: _Ctx) -> torch.Tensor:
        return self.op(x)


class Upsample(nn.Module):
    """Nearest upsampling to the next skip tensor's size (2× for even sizes), then a 3×3 conv."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor, ctx: _Ctx) -> torch.Tensor:
        size = ctx.skip_size or (2 * x.shape[-2], 2 * x.shape[-1])
        return self.conv(F.interpolate(x, size=size, mode="nearest"))


class InputConv(nn.Conv2d):
    """The 3×3 input conv (12 -> dim channels); a Conv2d taking the layer context like the other layers."""

    def forward(self, x: torch.Tensor, ctx: _Ctx) -> torch.Tensor:  # type: ignore[override]
        return super().forward(x)


# ------------------------------------------------------------------------------------- condition encoders
class PixelEncoder(nn.Sequential):
    """Pixel-resolution images -> latent resolution: Conv3×3, SiLU, AdaptiveAvgPool to 4× the latent size,
    Conv3×3/2, SiLU, Conv3×3/2 (keys ``.0 .3 .5``). (N, cin, H, W) -> (N, cout, h, w)."""

    def __init__(self, cin: int, cout: int):
        super().__init__(
            nn.Conv2d(cin, _ENC_HIDDEN, 3, padding=1), nn.SiLU(), nn.Identity(),  # 2: the pool (size per call)
            nn.Conv2d(_ENC_HIDDEN, _ENC_HIDDEN, 3, stride=2, padding=1), nn.SiLU(),
            nn.Conv2d(_ENC_HIDDEN, cout, 3, stride=2, padding=1),
        )

    def forward(self, x: torch.Tensor, latent_size: tuple[int, int]) -> torch.Tensor:  # type: ignore[override]
        x = F.silu(self[0](x))
        x = F.adaptive_avg_pool2d(x, (4 * latent_size[0], 4 * latent_size[1]))
        x = F.silu(self[3](x))
        return self[5](x)


class LatentEncoder(nn.Sequential):
    """Latent-resolution encoder of the reference latent: Conv, SiLU, Conv, SiLU, Conv (keys ``.0 .2 .4``)."""

    def __init__(self, cin: int, cout: int):
        super().__init__(
            nn.Conv2d(cin, _ENC_HIDDEN, 3, padding=1), nn.SiLU(),
            nn.Conv2d(_ENC_HIDDEN, _ENC_HIDDEN, 3, padding=1), nn.SiLU(),
            nn.Conv2d(_ENC_HIDDEN, cout, 3, padding=1),
        )


class _QKVAttention(nn.Module):
    def __init__(self, dim: int, heads: int, dim_head: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.to_qkv = nn.Linear(dim, 3 * heads * dim_head, bias=False)
        self.to_out = nn.Sequential(nn.Linear(heads * dim_head, dim), nn.Dropout(dropout))
        self.dropout = dropout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, l, _ = x.shape
        q, k, v = (u.reshape(n, l, self.heads, -1).transpose(1, 2) for u in self.to_qkv(x).chunk(3, dim=-1))
        out = _sdpa(q, k, v, self.dropout if self.training else 0.0)
        return self.to_out(out.transpose(1, 2).reshape(n, l, -1))


class _PreNorm(nn.Module):
    def __init__(self, dim: int, fn: nn.Module):
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.fn = fn

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fn(self.norm(x)) + x


class _MLP(nn.Module):
    def __init__(self, dim: int, hidden: int, dropout: float):
        super().__init__()
        self.net = nn.Sequential(nn.Sequential(nn.Linear(dim, hidden), nn.GELU()), nn.Dropout(dropout),
                                 nn.Linear(hidden, dim), nn.Dropout(dropout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x) + x


class FrameTransformer(nn.Module):
    """Per-pixel transformer over frames for the condition embeddings (2 heads of ``dim``, MLP 4·dim,
    pre-LN attention, residual MLP; keys ``layers.0.0.*``, ``layers.0.1.*``). x: (N, F, dim)."""

    def __init__(self, dim: int, heads: int = 2):
        super().__init__()
        self.layers = nn.ModuleList([nn.ModuleList([
            _PreNorm(dim, _QKVAttention(dim, heads, dim, _ADAPTER_DROPOUT)),
            _MLP(dim, 4 * dim, _ADAPTER_DROPOUT),
        ])])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for attn, mlp in self.layers:
            x = mlp(attn(x))
        return x


def _along_frames(transformer: FrameTransformer, e: torch.Tensor, b: int) -> torch.Tensor:
    """(B·F, C, h, w) per-frame embeddings -> FrameTransformer over F per pixel -> (B, C, F, h, w)."""
    bf, c, h, w = e.shape
    f = bf // b
    seq = e.reshape(b, f, c, h, w).permute(0, 3, 4, 1, 2).reshape(b * h * w, f, c)
    return transformer(seq).reshape(b, h, w, f, c).permute(0, 4, 3, 1, 2)


def _frames_to_batch(v: torch.Tensor) -> torch.Tensor:
    """(B, C, F, H, W) -> (B·F, C, H, W)."""
    b, c, f, h, w = v.shape
    return v.transpose(1, 2).reshape(b * f, c, h, w)


# --------------------------------------------------------------------------------------------------- UNet
class VideoUNet(nn.Module):
    """UniAnimate video UNet (``variant="unianimate"``, u_theta) or R2W's v_theta (``variant="r2w"``).

    The r2w variant replaces ``local_image_embedding(_after)`` by the coarse prior encoder
    ``coarse_image_embedding`` (4 input channels: [C·(1−M), M]) + ``coarse_image_embedding_after``, a
    FrameTransformer whose parameters start at zero (an identity, since all its sub-blocks are residual).
    """

    def __init__(self, cfg: UNetConfig, variant: str = "unianimate"):
        super().__init__()
        if variant not in VARIANTS:
            raise ConfigError(f"VideoUNet variant {variant!r} is unknown; use one of {VARIANTS}")
        cfg = _validated(dataclasses.replace(cfg))
        self.cfg, self.variant = cfg, variant
        E, G, zi, p = cfg.embed_dim, cfg.num_groups, cfg.zero_init, cfg.dropout
        self.time_embed = nn.Sequential(nn.Linear(cfg.dim, E), nn.SiLU(), nn.Linear(E, E))
        self.pre_image_condition = nn.Sequential(nn.Linear(cfg.y_dim, cfg.context_dim), nn.SiLU(),
                                                 nn.Linear(cfg.context_dim, cfg.num_tokens * cfg.context_dim))
        if variant == "unianimate":
            self.local_image_embedding = PixelEncoder(3, cfg.concat_dim)
            self.local_image_embedding_after = FrameTransformer(cfg.concat_dim)
        else:
            self.coarse_image_embedding = PixelEncoder(4, cfg.concat_dim)
            self.coarse_image_embedding_after = zero_(FrameTransformer(cfg.concat_dim))
        self.dwpose_embedding = PixelEncoder(3, cfg.concat_dim)
        self.dwpose_embedding_after = FrameTransformer(cfg.concat_dim)
        ref_dim = cfg.concat_dim + cfg.in_dim
        self.randomref_pose2_embedding = PixelEncoder(3, ref_dim)
        self.randomref_pose2_embedding_after = FrameTransformer(ref_dim)
        self.randomref_embedding2 = LatentEncoder(cfg.in_dim, ref_dim)
        self.randomref_embedding_after2 = FrameTransformer(ref_dim)

        def attn_layers(c: int) -> list[nn.Module]:
            return [SpatialTransformer(c, c // cfg.head_dim, cfg.head_dim, cfg.context_dim, G, p, zi),
                    TemporalTransformer(c, c // cfg.head_dim, cfg.head_dim, G, p, zi)]

        chans = [cfg.dim * m for m in cfg.dim_mult]
        self.input_blocks = nn.ModuleList([nn.ModuleList([
            InputConv(cfg.in_dim + cfg.concat_dim, cfg.dim, 3, padding=1),
            TemporalTransformer(cfg.dim, cfg.num_heads, cfg.head_dim, G, p, zi),
        ])])
        skips, c, scale = [cfg.dim], cfg.dim, 1.0
        for level, cout in enumerate(chans):
            for _ in range(cfg.num_res_blocks):
                layers = [ResBlock(c, cout, E, G, p, zi)] + (attn_layers(cout) if scale in cfg.attn_scales else [])
                c = cout
                self.input_blocks.append(nn.ModuleList(layers))
                skips.append(c)
            if level != len(chans) - 1:
                self.input_blocks.append(Downsample(c))
                skips.append(c)
                scale /= 2
        self.middle_block = nn.ModuleList([ResBlock(c, c, E, G, p, zi), *attn_layers(c), ResBlock(c, c, E, G, p, zi)])
        self.output_blocks = nn.ModuleList()
        for level, cout in reversed(list(enumerate(chans))):
            for j in range(cfg.num_res_blocks + 1):
                layers = [ResBlock(c + skips.pop(), cout, E, G, p, zi)]
                layers += attn_layers(cout) if scale in cfg.attn_scales else []
                c = cout
                if level and j == cfg.num_res_blocks:
                    layers.append(Upsample(c))
                    scale *= 2
                self.output_blocks.append(nn.ModuleList(layers))
        self.out = nn.Sequential(nn.GroupNorm(G, c), nn.SiLU(), zero_(nn.Conv2d(c, cfg.out_dim, 3, padding=1), zi))
        self.register_buffer("zero_y", torch.zeros(1, cfg.text_tokens, cfg.context_dim), persistent=False)
        #: optional torch.Generator for the training-time condition dropout (None: global RNG)
        self.dropout_generator: torch.Generator | None = None

    # ------------------------------------------------------------------------------------------ helpers
    def set_text_context(self, zero_text: torch.Tensor) -> None:
        """Set the 77 empty-text context tokens, (1, text_tokens, context_dim)."""
        want = (1, self.cfg.text_tokens, self.cfg.context_dim)
        if tuple(zero_text.shape) != want:
            raise ValueError(f"zero_text has shape {tuple(zero_text.shape)}, expected {want}")
        self.zero_y = zero_text.detach().to(device=self.out[2].weight.device, dtype=self.out[2].weight.dtype)

    def _condition_dropout(self, b: int, device: torch.device):
        """Training-time classifier-free-guidance dropout: a function zeroing a condition per sample.

        Each sample is 'all dropped' with p_all_zero, 'all kept' with p_all_keep, else every condition is
        dropped independently with misc_dropout. A dropped condition becomes zeros, exactly what the
        unconditional (None) branch feeds. Applied to the pose, local/coarse and CLIP-image embeddings; the
        reference frame (z_ref, P_ref) is never dropped, as in the released UNet. Identity in eval mode.
        """
        if not self.training:
            return lambda e: e
        cfg, g = self.cfg, self.dropout_generator
        u = torch.rand(b, generator=g)
        zero, keep = u < cfg.p_all_zero, u >= 1.0 - cfg.p_all_keep

        def drop(e: torch.Tensor) -> torch.Tensor:
            d = (torch.rand(b, generator=g) < cfg.misc_dropout) & ~keep | zero
            return e * (~d).to(device=device, dtype=e.dtype).view(b, *([1] * (e.dim() - 1)))

        return drop

    def reference_embedding(self, randomref: torch.Tensor, ref_pose: torch.Tensor | None,
                            latent_size: tuple[int, int]) -> torch.Tensor:
        """Frame 0 of the UNet input: E_ref(z_ref) [+ E_refpose(P_ref)] -> (B, concat_dim + in_dim, 1, h, w).

        As the released ``forward`` composes it, each encoder runs through *its own* frame transformer and
        the two results are added::

            randomref_embedding_after2(randomref_embedding2(z_ref))
              + randomref_pose2_embedding_after(randomref_pose2_embedding(P_ref))

        ``randomref`` (B, in_dim, >=1, h, w): only frame 0 is read; ``ref_pose`` (B, 3, 1, H, W) or None
        (no pose given: the latent term alone). No condition dropout here: the released training keeps the
        reference branch whenever the reference is given.
        """
        dtype = self.out[2].weight.dtype
        b = randomref.shape[0]
        ref = _along_frames(self.randomref_embedding_after2, self.randomref_embedding2(randomref[:, :, 0].to(dtype)), b)
        if ref_pose is not None:
            e = self.randomref_pose2_embedding(ref_pose[:, :, 0].to(dtype), latent_size)
            ref = ref + _along_frames(self.randomref_pose2_embedding_after, e, b)
        return ref

    def _run(self, layers: nn.Module, h: torch.Tensor, ctx: _Ctx) -> torch.Tensor:
        for layer in layers if isinstance(layers, nn.ModuleList) else [layers]:
            if self.cfg.use_checkpoint and self.training and torch.is_grad_enabled():
                h = checkpoint(layer, h, ctx, use_reentrant=False)
            else:
                h = layer(h, ctx)
        return h

    # ------------------------------------------------------------------------------------------ forward
    def forward(self, x: torch.Tensor, t: torch.Tensor, image: torch.Tensor | None = None,
                dwpose: torch.Tensor | None = None, randomref: torch.Tensor | None = None,
                local_image: torch.Tensor | None = None, coarse_image: torch.Tensor | None = None,
                y=None, fps=None, text_context: torch.Tensor | None = None) -> torch.Tensor:
        """v-prediction for a latent video.

        x: (B, 4, F, h, w) noisy latents; t: (B,) int64 timesteps (a scalar is broadcast);
        image: (B, 1, y_dim) CLIP image embedding of the reference; dwpose: (B, 3, F+1, H, W) poses in [0, 1],
        frame 0 = reference pose; randomref: (B, 4, ≥1, h, w) reference latent (frame 0 read);
        local_image: (B, 3, F, H, W) in [0, 1] (unianimate only); coarse_image: (B, 4, F, H, W) =
        [C·(1−M), M] (r2w only). H, W = 8·h, 8·w pixels. ``None`` = that condition absent (zeros).
        ``y`` and ``fps`` are accepted and ignored, as in the official class.
        Returns (B, out_dim, F, h, w); the prepended reference frame is dropped.
        """
        cfg = self.cfg
        b, c_in, f, h, w = x.shape
        if c_in != cfg.in_dim:
            raise ValueError(f"x has {c_in} channels, expected {cfg.in_dim} (shape [B, C, F, h, w])")
        if local_image is not None and self.variant != "unianimate":
            raise ValueError("local_image is a UniAnimate (u_theta) input; the r2w model takes coarse_image")
        if coarse_image is not None and self.variant != "r2w":
            raise ValueError("coarse_image is an r2w (v_theta) input; the UniAnimate model takes local_image")
        dtype, device = self.out[2].weight.dtype, x.device
        x = x.to(dtype)
        t = torch.as_tensor(t, device=device)
        t = t.reshape(1).expand(b) if t.numel() == 1 else t.reshape(b)
        drop = self._condition_dropout(b, device)
        lat = (h, w)

        concat = x.new_zeros(b, cfg.concat_dim, f, h, w)
        ref_pose = None
        if dwpose is not None:
            _check_frames("dwpose", dwpose, f + 1)
            ref_pose, pose = dwpose[:, :, :1].to(dtype), dwpose[:, :, 1:].to(dtype)
            e = self.dwpose_embedding(_frames_to_batch(pose), lat)
            concat = concat + drop(_along_frames(self.dwpose_embedding_after, e, b))
        for name, cond in (("local_image", local_image), ("coarse_image", coarse_image)):
            if cond is not None:
                _check_frames(name, cond, f)
                enc, after = getattr(self, f"{name}_embedding"), getattr(self, f"{name}_embedding_after")
                e = enc(_frames_to_batch(cond.to(dtype)), lat)
                concat = concat + drop(_along_frames(after, e, b))

        ref = self.reference_embedding(randomref, ref_pose, lat) if randomref is not None \
            else x.new_zeros(b, cfg.concat_dim + cfg.in_dim, 1, h, w)

        h0 = _frames_to_batch(torch.cat([ref, torch.cat([x, concat], dim=1)], dim=2))  # (B·(F+1), 12, h, w)
        frames = f + 1
        emb = self.time_embed(timestep_embedding(t, cfg.dim).to(dtype)).repeat_interleave(frames, dim=0)
        text = self.zero_y if text_context is None else text_context
        text = text.to(device=device, dtype=dtype).expand(b, -1, -1)
        if image is not None:
            tokens = drop(self.pre_image_condition(image.to(dtype)).reshape(b, cfg.num_tokens, cfg.context_dim))
        else:
            tokens = x.new_zeros(b, cfg.num_tokens, cfg.context_dim)
        context = torch.cat([text, tokens], dim=1).repeat_interleave(frames, dim=0)
        ctx = _Ctx(emb, context, frames)

        hs = []
        hcur = h0
        for block in self.input_blocks:
            hcur = self._run(block, hcur, ctx)
            hs.append(hcur)
        hcur = self._run(self.middle_block, hcur, ctx)
        for block in self.output_blocks:
            hcur = torch.cat([hcur, hs.pop()], dim=1)
            # a fresh context per block: checkpointed layers are re-run in backward with the args they got
            block_ctx = dataclasses.replace(ctx, skip_size=tuple(hs[-1].shape[-2:]) if hs else None)
            hcur = self._run(block, hcur, block_ctx)
        out = self.out(hcur)
        out = out.reshape(b, frames, cfg.out_dim, h, w).transpose(1, 2)
        return out[:, :, 1:]


def _check_frames(name: str, v: torch.Tensor, frames: int) -> None:
    if v.dim() != 5 or v.shape[2] != frames:
        raise ValueError(f"{name} has shape {tuple(v.shape)}; expected [B, C, {frames}, H, W]")


def spatial_trainable_parameter_names(model: VideoUNet) -> list[str]:
    """Names of the parameters R2W fine-tunes (``train_layers: spatial``): every SpatialTransformer parameter
    plus the coarse prior encoder (r2w variant), in state_dict order."""
    prefixes = [name + "." for name, m in model.named_modules() if isinstance(m, SpatialTransformer)]
    prefixes += ["coarse_image_embedding.", "coarse_image_embedding_after."]
    return [n for n, _ in model.named_parameters() if any(n.startswith(pfx) for pfx in prefixes)]


def mark_trainable_for_r2w(model: VideoUNet) -> int:
    """Freeze everything except ``spatial_trainable_parameter_names``; returns the trainable parameter count."""
    keep = set(spatial_trainable_parameter_names(model))
    total = 0
    for n, prm in model.named_parameters():
        prm.requires_grad_(n in keep)
        total += prm.numel() if n in keep else 0
    return total
