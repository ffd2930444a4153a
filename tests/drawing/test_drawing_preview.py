"""The drawing preview: three panels, joints drawn where they are."""

from __future__ import annotations

import numpy as np

from rig2wave.assets import example_paths
from rig2wave.drawing import DrawingConfig, drawing_preview, prepare_drawing


def test_preview_panels():
    p = example_paths()
    d = prepare_drawing(DrawingConfig(image=str(p["drawing"]), joints=str(p["joints"]), sdi_front=str(p["sdi_front"])))
    img = drawing_preview(d)
    H, W = d.size
    assert img.shape == (H, 3 * W, 3) and img.dtype == np.uint8
    x, y = np.round(d.joints2d["right_hand"]).astype(int)
    assert tuple(img[y, x]) == (230, 60, 40)  # the character's right in red
    assert np.array_equal(img[:, W:2 * W], d.image_nc)
    assert np.all(img[:, 2 * W:][d.contour_mask] == 0)
