"""Contour detection, removal (I_nc) and line style against the example's known truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rig2wave.assets import make_example as mk
from rig2wave.drawing.contours import _axis_length, detect_contours, line_style, remove_contours, stroke_width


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


def _ring(size: int, w: float, fill=None, angle_ss: int = 8):
    """An anti-aliased circle outline of width ``w`` px (radius 0.3 size, 30-grey ink) on white, its inside
    white or ``fill``, rendered at ``angle_ss`` x supersampling and area-averaged: (image, mask, true length)."""
    S = size * angle_ss
    yy, xx = (np.mgrid[0:S, 0:S] + 0.5) / angle_ss
    c, R = size / 2, 0.3 * size
    d = np.hypot(xx - c, yy - c)
    img = np.full((S, S, 3), 255.0, np.float32)
    if fill is not None:
        img[d < R] = fill
    img[np.abs(d - R) <= w / 2] = 30.0
    img = cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    mask = np.hypot(xx - c, yy - c) <= R + w / 2 + 1
    return np.clip(img.round(), 0, 255).astype(np.uint8), mask


FILL = (200, 120, 90)


@pytest.mark.parametrize("size,w,fill", [(128, 3.0, None), (128, 3.0, FILL), (512, 1.5, FILL), (512, 3.0, None),
                                         (512, 3.0, FILL), (512, 6.0, None), (512, 6.0, FILL), (512, 12.0, None),
                                         (512, 12.0, FILL), (1024, 3.0, FILL)])
def test_stroke_width_is_sub_pixel_exact_on_anti_aliased_strokes(size, w, fill):
    """The integrated darkness across a stroke over its length: within 4 % of the drawn width from 1.5 to 12 px,
    on white and beside a fill (the binary pixel count per medial-axis pixel reads 1.1-1.35 x). (A 1.5-px
    outline around white is not detected as a line at all: not tested here.)"""
    img, mask = _ring(size, w, fill)
    lines = detect_contours(img, mask)
    est = stroke_width(img, lines, np.array([30, 30, 30]))
    assert abs(est - w) <= 0.04 * w, (est, w)


@pytest.mark.parametrize("w", [0.75, 1.0])
def test_sub_pixel_strokes_measure_their_ink(w):
    """Strokes thinner than a pixel on a 128-px drawing: line_style measures on a copy scaled up to
    MEASURE_SIDE_PX against the darkest line pixels, so the width is within 30 % of the drawn one (the
    binary count said 2-3 px, the lines of a 128-px drawing came out 3x too thick)."""
    img, mask = _ring(128, w, (200, 120, 90))
    _, est = line_style(img, detect_contours(img, mask), mask=mask)
    assert abs(est - w) <= 0.3 * w, (est, w)


def test_axis_length_is_unbiased_over_directions():
    """Kulpa's digital length of a skeleton circle is within 1 % of 2 pi r (the pixel count is 10 % short,
    the 8-neighbour distance 5 % long)."""
    from skimage.morphology import skeletonize

    yy, xx = np.mgrid[0:400, 0:400]
    ring = np.abs(np.hypot(xx - 200, yy - 200) - 150) <= 2
    L = _axis_length(skeletonize(ring))
    assert abs(L - 2 * np.pi * 150) <= 0.01 * 2 * np.pi * 150


def test_testset_widths_follow_the_page_scale():
    """The same drawing at 128 or 2000 px and at 512 px: its measured line width scales with the page (tiny_128
    read 2.53 px for its 0.75-px strokes before, 3.5x its 512-px drawing's 2.90 / 4; huge_2000 12.3 px, 1.09x)."""
    from dataclasses import replace

    from rig2wave.assets.testset import EXTRA_SPECS, draw

    spec = {s.name: s for s in EXTRA_SPECS}
    widths = {}
    for name, base in (("tiny_128", 0.25), ("huge_2000", 3.9)):
        for s, f in ((spec[name], base), (replace(spec[name], page_w=512, page_h=512, sx=1.0, sy=1.0), 1.0)):
            d = draw(s, 0)
            widths[name, f] = line_style(d.image, detect_contours(d.image, d.mask), mask=d.mask)[1] / f
    assert abs(widths["huge_2000", 3.9] / widths["huge_2000", 1.0] - 1.0) <= 0.05, widths  # 0.96
    assert abs(widths["tiny_128", 0.25] / widths["tiny_128", 1.0] - 1.0) <= 0.25, widths  # 1.18 (3.4 before)
