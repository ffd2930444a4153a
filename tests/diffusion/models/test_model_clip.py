"""Tiny OpenCLIP towers: preprocessing, pooled embedding, penultimate empty-text tokens, causal mask, HF keys."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from rig2wave.diffusion.models import CLIPConfig, OpenCLIP, convert_hf_clip_state_dict, seeded_init
from rig2wave.diffusion.models.clip import CLIP_MEAN, CLIP_STD
from rig2wave.errors import WeightsError


def tiny_clip() -> OpenCLIP:
    with seeded_init(0):
        return OpenCLIP(CLIPConfig.tiny()).eval()


def test_empty_text_ids_match_open_clip_tokenisation():
    ids = OpenCLIP(CLIPConfig.tiny(sot_id=49406 % 64, eot_id=49407 % 64)).empty_text_ids()
    assert ids.shape == (1, 77) and ids.dtype == torch.long
    full = torch.zeros(77, dtype=torch.long)
    full[0], full[1] = 49406, 49407
    with torch.device("meta"):
        full_size = OpenCLIP(CLIPConfig.full())
    assert torch.equal(full_size.empty_text_ids()[0], full)  # [49406, 49407, 0 × 75], padding 0 ("!"), not eot
    assert ids[0, 2:].eq(0).all()


def test_empty_text_is_penultimate_layer_with_ln_final_and_causal():
    clip = tiny_clip()
    with torch.no_grad():
        zt = clip.encode_empty_text()
        assert zt.shape == (1, 77, 32)
        ids = clip.empty_text_ids()
        x = clip.token_embedding(ids) + clip.positional_embedding
        x = clip.transformer.resblocks[0](x, causal=True)  # tiny has 2 blocks: penultimate = after block 0
        torch.testing.assert_close(zt, clip.ln_final(x))
        last = clip.encode_text_tokens(ids)
        assert (last - zt).abs().max() > 1e-3
        ids2 = ids.clone()
        ids2[0, 5] = 7
        changed = clip.encode_text_tokens(ids2)
        torch.testing.assert_close(changed[:, :5], last[:, :5])  # causal: earlier positions unaffected
        assert (changed[:, 5:] - last[:, 5:]).abs().max() > 1e-4


def test_encode_image_is_pooled_projected_unnormalised_after_squash():
    clip = tiny_clip()
    img = torch.rand(2, 3, 48, 40, generator=torch.Generator().manual_seed(0))  # portrait-ish, gets squashed
    with torch.no_grad():
        e = clip.encode_image(img)
        x = F.interpolate(img, size=(32, 32), mode="bilinear", align_corners=False, antialias=True)
        x = (x - torch.tensor(CLIP_MEAN).view(1, 3, 1, 1)) / torch.tensor(CLIP_STD).view(1, 3, 1, 1)
        v = clip.visual
        t = v.conv1(x).flatten(2).transpose(1, 2)
        t = torch.cat([v.class_embedding.expand(2, 1, -1), t], 1) + v.positional_embedding
        t = v.transformer(v.ln_pre(t))
        ref = v.ln_post(t[:, 0]) @ v.proj
    assert e.shape == (2, 32)
    torch.testing.assert_close(e, ref)
    assert not torch.allclose(e.norm(dim=-1), torch.ones(2))  # no L2 normalisation
    u8 = (img * 255).round().to(torch.uint8)
    with torch.no_grad():
        torch.testing.assert_close(clip.encode_image(u8), clip.encode_image(u8.float() / 255))


def test_hf_conversion_round_trip(to_hf):
    sd = tiny_clip().state_dict()
    hf = to_hf(sd)
    assert len(hf) == len(sd) + 4 * (2 + 2) + 1  # q/k/v split adds 2 entries per in_proj tensor; position_ids
    back = convert_hf_clip_state_dict(hf)
    assert set(back) == set(sd)
    assert all(torch.equal(back[k], sd[k]) for k in sd)


def test_hf_conversion_names_unknown_keys(to_hf):
    hf = to_hf(tiny_clip().state_dict())
    hf["text_model.encoder.layers.0.self_attn.rotary.weight"] = torch.zeros(1)
    with pytest.raises(WeightsError, match="rotary"):
        convert_hf_clip_state_dict(hf)
