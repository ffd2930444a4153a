"""OpenCLIP ViT-H-14 image and text towers (open_clip key names, fused q/k/v), in plain torch.

The state_dict matches ../shared/interfaces/openclip_vith14.tsv (``open_clip_pytorch_model.bin``,
laion2b_s32b_b79k). UniAnimate uses two outputs:

- ``encode_image``: the pooled, projected, un-normalised image embedding of the reference, after
  UniAnimate's own preprocessing (bilinear squash to 224×224, no crop, CLIP mean/std) -> (B, embed_dim);
- ``encode_empty_text``: the 77 context tokens for "" — ids [sot, eot, 0×75], causal mask only, the first
  ``text_layers − 1`` blocks ("penultimate"), then ``ln_final`` on all positions -> (1, 77, text_width).

``convert_hf_clip_state_dict`` maps a Hugging Face ``CLIPModel`` state_dict to these names.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rig2wave.config import check_range
from rig2wave.errors import ConfigError, WeightsError

#: OpenAI CLIP normalisation, used by both open_clip and UniAnimate (vit_mean / vit_std)
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


@dataclass
class CLIPConfig:
    embed_dim: int = 1024
    image_size: int = 224
    patch_size: int = 14
    vision_width: int = 1280
    vision_layers: int = 32
    vision_heads: int = 16
    text_width: int = 1024
    text_layers: int = 24
    text_heads: int = 16
    context_length: int = 77
    vocab_size: int = 49408
    sot_id: int = 49406  # <|startoftext|>
    eot_id: int = 49407  # <|endoftext|>; padding is id 0 ("!"), as open_clip's tokenizer pads
    mlp_ratio: int = 4

    @classmethod
    def full(cls, **overrides) -> CLIPConfig:
        """ViT-H-14: 986,109,441 parameters."""
        cfg = cls(**overrides)
        cfg.validate()
        return cfg

    @classmethod
    def tiny(cls, **overrides) -> CLIPConfig:
        base = dict(embed_dim=32, image_size=32, patch_size=8, vision_width=32, vision_layers=2, vision_heads=2,
                    text_width=32, text_layers=2, text_heads=2, vocab_size=64, sot_id=62, eot_id=63)
        base.update(overrides)
        return cls.full(**base)

    def validate(self) -> None:
        for name in ("embed_dim", "image_size", "patch_size", "vision_width", "vision_layers", "vision_heads",
                     "text_width", "text_layers", "text_heads", "context_length", "vocab_size", "mlp_ratio"):
            check_range("CLIPConfig", name, getattr(self, name), 1)
        if self.image_size % self.patch_size:
            raise ConfigError(f"CLIPConfig: image_size {self.image_size} is not a multiple of patch_size")
        if self.vision_width % self.vision_heads or self.text_width % self.text_heads:
            raise ConfigError("CLIPConfig: widths must be divisible by their head counts")
        if not (0 <= self.sot_id < self.vocab_size and 0 <= self.eot_id < self.vocab_size):
            raise ConfigError(f"CLIPConfig: sot_id/eot_id must lie in [0, vocab_size={self.vocab_size})")
        if self.context_length < 2:
            raise ConfigError("CLIPConfig.context_length must be >= 2")


class FusedAttention(nn.Module):
    """Multi-head self-attention with a fused ``in_proj_weight`` (rows q, k, v) and ``out_proj``."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        self.heads = heads
        self.in_proj_weight = nn.Parameter(torch.empty(3 * width, width))
        self.in_proj_bias = nn.Parameter(torch.empty(3 * width))
        self.out_proj = nn.Linear(width, width)
        nn.init.xavier_uniform_(self.in_proj_weight)
        nn.init.zeros_(self.in_proj_bias)

    def forward(self, x: torch.Tensor, causal: bool) -> torch.Tensor:
        n, l, c = x.shape
        qkv = F.linear(x, self.in_proj_weight, self.in_proj_bias)
        q, k, v = (u.reshape(n, l, self.heads, -1).transpose(1, 2) for u in qkv.chunk(3, dim=-1))
        out = F.scaled_dot_product_attention(q, k, v, is_causal=causal)
        return self.out_proj(out.transpose(1, 2).reshape(n, l, c))


class ResidualAttentionBlock(nn.Module):
    def __init__(self, width: int, heads: int, mlp_ratio: int):
        super().__init__()
        self.ln_1 = nn.LayerNorm(width)
        self.attn = FusedAttention(width, heads)
        self.ln_2 = nn.LayerNorm(width)
        self.mlp = nn.Sequential(OrderedDict(c_fc=nn.Linear(width, mlp_ratio * width), gelu=nn.GELU(),
                                             c_proj=nn.Linear(mlp_ratio * width, width)))

    def forward(self, x: torch.Tensor, causal: bool = False) -> torch.Tensor:
        x = x + self.attn(self.ln_1(x), causal)
        return x + self.mlp(self.ln_2(x))


class Transformer(nn.Module):
    def __init__(self, width: int, layers: int, heads: int, mlp_ratio: int):
        super().__init__()
        self.resblocks = nn.ModuleList([ResidualAttentionBlock(width, heads, mlp_ratio) for _ in range(layers)])

    def forward(self, x: torch.Tensor, causal: bool = False, num_blocks: int | None = None) -> torch.Tensor:
        for block in self.resblocks[:num_blocks]:
            x = block(x, causal)
        return x


class VisionTransformer(nn.Module):
    def __init__(self, cfg: CLIPConfig):
        super().__init__()
        w = cfg.vision_width
        grid = cfg.image_size // cfg.patch_size
        scale = w ** -0.5
        self.class_embedding = nn.Parameter(scale * torch.randn(w))
        self.positional_embedding = nn.Parameter(scale * torch.randn(grid * grid + 1, w))
        self.proj = nn.Parameter(scale * torch.randn(w, cfg.embed_dim))
        self.conv1 = nn.Conv2d(3, w, cfg.patch_size, stride=cfg.patch_size, bias=False)
        self.ln_pre = nn.LayerNorm(w)
        self.transformer = Transformer(w, cfg.vision_layers, cfg.vision_heads, cfg.mlp_ratio)
        self.ln_post = nn.LayerNorm(w)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) normalised pixels -> (B, embed_dim): ln_post(class token) @ proj, not L2-normalised."""
        x = self.conv1(x).flatten(2).transpose(1, 2)  # (B, grid², w)
        cls = self.class_embedding.to(x.dtype).expand(x.shape[0], 1, -1)
        x = torch.cat([cls, x], dim=1) + self.positional_embedding.to(x.dtype)
        x = self.transformer(self.ln_pre(x))
        return self.ln_post(x[:, 0]) @ self.proj


class OpenCLIP(nn.Module):
    """Both towers of OpenCLIP ViT-H-14 (or a tiny config of the same classes)."""

    def __init__(self, cfg: CLIPConfig | None = None):
        super().__init__()
        cfg = dataclasses.replace(cfg or CLIPConfig.full())
        cfg.validate()
        self.cfg = cfg
        w = cfg.text_width
        self.positional_embedding = nn.Parameter(0.01 * torch.randn(cfg.context_length, w))
        self.text_projection = nn.Parameter(w ** -0.5 * torch.randn(w, cfg.embed_dim))
        self.logit_scale = nn.Parameter(torch.tensor(2.6592))  # log(1/0.07)
        self.visual = VisionTransformer(cfg)
        self.transformer = Transformer(w, cfg.text_layers, cfg.text_heads, cfg.mlp_ratio)
        self.token_embedding = nn.Embedding(cfg.vocab_size, w)
        self.ln_final = nn.LayerNorm(w)

    @property
    def dtype(self) -> torch.dtype:
        return self.visual.conv1.weight.dtype

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        """UniAnimate's transform: (B, 3, H, W) RGB in [0, 1] (or uint8) -> bilinear resize to
        image_size² without keeping the aspect ratio (antialiased, like PIL's bilinear), CLIP mean/std."""
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images have shape {tuple(images.shape)}; expected [B, 3, H, W] RGB")
        x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
        s = self.cfg.image_size
        x = F.interpolate(x, size=(s, s), mode="bilinear", align_corners=False, antialias=True)
        mean = torch.tensor(CLIP_MEAN, device=x.device).view(1, 3, 1, 1)
        std = torch.tensor(CLIP_STD, device=x.device).view(1, 3, 1, 1)
        return ((x - mean) / std).to(self.dtype)

    def encode_image(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) RGB in [0, 1] -> (B, embed_dim) pooled projected embedding."""
        return self.visual(self.preprocess(images))

    def empty_text_ids(self) -> torch.Tensor:
        """(1, context_length) int64: [sot, eot, 0, 0, ...] — open_clip's tokenisation of ""."""
        ids = torch.zeros(1, self.cfg.context_length, dtype=torch.long)
        ids[0, 0], ids[0, 1] = self.cfg.sot_id, self.cfg.eot_id
        return ids

    def encode_text_tokens(self, ids: torch.Tensor, num_blocks: int | None = None) -> torch.Tensor:
        """(B, L) ids -> (B, L, text_width): token + positional embedding, the first ``num_blocks`` blocks
        (None: all) with the causal mask only, then ``ln_final`` on every position (no projection)."""
        x = self.token_embedding(ids.to(self.token_embedding.weight.device)) + self.positional_embedding
        return self.ln_final(self.transformer(x, causal=True, num_blocks=num_blocks))

    @torch.no_grad()
    def encode_empty_text(self) -> torch.Tensor:
        """UniAnimate's ``zero_y``: penultimate-layer tokens of "" -> (1, context_length, text_width)."""
        return self.encode_text_tokens(self.empty_text_ids(), num_blocks=self.cfg.text_layers - 1)


# ----------------------------------------------------------------------------------- Hugging Face mapping
_HF_BLOCK = {"layer_norm1": "ln_1", "self_attn.out_proj": "attn.out_proj", "layer_norm2": "ln_2",
             "mlp.fc1": "mlp.c_fc", "mlp.fc2": "mlp.c_proj"}
_HF_TOP = {
    "text_model.embeddings.token_embedding.weight": "token_embedding.weight",
    "text_model.embeddings.position_embedding.weight": "positional_embedding",
    "text_model.final_layer_norm.weight": "ln_final.weight",
    "text_model.final_layer_norm.bias": "ln_final.bias",
    "logit_scale": "logit_scale",
    "vision_model.embeddings.patch_embedding.weight": "visual.conv1.weight",
    "vision_model.embeddings.class_embedding": "visual.class_embedding",
    "vision_model.embeddings.position_embedding.weight": "visual.positional_embedding",
    "vision_model.pre_layrnorm.weight": "visual.ln_pre.weight",
    "vision_model.pre_layrnorm.bias": "visual.ln_pre.bias",
    "vision_model.post_layernorm.weight": "visual.ln_post.weight",
    "vision_model.post_layernorm.bias": "visual.ln_post.bias",
}
_HF_TRANSPOSED = {"text_projection.weight": "text_projection", "visual_projection.weight": "visual.proj"}
_HF_TOWERS = {"text_model.encoder.layers.": "transformer.resblocks.",
              "vision_model.encoder.layers.": "visual.transformer.resblocks."}


def convert_hf_clip_state_dict(hf: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Hugging Face ``CLIPModel`` keys -> open_clip keys (q/k/v fused in that order, projections transposed,
    ``position_ids`` buffers dropped). Raises WeightsError naming keys it cannot place."""
    out: dict[str, torch.Tensor] = {}
    qkv: dict[tuple[str, str], dict[str, torch.Tensor]] = {}
    unknown = []
    for key, val in hf.items():
        if key.endswith("position_ids"):
            continue
        if key in _HF_TOP:
            out[_HF_TOP[key]] = val
            continue
        if key in _HF_TRANSPOSED:
            out[_HF_TRANSPOSED[key]] = val.t().contiguous()
            continue
        tower = next((t for t in _HF_TOWERS if key.startswith(t)), None)
        if tower is None:
            unknown.append(key)
            continue
        idx, rest = key[len(tower):].split(".", 1)
        prefix = f"{_HF_TOWERS[tower]}{idx}."
        sub, leaf = rest.rsplit(".", 1)
        if sub in ("self_attn.q_proj", "self_attn.k_proj", "self_attn.v_proj"):
            qkv.setdefault((prefix, leaf), {})[sub[10]] = val
        elif sub in _HF_BLOCK:
            out[f"{prefix}{_HF_BLOCK[sub]}.{leaf}"] = val
        else:
            unknown.append(key)
    for (prefix, leaf), parts in qkv.items():
        if set(parts) != {"q", "k", "v"}:
            unknown.append(f"{prefix}attn ({leaf}: only {sorted(parts)} of q, k, v)")
            continue
        name = "in_proj_weight" if leaf == "weight" else "in_proj_bias"
        out[f"{prefix}attn.{name}"] = torch.cat([parts["q"], parts["k"], parts["v"]], dim=0)
    if unknown:
        raise WeightsError(f"Hugging Face CLIP weights: cannot map key(s) {unknown[:5]} to open_clip names; "
                           "expected a CLIPModel state_dict (text_model.*, vision_model.*, projections)")
    return out
