"""Tiny VideoUNet: golden values, determinism, condition handling, temporal mixing, CFG dropout, checkpointing."""

from __future__ import annotations

import pytest
import torch

from rig2wave.diffusion.models import UNetConfig, VideoUNet, mark_trainable_for_r2w, seeded_init
from rig2wave.diffusion.models.unet import timestep_embedding

B, F, h, w = 1, 4, 8, 8


def build(variant: str, seed: int = 0, **overrides) -> VideoUNet:
    with seeded_init(seed):
        return VideoUNet(UNetConfig.tiny(zero_init=False, **overrides), variant).eval()


def inputs(variant: str, seed: int = 1, frames: int = F) -> dict:
    g = torch.Generator().manual_seed(seed)
    d = dict(x=torch.randn(B, 4, frames, h, w, generator=g), t=torch.tensor([500]),
             image=torch.randn(B, 1, 32, generator=g), dwpose=torch.rand(B, 3, frames + 1, 8 * h, 8 * w, generator=g),
             randomref=torch.randn(B, 4, frames, h, w, generator=g))
    if variant == "r2w":
        d["coarse_image"] = torch.rand(B, 4, frames, 8 * h, 8 * w, generator=g)
    else:
        d["local_image"] = torch.rand(B, 3, frames, 8 * h, 8 * w, generator=g)
    return d


# seeded tiny models on fixed inputs: out.flatten()[[0, 17, 100, 255]], mean, std (float64); regression guard,
# re-recorded when the reference frame became T_ref(E_ref) + T_refpose(E_refpose) (issue 10)
GOLDEN = {
    "unianimate": ([-0.3967344, -0.1875978, -0.2431199, -0.4295206], 0.0056786300, 0.3849504361),
    "r2w": ([-0.5752155, 0.2422646, -0.1171792, 0.5698537], -0.0126322911, 0.2960548182),
}


@pytest.mark.parametrize("variant", ["unianimate", "r2w"])
def test_golden_values_and_determinism(variant):
    model = build(variant)
    with torch.no_grad():
        out = model(**inputs(variant))
        again = build(variant)(**inputs(variant))
    assert out.shape == (B, 4, F, h, w)
    assert torch.equal(out, again)
    vals, mean, std = GOLDEN[variant]
    torch.testing.assert_close(out.flatten()[[0, 17, 100, 255]], torch.tensor(vals), atol=1e-4, rtol=1e-4)
    assert abs(out.double().mean().item() - mean) < 1e-5 and abs(out.double().std().item() - std) < 1e-5


def test_tiny_config_is_small():
    n = sum(p.numel() for p in build("r2w").parameters())
    assert 100_000 < n < 1_000_000


def test_official_zero_init_gives_zero_output_and_identity_coarse_transformer():
    with seeded_init(0):
        model = VideoUNet(UNetConfig.tiny(), "r2w").eval()  # zero_init=True, as the official class
    with torch.no_grad():
        assert torch.count_nonzero(model(**inputs("r2w"))) == 0
        seq = torch.randn(5, 3, 8)
        assert torch.equal(model.coarse_image_embedding_after(seq), seq)


def test_unconditional_branch_and_each_condition_matter():
    model = build("r2w")
    d = inputs("r2w")
    with torch.no_grad():
        full = model(**d)
        uncond = model(d["x"], d["t"])
        for name in ("image", "dwpose", "randomref", "coarse_image"):
            partial = model(**{k: v for k, v in d.items() if k != name})
            assert (partial - full).abs().max() > 1e-4, name
    assert (full - uncond).abs().max() > 1e-3


def test_reference_pose_is_read_only_with_the_reference_latent():
    model = build("unianimate")
    d = inputs("unianimate")
    d2 = dict(d, dwpose=d["dwpose"].clone())
    d2["dwpose"][:, :, 0] = 1 - d2["dwpose"][:, :, 0]  # change P_ref only
    with torch.no_grad():
        assert (model(**d) - model(**d2)).abs().max() > 1e-4
        d.pop("randomref"), d2.pop("randomref")
        torch.testing.assert_close(model(**d), model(**d2), atol=0, rtol=0)
        # only frame 0 of randomref is read
        d = inputs("unianimate")
        d3 = dict(d, randomref=d["randomref"].clone())
        d3["randomref"][:, :, 1:] = 0
        torch.testing.assert_close(model(**d), model(**d3), atol=0, rtol=0)


def test_temporal_layers_mix_frames_and_any_frame_count_works():
    model = build("r2w")
    d = inputs("r2w")
    d2 = dict(d, x=d["x"].clone())
    d2["x"][:, :, 3] += 1.0
    with torch.no_grad():
        diff = (model(**d) - model(**d2)).abs()
        assert diff[:, :, 0].max() > 1e-5  # frame 3 reaches frame 0 through temporal attention/convs
        for frames in (1, 3):
            assert model(**inputs("r2w", frames=frames)).shape == (B, 4, frames, h, w)


def test_odd_latent_sizes_and_scalar_t():
    model = build("unianimate")
    x = torch.randn(2, 4, 2, 6, 10)
    with torch.no_grad():
        out = model(x, 10, dwpose=torch.rand(2, 3, 3, 48, 80), randomref=torch.randn(2, 4, 1, 6, 10))
    assert out.shape == (2, 4, 2, 6, 10)


def test_wrong_condition_for_variant_and_bad_shapes_raise():
    u, v = build("unianimate"), build("r2w")
    d = inputs("r2w")
    with pytest.raises(ValueError, match="coarse_image"):
        u(d["x"], d["t"], coarse_image=d["coarse_image"])
    with pytest.raises(ValueError, match="local_image"):
        v(d["x"], d["t"], local_image=torch.rand(B, 3, F, 64, 64))
    with pytest.raises(ValueError, match="dwpose"):
        v(d["x"], d["t"], dwpose=d["dwpose"][:, :, 1:])  # forgot P_ref
    with pytest.raises(ValueError, match="channels"):
        v(d["x"][:, :3], d["t"])


def test_text_context_buffer_is_used_and_not_in_state_dict():
    model = build("r2w")
    assert "zero_y" not in model.state_dict()
    d = inputs("r2w")
    with torch.no_grad():
        a = model(**d)
        model.set_text_context(torch.randn(1, 77, 32, generator=torch.Generator().manual_seed(3)))
        b = model(**d)
        c = model(**d, text_context=torch.zeros(1, 77, 32))
    assert (a - b).abs().max() > 1e-4
    torch.testing.assert_close(a, c, atol=0, rtol=0)
    with pytest.raises(ValueError, match="zero_text"):
        model.set_text_context(torch.zeros(1, 76, 32))


def _no_module_dropout(model: VideoUNet) -> VideoUNet:
    """Isolate the condition dropout from the layers' own dropout (attention / MLP) in train mode."""
    for m in model.modules():
        if isinstance(m, torch.nn.Dropout):
            m.p = 0.0
        if hasattr(m, "dropout") and isinstance(m.dropout, float):
            m.dropout = 0.0
    return model


def test_training_dropout_all_zero_drops_every_condition_but_the_reference():
    """p_all_zero = 1: pose frames, coarse input and CLIP tokens are zeroed; the reference frame (z_ref and
    P_ref) is kept, as the released UNet applies no dropout to it."""
    model = _no_module_dropout(build("r2w", p_all_zero=1.0, p_all_keep=0.0))
    d = inputs("r2w")
    with torch.no_grad():
        uncond = model(d["x"], d["t"])
        model.train()
        dropped = model(**d)
        other = dict(d, image=d["image"] + 1, coarse_image=1 - d["coarse_image"], dwpose=d["dwpose"].clone())
        other["dwpose"][:, :, 1:] = 1 - other["dwpose"][:, :, 1:]  # the pose frames, not P_ref
        dropped_other = model(**other)
        no_ref = model(**{k: v for k, v in d.items() if k != "randomref"})
    torch.testing.assert_close(dropped, dropped_other, atol=1e-6, rtol=1e-5)  # dropped inputs do not matter
    torch.testing.assert_close(no_ref, uncond, atol=1e-6, rtol=1e-5)
    assert (dropped - uncond).abs().max() > 1e-3  # the reference stays in


def test_reference_frame_composition_matches_the_released_forward():
    """Frame 0 = T_ref(E_ref(z_ref)) + T_refpose(E_refpose(P_ref)), each encoder with its own frame
    transformer (UNetSD_UniAnimate / UNetSD_Rigging2Waving). The old composition T_ref(E_ref + E_refpose)
    never ran randomref_pose2_embedding_after and fails both checks."""
    from rig2wave.diffusion.models.unet import _along_frames

    for variant in ("unianimate", "r2w"):
        model = build(variant)
        d = inputs(variant)
        lat = (h, w)
        with torch.no_grad():
            e_ref = model.randomref_embedding2(d["randomref"][:, :, 0])
            e_pose = model.randomref_pose2_embedding(d["dwpose"][:, :, 0], lat)
            hand = (_along_frames(model.randomref_embedding_after2, e_ref, B)
                    + _along_frames(model.randomref_pose2_embedding_after, e_pose, B))
            got = model.reference_embedding(d["randomref"], d["dwpose"][:, :, :1], lat)
            torch.testing.assert_close(got, hand, atol=0, rtol=0)
            old = _along_frames(model.randomref_embedding_after2, e_ref + e_pose, B)
            assert (old - hand).abs().max() > 1e-3

            # the full forward reads it: perturbing only randomref_pose2_embedding_after changes the output
            before = model(**d)
            for prm in model.randomref_pose2_embedding_after.parameters():
                prm.add_(0.05 * torch.randn(prm.shape, generator=torch.Generator().manual_seed(prm.numel())))
            after = model(**d)
            assert (after - before).abs().max() > 1e-4, variant
            # ... and it is not read without P_ref or without the reference latent
            no_pose = {k: v for k, v in d.items() if k != "dwpose"}
            no_ref = {k: v for k, v in d.items() if k != "randomref"}
            model2 = build(variant)
            torch.testing.assert_close(model(**no_pose), model2(**no_pose), atol=0, rtol=0)
            torch.testing.assert_close(model(**no_ref), model2(**no_ref), atol=0, rtol=0)


def test_reference_frame_is_frame_zero_of_the_unet_input():
    """The model output equals a forward whose frame 0 is the hand-composed reference: checked by swapping
    the model's reference_embedding for the hand composition."""
    from rig2wave.diffusion.models.unet import _along_frames

    model = build("r2w")
    d = inputs("r2w")
    with torch.no_grad():
        expected = model(**d)

        def hand(randomref, ref_pose, lat):
            e_ref = model.randomref_embedding2(randomref[:, :, 0])
            e_pose = model.randomref_pose2_embedding(ref_pose[:, :, 0], lat)
            return (_along_frames(model.randomref_embedding_after2, e_ref, B)
                    + _along_frames(model.randomref_pose2_embedding_after, e_pose, B))

        model.reference_embedding = hand
        torch.testing.assert_close(model(**d), expected, atol=0, rtol=0)
        model.reference_embedding = lambda *a: hand(*a) + 0.1  # the forward really reads frame 0 from it
        assert (model(**d) - expected).abs().max() > 1e-4


def test_training_dropout_is_seeded_by_generator():
    model = _no_module_dropout(build("r2w", misc_dropout=0.5, p_all_zero=0.0, p_all_keep=0.0))
    model.train()
    d = inputs("r2w")
    outs = []
    with torch.no_grad():
        for _ in range(2):
            model.dropout_generator = torch.Generator().manual_seed(7)
            outs.append(model(**d))
    torch.testing.assert_close(outs[0], outs[1], atol=0, rtol=0)


def test_gradient_checkpointing_gives_the_same_gradients():
    grads = []
    for ckpt in (False, True):
        model = build("r2w", use_checkpoint=ckpt, p_all_zero=0.0, p_all_keep=1.0)
        model.train()
        for m in model.modules():
            if hasattr(m, "dropout") and isinstance(m.dropout, float):
                m.dropout = 0.0
            if isinstance(m, torch.nn.Dropout):
                m.p = 0.0
        n = mark_trainable_for_r2w(model)
        assert n == sum(p.numel() for p in model.parameters() if p.requires_grad) > 0
        g = torch.Generator().manual_seed(0)
        x = torch.randn(1, 4, 2, 5, 7, generator=g)  # odd latent size: 5x7 -> 3x4 -> upsampled back to 5x7
        model(x, torch.tensor([10]), dwpose=torch.rand(1, 3, 3, 40, 56, generator=g),
              coarse_image=torch.rand(1, 4, 2, 40, 56, generator=g), randomref=x).square().mean().backward()
        grads.append({k: p.grad.clone() for k, p in model.named_parameters() if p.requires_grad})
        assert all(p.grad is None for p in model.parameters() if not p.requires_grad)
    for k in grads[0]:
        torch.testing.assert_close(grads[0][k], grads[1][k], atol=1e-6, rtol=1e-5)


def test_timestep_embedding_layout():
    e = timestep_embedding(torch.tensor([0, 3]), 8)
    assert e.shape == (2, 8)
    torch.testing.assert_close(e[0], torch.tensor([1.0, 1, 1, 1, 0, 0, 0, 0]))  # cos first, then sin
    freqs = 10000.0 ** (-torch.arange(4) / 4)
    torch.testing.assert_close(e[1], torch.cat([torch.cos(3 * freqs), torch.sin(3 * freqs)]))
