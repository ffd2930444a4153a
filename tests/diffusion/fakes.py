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


class FakeVAE:
    """encode: 8x8 average pool of RGB + their mean as 4th channel; decode: nearest upsampling, tanh(z/8)."""

    def encode_video(self, video, chunk=4, sample=False, generator=None):
        pooled = torch.nn.functional.avg_pool3d(video, (1, 8, 8))
        z = torch.cat([pooled, pooled.mean(1, keepdim=True)], 1)
        if sample:  # a "posterior sample": std 0.1 noise from the generator
            z = z + 0.1 * torch.randn(z.shape, generator=generator).to(z.device)
        return z

    def decode_video(self, z, chunk=4):
        return torch.tanh(z[:, :3] / 8).repeat_interleave(8, -2).repeat_interleave(8, -1)


class FakeModels:
    def __init__(self):
        self.v_theta = FakeDenoiser(0.3)
        self.u_theta = FakeDenoiser(-0.2)
        self.vae = FakeVAE()
        self.zero_text = torch.zeros(1, 77, 1024)

    def encode_image(self, images):
        return images.mean(dim=(1, 2, 3)).view(-1, 1, 1).expand(-1, 1, 1024)


def write_guidance(root, num_frames=5, size=(64, 64), sdi=True, fps=10.0):
    """A tiny animation folder in the layout of docs/conventions.md (guidance/ only)."""
    import json
    from pathlib import Path

    from rig2wave.io.files import write_image

    root = Path(root)
    g = root / "guidance"
    W, H = size
    yy, xx = np.mgrid[0:H, 0:W]
    for f in range(num_frames):
        cx = W // 2 + f % 8
        sil = (np.abs(xx - cx) < W // 4) & (yy > H // 8)
        hair = sil & (yy < H // 3) if sdi else np.zeros_like(sil)
        coarse = np.full((H, W, 3), 255, np.uint8)
        coarse[sil] = (40 + 10 * (f % 16), 120, 200)
        coarse[hair] = (200, 60, 30)
        pose = np.zeros((H, W, 3), np.uint8)
        pose[H // 2 - 1:H // 2 + 1, cx - 8:cx + 8] = (255, 0, 0)
        write_image(g / "coarse" / f"{f:04d}.png", coarse)
        write_image(g / "mask" / f"{f:04d}.png", hair.astype(np.uint8) * 255)
        write_image(g / "coarse_masked" / f"{f:04d}.png", np.where(hair[..., None], 0, coarse).astype(np.uint8))
        write_image(g / "silhouette" / f"{f:04d}.png", sil.astype(np.uint8) * 255)
        write_image(g / "pose" / f"{f:04d}.png", pose)
    ref = np.full((H, W, 3), 255, np.uint8)
    ref[(np.abs(xx - W // 2) < W // 4) & (yy > H // 8)] = (30, 30, 30)
    write_image(g / "ref" / "image.png", ref)
    write_image(g / "ref" / "image_nc.png", np.where(ref == 30, 90, ref).astype(np.uint8))
    write_image(g / "ref" / "pose.png", np.zeros((H, W, 3), np.uint8))
    (g / "meta.json").write_text(json.dumps({"format_version": 1, "fps": fps, "size": [W, H],
                                             "num_frames": num_frames, "background": [255, 255, 255]}))
    return root
