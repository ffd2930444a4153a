"""Evaluation: video metrics as pure functions (metrics.py), the learned metrics (LPIPS, FID, CLIP similarity:
models/ for the networks, loaded from local files only; deep.py for batches of frames; fid.py for the Fréchet
distance), the ``rig2wave evaluate`` report (report.py) and the comparison table (table.py).

The networks need torch; everything imported here works without it (torch is imported when a network is).
"""

from rig2wave.evaluation.metrics import flicker, optical_flow, psnr, secondary_motion, ssim
from rig2wave.evaluation.report import EvaluateConfig, evaluate, format_table, read_video

__all__ = ["psnr", "ssim", "flicker", "optical_flow", "secondary_motion", "EvaluateConfig", "evaluate",
           "format_table", "read_video"]
