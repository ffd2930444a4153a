"""Memory of the diffusion stage, from the model definitions alone (nothing is allocated).

Parameters: counted on models built on the meta device. Activations: one inference forward (``no_grad``)
run on the meta device while a dispatch mode records the bytes of every tensor alive at each moment; the
peak of that curve is the activation memory of the call. Attention is counted as a memory-efficient kernel
does it (CUDA's flash / memory-efficient SDPA): the output only, never the (L, L) score matrix, which is
what ``scaled_dot_product_attention`` does on a GPU for fp16, bf16 and fp32.

Everything is in bytes. ``estimate_refine_peak`` combines these into the peak of one ``refine`` window on
the device, with and without ``--offload``; a margin (``MARGIN``) covers the allocator's rounding and the
float32 outputs autocast keeps for normalisation layers.
"""

from __future__ import annotations

import weakref
from contextlib import contextmanager
from dataclasses import dataclass

from rig2wave.errors import require

torch = require("torch", "diffusion")

from torch.utils._python_dispatch import TorchDispatchMode  # noqa: E402
from torch.utils._pytree import tree_flatten  # noqa: E402

#: safety factor on the summed estimate (allocator blocks, autocast's fp32 norm outputs, cuDNN workspaces)
MARGIN = 1.2
GIB = 1024**3


class _LiveBytes(TorchDispatchMode):
    """Tracks the bytes of storages created under the mode that are still referenced; ``peak`` is the max."""

    def __init__(self, external: set[int]) -> None:
        super().__init__()
        self.external = external  # storages that existed before (parameters, inputs): not activations
        self.live: dict[int, list[int]] = {}  # storage id -> [nbytes, tensors alive]
        self.current = 0
        self.peak = 0

    def _release(self, key: int) -> None:
        entry = self.live.get(key)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] == 0:
            self.current -= entry[0]
            del self.live[key]

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        out = func(*args, **(kwargs or {}))
        for t in tree_flatten(out)[0]:
            if not isinstance(t, torch.Tensor):
                continue
            st = t.untyped_storage()
            key = st._cdata
            if key in self.external:
                continue
            if key in self.live:
                self.live[key][1] += 1
            else:
                self.live[key] = [st.nbytes(), 1]
                self.current += st.nbytes()
                self.peak = max(self.peak, self.current)
            weakref.finalize(t, self._release, key)
        return out


def _storages(*objs) -> set[int]:
    keys = set()
    for obj in objs:
        tensors = list(obj.parameters()) + list(obj.buffers()) if isinstance(obj, torch.nn.Module) else tree_flatten(obj)[0]
        keys |= {t.untyped_storage()._cdata for t in tensors if isinstance(t, torch.Tensor)}
    return keys


def _efficient_sdpa(q, k, v, dropout_p: float = 0.0):
    """Stand-in for the UNet's attention on the meta device: the output of a memory-efficient kernel."""
    return q.new_empty(q.shape[:-1] + (v.shape[-1],))


@contextmanager
def _efficient_attention():
    from rig2wave.diffusion.models import unet

    real = unet._sdpa
    unet._sdpa = _efficient_sdpa
    try:
        yield
    finally:
        unet._sdpa = real


def peak_activation_bytes(module: torch.nn.Module, *args, **kwargs) -> int:
    """Peak bytes of tensors created by ``module(*args, **kwargs)`` (meta tensors), output included."""
    mode = _LiveBytes(_storages(module, (args, kwargs)))
    with torch.no_grad(), _efficient_attention(), mode:
        out = module(*args, **kwargs)
    del out
    return mode.peak


def parameter_bytes(module: torch.nn.Module, dtype: torch.dtype | None = None) -> int:
    """Bytes of the parameters and buffers of ``module``, as stored in ``dtype`` (None: their own)."""
    tensors = list(module.parameters()) + list(module.buffers())
    if dtype is None:
        return sum(t.numel() * t.element_size() for t in tensors)
    size = torch.empty((), dtype=dtype).element_size()
    return sum(t.numel() * (size if t.is_floating_point() else t.element_size()) for t in tensors)


@dataclass
class RefineMemory:
    """Estimated device memory of one refine window, bytes. ``peak`` includes ``MARGIN``."""

    unet_params: int  # one UNet
    vae_params: int
    clip_params: int
    unet_activations: int  # one UNet call (CFG runs its two branches one after the other)
    vae_decode_activations: int  # one VAE decode call of ``vae_chunk`` frames
    conditions: int  # the window's pixel-space conditions and latents kept on the device
    offload: bool

    @property
    def peak(self) -> int:
        if self.offload:  # one UNet at a time; CLIP on the CPU; the VAE visits only to encode/decode
            during_unet = self.unet_params + self.unet_activations
            during_vae = self.vae_params + self.vae_decode_activations
            core = max(during_unet, during_vae)
        else:
            core = 2 * self.unet_params + self.vae_params + self.clip_params + max(self.unet_activations,
                                                                                  self.vae_decode_activations)
        return int(MARGIN * (core + self.conditions))

    def summary(self) -> str:
        mode = "offload: one UNet on the device at a time" if self.offload else "all models on the device"
        return (f"estimated peak {self.peak / GIB:.1f} GiB ({mode}; UNet {self.unet_params / GIB:.2f} GiB each, "
                f"UNet activations {self.unet_activations / GIB:.2f} GiB, VAE decode {self.vae_decode_activations / GIB:.2f} GiB)")


def estimate_refine_peak(unet_cfg, vae_cfg, clip_cfg, frames: int, size: tuple[int, int], precision: torch.dtype,
                         vae_chunk: int = 1, offload: bool = False) -> RefineMemory:
    """Device memory of one refine window of ``frames`` frames at ``size`` = (W, H) pixels, the UNets in
    ``precision`` (the VAE and CLIP in float32, their activations in ``precision`` under autocast)."""
    from rig2wave.diffusion.models.clip import OpenCLIP
    from rig2wave.diffusion.models.unet import VideoUNet
    from rig2wave.diffusion.models.vae import AutoencoderKL

    W, H = (int(s) for s in size)
    h, w = H // vae_cfg.downsample_factor, W // vae_cfg.downsample_factor
    with torch.device("meta"):
        unet = VideoUNet(unet_cfg, "r2w").to(precision).eval()
        vae = AutoencoderKL(vae_cfg).eval()
        clip = OpenCLIP(clip_cfg)
        args = dict(x=torch.empty(1, unet_cfg.in_dim, frames, h, w, dtype=precision),
                    t=torch.zeros(1, dtype=torch.long),
                    image=torch.empty(1, 1, unet_cfg.y_dim, dtype=precision),
                    dwpose=torch.empty(1, 3, frames + 1, H, W, dtype=precision),
                    randomref=torch.empty(1, unet_cfg.in_dim, 1, h, w, dtype=precision),
                    coarse_image=torch.empty(1, 4, frames, H, W, dtype=precision),
                    text_context=torch.empty(1, unet_cfg.text_tokens, unet_cfg.context_dim, dtype=precision))
        unet_act = peak_activation_bytes(unet, **args)
        z = torch.empty(vae_chunk, vae_cfg.z_channels, h, w, dtype=precision)
        vae_act = peak_activation_bytes(_Decode(vae).to(precision), z)
    pixels = frames * H * W
    # float32 on the device: coarse (3), mask (1), [C(1-M), M] (4), [C_inp, 0] (4), pose (3, F+1), latents
    conditions = 4 * (15 * pixels + 3 * H * W + 8 * unet_cfg.in_dim * frames * h * w)
    return RefineMemory(parameter_bytes(unet, precision), parameter_bytes(vae, torch.float32),
                        parameter_bytes(clip, torch.float32), unet_act, vae_act, conditions, offload)


class _Decode(torch.nn.Module):
    def __init__(self, vae) -> None:
        super().__init__()
        self.vae = vae

    def forward(self, z):
        return self.vae.decode(z)


__all__ = ["GIB", "MARGIN", "RefineMemory", "estimate_refine_peak", "parameter_bytes", "peak_activation_bytes"]
