"""Each fast layer against a slow, literal reference (explicit softmax, per-pixel loops, torch's own MHA)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from rig2wave.diffusion.models import seeded_init
from rig2wave.diffusion.models.clip import FusedAttention
from rig2wave.diffusion.models.unet import CrossAttention, FrameTransformer, TemporalTransformer, _Ctx
from rig2wave.diffusion.models.vae import AttnBlock

G = torch.Generator().manual_seed(0)


def _attn(q, k, v):
    """softmax(q kᵀ / sqrt(d)) v for (L, d) matrices."""
    return torch.softmax(q @ k.t() / q.shape[-1] ** 0.5, dim=-1) @ v


def test_cross_attention_matches_explicit_heads():
    with seeded_init(0):
        layer = CrossAttention(16, 12, heads=2, dim_head=8, dropout=0.0).eval()
    x, ctx = torch.randn(3, 5, 16, generator=G), torch.randn(3, 7, 12, generator=G)
    out = layer(x, ctx)
    for n in range(3):
        q, k, v = layer.to_q(x[n]), layer.to_k(ctx[n]), layer.to_v(ctx[n])
        heads = [_attn(q[:, h * 8:(h + 1) * 8], k[:, h * 8:(h + 1) * 8], v[:, h * 8:(h + 1) * 8]) for h in range(2)]
        torch.testing.assert_close(out[n], layer.to_out(torch.cat(heads, dim=-1)), atol=1e-5, rtol=1e-5)


def test_attention_batch_chunking_is_exact(monkeypatch):
    import rig2wave.diffusion.models.unet as unet

    with seeded_init(0):
        layer = CrossAttention(16, None, heads=2, dim_head=8, dropout=0.0).eval()
    x = torch.randn(7, 5, 16, generator=G)
    with torch.no_grad():
        whole = layer(x)
        monkeypatch.setattr(unet, "_MAX_ATTN_BATCH", 3)
        torch.testing.assert_close(layer(x), whole, atol=1e-6, rtol=1e-6)


def test_temporal_transformer_matches_per_pixel_loop():
    with seeded_init(0):
        layer = TemporalTransformer(8, heads=2, dim_head=4, groups=2, dropout=0.0, zero_init=False).eval()
    b, f, c, h, w = 2, 3, 8, 2, 3
    x = torch.randn(b * f, c, h, w, generator=G)
    out = layer(x, _Ctx(emb=None, context=None, frames=f))
    x5 = x.reshape(b, f, c, h, w).permute(0, 2, 1, 3, 4)  # (B, C, F, h, w)
    normed = F.group_norm(x5, 2, layer.norm.weight, layer.norm.bias, eps=1e-6)  # stats over (C/G, F, h, w)
    blk = layer.transformer_blocks[0]
    for bi in range(b):
        for i in range(h):
            for j in range(w):
                seq = normed[bi, :, :, i, j]  # (C, F)
                y = layer.proj_in(seq[None])[0].t()  # Conv1d over frames -> (F, inner)
                y = blk(y[None])[0]
                y = layer.proj_out(y.t()[None])[0]  # (C, F)
                want = x5[bi, :, :, i, j] + y
                got = out.reshape(b, f, c, h, w)[bi, :, :, i, j].t()
                torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)


def test_frame_transformer_matches_literal_formula():
    with seeded_init(0):
        layer = FrameTransformer(8).eval()
    x = torch.randn(4, 5, 8, generator=G)
    pre, mlp = layer.layers[0]
    a = pre.fn
    y = pre.norm(x)
    qkv = a.to_qkv(y)
    outs = []
    for n in range(4):
        q, k, v = qkv[n].chunk(3, dim=-1)
        outs.append(torch.cat([_attn(q[:, s:s + 8], k[:, s:s + 8], v[:, s:s + 8]) for s in (0, 8)], -1))
    x1 = a.to_out(torch.stack(outs)) + x
    want = mlp.net[2](F.gelu(mlp.net[0][0](x1))) + x1
    torch.testing.assert_close(layer(x), want, atol=1e-5, rtol=1e-5)


def test_fused_attention_matches_torch_multihead_attention_layout():
    """open_clip stores nn.MultiheadAttention weights; torch's own MHA is the independent reference."""
    with seeded_init(0):
        ours = FusedAttention(16, 4).eval()
        mha = torch.nn.MultiheadAttention(16, 4, batch_first=True).eval()
    mha.load_state_dict(ours.state_dict())  # same names: in_proj_weight, in_proj_bias, out_proj.*
    x = torch.randn(2, 6, 16, generator=G)
    causal = torch.triu(torch.full((6, 6), float("-inf")), diagonal=1)
    with torch.no_grad():
        torch.testing.assert_close(ours(x, causal=True), mha(x, x, x, attn_mask=causal, need_weights=False)[0],
                                   atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(ours(x, causal=False), mha(x, x, x, need_weights=False)[0], atol=1e-5, rtol=1e-5)


def test_vae_attention_matches_explicit():
    with seeded_init(0):
        layer = AttnBlock(8, groups=2).eval()
    x = torch.randn(2, 8, 3, 4, generator=G)
    y = layer.norm(x)
    want = []
    for n in range(2):
        q, k, v = (m(y[n:n + 1])[0].reshape(8, 12).t() for m in (layer.q, layer.k, layer.v))  # (hw, C)
        want.append(_attn(q, k, v).t().reshape(1, 8, 3, 4))
    want = x + layer.proj_out(torch.cat(want))
    with torch.no_grad():
        torch.testing.assert_close(layer(x), want, atol=1e-5, rtol=1e-5)
