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


def _testset_drawing(name: str) -> tuple[np.ndarray, np.ndarray]:
    from rig2wave.assets.testset import SPECS, draw

    d = draw(next(s for s in SPECS if s.name == name), seed=0)
    return d.image, d.mask


def test_small_drawing_keeps_the_gaps_between_its_limbs():
    """The closing and growing radii shrink with a drawing under 384 px: at 128 px a 3-px closing filled
    the gaps between the arms and the body and the 2-px growth made the character 33 % too fat."""
    import cv2

    img, truth = _testset_drawing("long_dress")
    small = cv2.resize(img, (128, 128), interpolation=cv2.INTER_AREA)
    small_truth = cv2.resize(truth.astype(np.uint8), (128, 128), interpolation=cv2.INTER_AREA) > 0
    fg = segment_paper(small)
    assert iou(fg, small_truth) >= 0.93  # 0.754 with the 512-px radii
    assert np.array_equal(segment_paper(img), segment_paper(img, fringe_px=0))  # hard edges: no halo to drop


def test_jpeg_halo_around_the_strokes_is_background():
    import cv2

    img, truth = _testset_drawing("short_trousers")
    noisy = np.clip(img + np.random.default_rng(0).normal(0, 6, img.shape), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, 55])
    jpeg = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    fg, kept = segment_paper(jpeg), segment_paper(jpeg, fringe_px=0)
    assert not (truth & ~fg).any()  # nothing of the character is lost
    extra, extra_kept = ((fg & ~truth).sum() / truth.sum()), ((kept & ~truth).sum() / truth.sum())
    assert extra <= 0.13 and extra_kept >= 0.2  # 0.125 and 0.205 of the character's area outside it (0.286 before)


def test_closing_joins_broken_strokes_but_not_two_strokes_side_by_side():
    """The closing joins a broken outline (its interior stays foreground) but the sliver it encloses between a
    stick arm and the head, 4 px apart, goes back to the paper (it was foreground: the arm merged with the head)."""
    import cv2

    img = np.full((400, 400, 3), 255, np.uint8)  # >= 384 px: the full 3-px closing
    cv2.circle(img, (100, 70), 40, (0, 0, 0), 4)  # the head's outline, x <= 142 at y = 70
    cv2.line(img, (150, 20), (150, 190), (0, 0, 0), 6)  # an arm from x = 147: 4 px beside it
    cv2.line(img, (100, 112), (100, 190), (0, 0, 0), 6)  # the body joining them
    cv2.line(img, (100, 190), (150, 190), (0, 0, 0), 6)
    fg = segment_paper(img, grow_px=0)
    assert fg[70, 100] and fg[70, 150]
    assert not fg[70, 143:147].any()  # between the head and the arm
    box = np.full((400, 400, 3), 255, np.uint8)
    cv2.rectangle(box, (40, 40), (160, 160), (0, 0, 0), 3)
    box[90:94, 38:43] = 255  # a broken stroke: a 4-px gap in the outline
    fg = segment_paper(box, grow_px=0)
    assert fg[100, 100] and fg[92, 40]  # the interior behind the gap, and the gap itself closed


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_character_touching_the_page_edge_keeps_the_paper_model(seed):
    """A character cut by the top and bottom edges puts its hair and shoes into the border strip the paper is
    fitted from: the fit starts from the strip's pixels near its median colour. Seeds 1 and 2 segmented to
    nothing before (sigma 123, 'the automatic foreground is empty'), IoU 0.92 now."""
    from rig2wave.assets.testset import EXTRA_SPECS, draw

    d = draw({s.name: s for s in EXTRA_SPECS}["touching_border"], seed)
    m = segment_paper(d.image)
    assert (m & d.mask).sum() / (m | d.mask).sum() >= 0.88
