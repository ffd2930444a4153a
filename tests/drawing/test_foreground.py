"""Foreground: segmentation of drawings on paper, alpha, and mask validation."""

from __future__ import annotations

import numpy as np
import pytest

from rig2wave.assets import make_example as mk
from rig2wave.drawing.foreground import check_mask, composite_on_white, segment_paper
from rig2wave.errors import InputError
from rig2wave.io.files import read_image, read_mask


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / float((a | b).sum())


@pytest.mark.parametrize("char", ["char1", "char2", "char3"])
def test_segmentation_matches_ad_masks(shared_data, char):
    d = shared_data / "characters" / char
    rgb = read_image(d / "texture.png", mode="RGB")
    truth = read_mask(d / "mask.png")
    fg = segment_paper(rgb)
    score = iou(fg, truth)
    print(f"{char}: segmentation IoU {score:.4f}")
    assert score >= 0.9


def _on_paper(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The example composited on a tinted, shaded, noisy sheet of paper."""
    ex = mk.render_example()
    H, W = ex.mask.shape
    y, x = np.mgrid[0:H, 0:W] / H
    paper = np.stack([200 - 40 * x, 190 - 30 * y, 170 - 20 * x * y], axis=-1)
    paper += np.random.default_rng(seed).normal(0, 3, paper.shape)
    img = np.where(ex.mask[..., None], ex.image, paper).clip(0, 255).astype(np.uint8)
    return img, ex.mask


def test_segmentation_on_uneven_paper_keeps_gaps():
    img, truth = _on_paper()
    fg = segment_paper(img, grow_px=0)
    assert iou(fg, truth) >= 0.99
    # the gap between the right arm and the skirt stays background
    ex, ey = mk.JOINTS["right_elbow"]
    hx, hy = mk.JOINTS["right_hand"]
    y, x = (ey + hy) // 2 + 10, (ex + hx) // 2 + 40
    assert not truth[y, x] and not fg[y, x]


def test_segmentation_is_deterministic():
    img, _ = _on_paper(3)
    assert np.array_equal(segment_paper(img), segment_paper(img))


def test_alpha_composited_and_constant_alpha_ignored():
    rgba = np.zeros((32, 32, 4), np.uint8)
    rgba[..., :3] = 10
    rgba[8:24, 8:24, 3] = 255
    rgb, alpha = composite_on_white(rgba)
    assert alpha is not None and np.all(rgb[0, 0] == 255) and np.all(rgb[10, 10] == 10)
    rgba[..., 3] = 255
    rgb, alpha = composite_on_white(rgba)
    assert alpha is None and np.all(rgb == 10)


def test_check_mask_errors():
    m = np.zeros((100, 80), bool)
    with pytest.raises(InputError, match="empty"):
        check_mask(m, (100, 80), "mask", "m.png")
    with pytest.raises(InputError, match="everything"):
        check_mask(~m, (100, 80), "mask", "m.png")
    m[10:50, 10:50] = True
    with pytest.raises(InputError, match=r"m\.png' is 80x100 pixels but the drawing.* is 90x100"):
        check_mask(m, (100, 90), "mask", "m.png")
    assert check_mask(m, (100, 80), "mask", "m.png") is m
