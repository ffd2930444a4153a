"""PCK, the joint-placement metric (fraction of joints within alpha x the character height)."""

from __future__ import annotations

import numpy as np


def pck(pred: dict[str, np.ndarray], truth: dict[str, np.ndarray], height: float, alpha: float = 0.1) -> float:
    """Fraction of the joints of ``truth`` that ``pred`` places within alpha * height px."""
    d = [float(np.linalg.norm(np.asarray(pred[n], np.float64) - np.asarray(truth[n], np.float64))) for n in truth]
    return float(np.mean(np.array(d) <= alpha * height))
