"""Feature networks of the evaluation metrics, in plain torch, with the official files' state_dict keys.

- ``LPIPS(LPIPSConfig.full())``: AlexNet LPIPS v0.1 (torchvision AlexNet trunk + lpips' linear heads)
- ``FIDInceptionV3(InceptionConfig.full())``: pytorch-fid's pt_inception-2015-12-05 network, pool3 features
- ``CLIPImageEncoder(CLIPConfig.full())``: the OpenCLIP ViT-H-14 vision tower with open_clip's transform
Every config has ``tiny()`` (same classes, random weights) for tests; ``weights`` loads local files only.
"""

from rig2wave.errors import require

require("torch", "diffusion")

from rig2wave.evaluation.models.clip_image import CLIPImageEncoder  # noqa: E402
from rig2wave.evaluation.models.inception import FIDInceptionV3, InceptionConfig  # noqa: E402
from rig2wave.evaluation.models.lpips import LPIPS, LPIPSConfig  # noqa: E402
from rig2wave.evaluation.models.weights import (  # noqa: E402
    METRIC_FILES,
    MetricNets,
    load_clip_image,
    load_inception,
    load_lpips,
    load_metric_nets,
    tiny_metric_nets,
)

__all__ = ["CLIPImageEncoder", "FIDInceptionV3", "InceptionConfig", "LPIPS", "LPIPSConfig", "METRIC_FILES",
           "MetricNets", "load_clip_image", "load_inception", "load_lpips", "load_metric_nets", "tiny_metric_nets"]
