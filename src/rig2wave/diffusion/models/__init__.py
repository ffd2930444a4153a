"""Models of the diffusion stage, in plain torch, with the official checkpoints' state_dict keys.

- ``VideoUNet(UNetConfig.full(), "unianimate")`` = u_theta, ``VideoUNet(..., "r2w")`` = v_theta
- ``AutoencoderKL(VAEConfig.full())``: the SD 2.1 KL-f8 VAE
- ``OpenCLIP(CLIPConfig.full())``: OpenCLIP ViT-H-14 image + text towers
Every config has ``tiny()`` (same classes, a few hundred K parameters) for tests and CPU demos.
"""

from rig2wave.errors import require

require("torch", "diffusion")

from rig2wave.diffusion.models.clip import CLIPConfig, OpenCLIP, convert_hf_clip_state_dict  # noqa: E402
from rig2wave.diffusion.models.common import parameter_count, seeded_init  # noqa: E402
from rig2wave.diffusion.models.unet import (  # noqa: E402
    UNetConfig,
    VideoUNet,
    mark_trainable_for_r2w,
    spatial_trainable_parameter_names,
)
from rig2wave.diffusion.models.vae import AutoencoderKL, VAEConfig  # noqa: E402

__all__ = [
    "AutoencoderKL", "CLIPConfig", "OpenCLIP", "UNetConfig", "VAEConfig", "VideoUNet",
    "convert_hf_clip_state_dict", "mark_trainable_for_r2w", "parameter_count", "seeded_init",
    "spatial_trainable_parameter_names",
]
