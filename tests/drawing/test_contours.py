"""Contour detection, removal (I_nc) and line style against the example's known truth."""

from __future__ import annotations

import numpy as np
import pytest

from rig2wave.assets import make_example as mk
from rig2wave.drawing.contours import detect_contours, line_style, remove_contours


@pytest.fixture(scope="module")
def example():
    ex = mk.render_example()
    return ex, mk.render_example(outlines=False).image


def test_detected_lines_match_drawn_lines(example):
    ex, _ = example
    c = detect_contours(ex.image, ex.mask)
    iou = float((c & ex.line_mask).sum()) / float((c | ex.line_mask).sum())
    print(f"contour IoU {iou:.4f}")
    assert iou >= 0.95
    # the eyes (thick dark blobs) and the red mouth are not contour lines
    eyes = np.array(ex.labels == ex.part_names.index("eyes"))
    assert (c & eyes).sum() < 0.1 * eyes.sum()
    mouth = np.array(ex.labels == ex.part_names.index("mouth"))
    assert not (c & mouth).any()


def test_contour_free_image_is_close_to_fills(example):
    ex, fills = example
    c = detect_contours(ex.image, ex.mask)
    nc = remove_contours(ex.image, ex.mask, c)
    err = np.abs(nc.astype(int) - fills.astype(int)).max(axis=2)
    before = np.abs(ex.image.astype(int) - fills.astype(int)).max(axis=2)
    print(f"I_nc error in mask: mean {err[ex.mask].mean():.2f}, on lines {err[ex.line_mask].mean():.1f} "
          f"(drawing: {before[ex.line_mask].mean():.1f})")
    assert err[ex.mask].mean() < 4.0
    assert err[ex.line_mask].mean() < 0.15 * before[ex.line_mask].mean()
    assert np.all(nc[~ex.mask] == 255)


def test_remove_contours_changes_only_line_pixels(example):
    ex, _ = example
    c = detect_contours(ex.image, ex.mask)
    nc = remove_contours(ex.image, ex.mask, c, dilate_px=0)
    keep = ex.mask & ~c
    assert np.array_equal(nc[keep], ex.image[keep])


def test_line_style(example):
    ex, _ = example
    color, width = line_style(ex.image, ex.line_mask)
    assert np.array_equal(color, mk.LINE_COLOR)
    assert abs(width - mk.LINE_WIDTH_PX) < 0.7
    c = detect_contours(ex.image, ex.mask)
    color2, width2 = line_style(ex.image, c)
    assert np.abs(color2.astype(int) - mk.LINE_COLOR).max() <= 5 and abs(width2 - mk.LINE_WIDTH_PX) < 0.7


def test_no_lines_no_change():
    img = np.full((64, 64, 3), 255, np.uint8)
    mask = np.zeros((64, 64), bool)
    mask[16:48, 16:48] = True
    img[mask] = (200, 40, 40)  # flat red square without outline
    c = detect_contours(img, mask)
    assert not c.any()
    assert np.array_equal(remove_contours(img, mask, c)[mask], img[mask])
