"""Evaluation: video metrics as pure functions (metrics.py) and the ``rig2wave evaluate`` report (report.py).

LPIPS, FID and CLIP scores are not implemented: they need feature-network weights this package does
not ship and will not download.
"""

from rig2wave.evaluation.metrics import flicker, optical_flow, psnr, secondary_motion, ssim
from rig2wave.evaluation.report import EvaluateConfig, evaluate, format_table, read_video

__all__ = ["psnr", "ssim", "flicker", "optical_flow", "secondary_motion", "EvaluateConfig", "evaluate",
           "format_table", "read_video"]
