"""Tiny AutoencoderKL: shapes, scaling, golden values, frame-chunked video helpers, seeded sampling."""

from __future__ import annotations

import pytest
import torch

from rig2wave.diffusion.models import AutoencoderKL, VAEConfig, seeded_init


def tiny_vae(seed: int = 0) -> AutoencoderKL:
    with seeded_init(seed):
        return AutoencoderKL(VAEConfig.tiny()).eval()


def test_encode_decode_shapes_and_scale_factor():
    vae = tiny_vae()
    x = torch.rand(2, 3, 64, 48, generator=torch.Generator().manual_seed(0)) * 2 - 1
    with torch.no_grad():
        z = vae.encode(x)
        assert z.shape == (2, 4, 8, 6)
        raw = vae.quant_conv(vae.encoder(x))[:, :4]
        torch.testing.assert_close(z, raw * 0.18215)  # posterior mean × 0.18215
        y = vae.decode(z)
        assert y.shape == (2, 3, 64, 48)
        torch.testing.assert_close(y, vae.decoder(vae.post_quant_conv(raw)), atol=1e-5, rtol=1e-5)


def test_golden_values():
    vae = tiny_vae()
    x = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(0)) * 2 - 1
    with torch.no_grad():
        z = vae.encode(x)
        y = vae.decode(z)
    torch.testing.assert_close(z.flatten()[[0, 5, 15]], torch.tensor(GOLDEN_Z), atol=1e-5, rtol=1e-4)
    assert abs(y.double().mean().item() - GOLDEN_Y_MEAN) < 1e-5


# seeded tiny VAE on fixed input
GOLDEN_Z = [-0.01433240, -0.05384627, -0.02961224]
GOLDEN_Y_MEAN = -0.1830442365


def test_video_helpers_equal_per_frame_calls():
    vae = tiny_vae()
    v = torch.rand(2, 3, 5, 32, 32, generator=torch.Generator().manual_seed(1)) * 2 - 1
    with torch.no_grad():
        z = vae.encode_video(v, chunk=2)
        assert z.shape == (2, 4, 5, 4, 4)
        torch.testing.assert_close(z[1, :, 3], vae.encode(v[1:2, :, 3])[0], atol=2e-5, rtol=1e-4)
        y = vae.decode_video(z, chunk=3)
        assert y.shape == (2, 3, 5, 32, 32)
        torch.testing.assert_close(y[0, :, 4], vae.decode(z[0:1, :, 4])[0], atol=2e-5, rtol=1e-4)


def test_sampling_is_seeded():
    vae = tiny_vae()
    x = torch.zeros(1, 3, 16, 16)
    with torch.no_grad():
        a = vae.encode(x, sample=True, generator=torch.Generator().manual_seed(5))
        b = vae.encode(x, sample=True, generator=torch.Generator().manual_seed(5))
        c = vae.encode(x, sample=True, generator=torch.Generator().manual_seed(6))
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_bad_size_raises():
    with pytest.raises(ValueError, match="multiples of 8"):
        tiny_vae().encode(torch.zeros(1, 3, 30, 32))
