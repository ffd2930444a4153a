"""The learned metrics on batches of frames: LPIPS, CLIP image-image similarity and FID features.

Frames are (B, H, W, 3) uint8 RGB numpy arrays (one batch of a clip; the caller streams a video batch by batch,
so memory is bounded by ``batch_size`` frames, never by the clip's length); masks (B, H, W) bool, True = the
character. Networks come from ``rig2wave.evaluation.models`` and run on ``device`` in ``dtype``; every result
is float32/float64 numpy.

- LPIPS: lpips' input scaling, x = 2 * (uint8 / 255) - 1; the masked value is the mean of the spatial LPIPS map
  (each layer's map upsampled to the frame, summed) over the mask.
- CLIP: open_clip's transform on the whole frame; the masked variant first composites the image on white
  outside its mask and crops the square around the mask's bounding box (10 % margin, white padding), so the
  embedding sees the character, not the empty canvas.
- FID: pool3 features of uint8 / 255 (pytorch-fid's PNG reading), resized to 299 inside the network.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig2wave.config import check_range
from rig2wave.errors import ConfigError, InputError

DTYPES = ("fp32", "bf16", "fp16")
CROP_MARGIN = 0.1
#: the smallest side AlexNet maps to a 1x1 relu5 (conv1 11/4 + two 3/2 max-pools)
LPIPS_MIN_SIDE = 31


@dataclass
class DeepConfig:
    """device: cpu, cuda or cuda:N; dtype: fp32, bf16 (CPU or CUDA) or fp16 (CUDA); batch_size: frames per
    network call (bounds memory for long videos)."""

    device: str = "cpu"
    dtype: str = "fp32"
    batch_size: int = 8

    def validate(self) -> None:
        if self.dtype not in DTYPES:
            raise ConfigError(f"DeepConfig.dtype = {self.dtype!r}; choose one of {', '.join(DTYPES)}")
        if self.dtype == "fp16" and not str(self.device).startswith("cuda"):
            raise ConfigError("DeepConfig.dtype fp16 needs a CUDA device; use bf16 or fp32 on the CPU")
        check_range("DeepConfig", "batch_size", self.batch_size, 1, 4096)

    def torch_dtype(self):
        import torch

        return {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}[self.dtype]


def square_crop(image: np.ndarray, mask: np.ndarray, margin: float = CROP_MARGIN) -> np.ndarray:
    """(H, W, 3) uint8 composited on white outside ``mask`` (H, W) bool, cropped to the square of side
    (1 + margin) x the mask box's longer side, centred on the box; outside the image is white."""
    if not mask.any():
        raise InputError("a masked CLIP similarity needs a non-empty mask")
    ys, xs = np.nonzero(mask)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    side = int(np.ceil(max(y1 - y0, x1 - x0) * (1 + margin)))
    cy, cx = (y0 + y1) / 2, (x0 + x1) / 2
    top, left = int(np.floor(cy - side / 2)), int(np.floor(cx - side / 2))
    out = np.full((side, side, 3), 255, np.uint8)
    comp = np.where(mask[..., None], image, np.uint8(255))
    h, w = mask.shape
    sy0, sx0 = max(top, 0), max(left, 0)
    sy1, sx1 = min(top + side, h), min(left + side, w)
    out[sy0 - top:sy1 - top, sx0 - left:sx1 - left] = comp[sy0:sy1, sx0:sx1]
    return out


class DeepMetrics:
    """The loaded networks (``MetricNets``) bound to a device / dtype; each method takes one batch."""

    def __init__(self, nets, cfg: DeepConfig | None = None):
        import torch

        self.cfg = cfg or DeepConfig()
        self.cfg.validate()
        self.torch = torch
        self.device = torch.device(self.cfg.device)
        dtype = self.cfg.torch_dtype()
        self.lpips_net = None if nets.lpips is None else nets.lpips.to(self.device, dtype).eval()
        self.inception_net = None if nets.inception is None else nets.inception.to(self.device, dtype).eval()
        self.clip_net = None if nets.clip is None else nets.clip.to(self.device, dtype).eval()
        for net in (self.lpips_net, self.clip_net):
            if net is not None:
                net.reset_constants()
                net.to(self.device)

    def describe(self) -> dict[str, object]:
        """What the report records about the networks: device, dtype, batch size and which are loaded."""
        return {"device": str(self.device), "dtype": self.cfg.dtype, "batch_size": self.cfg.batch_size,
                "lpips": None if self.lpips_net is None else "AlexNet LPIPS v0.1",
                "fid": None if self.inception_net is None else "pt_inception-2015-12-05 pool3",
                "clip": None if self.clip_net is None else
                f"OpenCLIP ViT width {self.clip_net.cfg.vision_width} x {self.clip_net.cfg.vision_layers}, "
                f"patch {self.clip_net.cfg.patch_size}, {self.clip_net.cfg.image_size} px"}

    @property
    def available(self) -> dict[str, bool]:
        return {"lpips": self.lpips_net is not None, "fid": self.inception_net is not None,
                "clip": self.clip_net is not None}

    def _chw(self, frames: np.ndarray):
        f = np.ascontiguousarray(frames)
        if f.ndim != 4 or f.shape[-1] != 3 or f.dtype != np.uint8:
            raise InputError(f"frames must be (B, H, W, 3) uint8, got {f.shape} {f.dtype}")
        return self.torch.from_numpy(f).to(self.device).permute(0, 3, 1, 2)

    def lpips(self, pred: np.ndarray, ref: np.ndarray, mask: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray | None]:
        """(B,) LPIPS of pred vs ref (same (B, H, W, 3) shape) and, with ``mask`` (B, H, W), (B,) masked LPIPS
        (NaN where a frame's mask is empty)."""
        if pred.shape != ref.shape:
            raise InputError(f"LPIPS compares same-size images, got {pred.shape} and {ref.shape}")
        if min(pred.shape[1:3]) < LPIPS_MIN_SIDE:
            raise InputError(f"frames of {pred.shape[2]}x{pred.shape[1]} px are too small for LPIPS (AlexNet needs "
                             f"at least {LPIPS_MIN_SIDE} px a side); render larger frames or leave it out (--metrics)")
        with self.torch.inference_mode():
            x0 = self._chw(pred).float() / 127.5 - 1.0
            x1 = self._chw(ref).float() / 127.5 - 1.0
            if mask is None:
                return self.lpips_net(x0, x1).float().cpu().numpy(), None
            whole, smap = self.lpips_net.distances(x0, x1, spatial=True)  # (B,), (B, H, W)
            m = self.torch.from_numpy(np.ascontiguousarray(mask)).to(self.device)
            cnt = m.sum(dim=(1, 2)).float()
            masked = (smap * m).sum(dim=(1, 2)) / cnt.clamp_min(1)
            masked = self.torch.where(cnt > 0, masked, self.torch.full_like(masked, float("nan")))
            return whole.cpu().numpy(), masked.cpu().numpy()

    def clip(self, frames: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """(B, D) unit CLIP embeddings of (B, H, W, 3) frames; with ``mask``, of their square character crops
        (rows of frames with an empty mask are NaN)."""
        if mask is None:
            with self.torch.inference_mode():
                return self.clip_net(self._chw(frames)).cpu().numpy()
        out = np.full((len(frames), self.clip_net.cfg.embed_dim), np.nan, np.float32)
        keep = [i for i, m in enumerate(mask) if m.any()]
        if keep:
            with self.torch.inference_mode():  # crops differ in size: preprocessed one by one, embedded together
                x = self.torch.cat([self.clip_net.preprocess(self._chw(square_crop(frames[i], mask[i])[None]))
                                    for i in keep])
                out[keep] = self.clip_net.embed(x).cpu().numpy()
        return out

    def inception(self, frames: np.ndarray) -> np.ndarray:
        """(B, 2048) float64 pool3 features of (B, H, W, 3) uint8 frames."""
        with self.torch.inference_mode():
            return self.inception_net(self._chw(frames).float() / 255.0).double().cpu().numpy()


__all__ = ["DTYPES", "DeepConfig", "DeepMetrics", "square_crop"]
