"""Tiny deterministic stand-ins for the video UNets and the VAE decoder (sampler tests only)."""

from __future__ import annotations

import numpy as np
import torch

from rig2wave.diffusion.sdi import Reference, SDIInputs


class FakeDenoiser:
    """v = a x + t/1000 + mean(image) + coarse pooled to the latent grid; records what it was given."""

    def __init__(self, a: float) -> None:
        self.a = a
        self.calls: list[dict] = []

    def __call__(self, x, t, image=None, dwpose=None, randomref=None, coarse_image=None, local_image=None):
        self.calls.append({"t": int(t[0]), "image": image, "coarse": coarse_image, "cond": image is not None})
        v = self.a * x + t.float().view(-1, 1, 1, 1, 1) / 1000.0
        if image is not None:
            v = v + image.mean() + 0.1 * randomref[:, :, :1].mean()
        if dwpose is not None:
            v = v + 0.05 * dwpose[:, :, 1:].mean()
        if coarse_image is not None:
            pooled = torch.nn.functional.avg_pool3d(coarse_image, (1, 8, 8))  # (B, 4, F, h, w)
            v = v + pooled.sum(1, keepdim=True)
        return v


def fake_decode(z):
    """(1, 4, F, h, w) -> (F, 8h, 8w, 3) in [0, 1]."""
    x = torch.sigmoid(z[0, :3]).repeat_interleave(8, -2).repeat_interleave(8, -1)  # (3, F, H, W)
    return x.permute(1, 2, 3, 0).double().numpy()


def make_inputs(F=3, H=16, W=16, mask=None, seed=0) -> SDIInputs:
    g = torch.Generator().manual_seed(seed)
    coarse = torch.rand(1, 3, F, H, W, generator=g)
    if mask is None:
        m = np.zeros((F, H, W), np.float32)
        m[:, :8, 4:12] = 1.0
        mask = torch.from_numpy(m)[None, None]
    ref = Reference(torch.full((1, 1, 1024), 0.2), torch.randn(1, 4, 1, H // 8, W // 8, generator=g))
    ref_nc = Reference(torch.full((1, 1, 1024), -0.3), torch.randn(1, 4, 1, H // 8, W // 8, generator=g))
    return SDIInputs(coarse=coarse, mask=mask, dwpose=torch.rand(1, 3, F + 1, H, W, generator=g), ref=ref,
                     ref_nc=ref_nc, prior=torch.randn(1, 4, F, H // 8, W // 8, generator=g))
