"""The generated test set: deterministic, varied, and its masks and joints fit the drawings."""

import numpy as np
import pytest

from rig2wave.assets.testset import HAIR_STYLES, OUTFITS, SPECS, draw, write_character


def test_testset_covers_the_issue():
    assert len(SPECS) >= 12
    assert {s.hair for s in SPECS} >= set(HAIR_STYLES) - {"none"}
    assert {s.outfit for s in SPECS} == set(OUTFITS)
    assert {s.arms for s in SPECS} >= {"apose", "raised", "up", "crossed", "hidden"}
    assert any(s.paper for s in SPECS) and any(s.pencil for s in SPECS)
    widths = [s.line_px for s in SPECS]
    assert min(widths) <= 2 and max(widths) >= 5 and len({s.line_rgb for s in SPECS}) >= 5
    assert len({s.name for s in SPECS}) == len(SPECS)


@pytest.mark.parametrize("spec", [SPECS[0], SPECS[3], SPECS[8]], ids=lambda s: s.name)
def test_drawing_is_deterministic_and_consistent(spec):
    a, b = draw(spec, seed=3), draw(spec, seed=3)
    assert np.array_equal(a.image, b.image) and np.array_equal(a.mask, b.mask)
    assert not np.array_equal(a.image, draw(spec, seed=4).image)  # the seed jitters the drawing
    assert a.image.shape == (512, 512, 3) and a.mask.dtype == bool
    assert 0.03 < a.mask.mean() < 0.5
    # hair and SDI masks lie on the character; every joint is inside (or on) the silhouette
    assert not (a.hair_front & ~a.mask).any() and not (a.sdi_front & ~a.mask).any()
    assert spec.hair == "none" or a.hair_front.any()
    for name, (x, y) in a.joints.items():
        ys, xs = np.nonzero(a.mask)
        assert np.min(np.hypot(xs - x, ys - y)) < 12, name


def test_write_character(tmp_path):
    from rig2wave.drawing.joints import read_char_cfg
    from rig2wave.io.files import read_mask

    files = write_character(SPECS[0], tmp_path / "c", seed=0)
    assert {"drawing", "mask", "joints", "hair_front", "sdi_front", "sdi_back", "spec"} <= set(files)
    mask = read_mask(files["mask"])
    joints = read_char_cfg(files["joints"], mask.shape, mask)
    assert "head_top" in joints and "left_hand" in joints


def test_extra_drawings_cover_body_plans_and_pages():
    from rig2wave.assets.testset import EXTRA_SPECS

    assert {s.name for s in EXTRA_SPECS}.isdisjoint(s.name for s in SPECS)
    assert {s.save_as for s in EXTRA_SPECS} == {"png", "rgba", "jpeg"}
    assert any(s.head > 1.4 for s in EXTRA_SPECS) and any(s.arm > 1.3 for s in EXTRA_SPECS)
    assert any(s.lean_deg for s in EXTRA_SPECS) and any(s.stripes for s in EXTRA_SPECS)
    sides = {max(s.page_w, s.page_h) for s in EXTRA_SPECS}
    assert min(sides) <= 128 and max(sides) >= 2000 and any(s.page_w != s.page_h for s in EXTRA_SPECS)
    for s in EXTRA_SPECS:
        if s.page_w > 1000:
            continue  # the same placement code as the others, 4x the pixels
        d = draw(s, seed=0)
        assert d.image.shape == (s.page_h, s.page_w, 3) and d.mask.shape == (s.page_h, s.page_w)
        assert not (d.hair_front & ~d.mask).any()
        import cv2

        off = cv2.distanceTransform((~d.mask).astype(np.uint8), cv2.DIST_L2, 5)  # px to the silhouette
        for name, (x, y) in d.joints.items():  # the joints moved with the drawing
            xi, yi = int(np.clip(round(x), 0, s.page_w - 1)), int(np.clip(round(y), 0, s.page_h - 1))
            assert off[yi, xi] < 12 * max(s.sx, s.sy, 1.0), (s.name, name)
        if s.name == "touching_border":
            assert d.mask[0].any() and d.mask[-1].any()


@pytest.mark.parametrize("name", ["tiny_128", "transparent_rgba", "noisy_jpeg", "offcentre_wide_page"])
def test_extra_drawing_files_prepare(tmp_path, name):
    """Each page format reads back: JPEG and 128 px segmented, the transparent PNG through its alpha, the
    1100x700 page with its own char_cfg size."""
    from rig2wave.assets.testset import EXTRA_SPECS, write_character
    from rig2wave.drawing.prepare import DrawingConfig, prepare_drawing

    spec = next(s for s in EXTRA_SPECS if s.name == name)
    files = write_character(spec, tmp_path / name, seed=0)
    assert files["drawing"].suffix == (".jpg" if spec.save_as == "jpeg" else ".png")
    auto = prepare_drawing(DrawingConfig(image=str(files["drawing"])))
    truth = draw(spec, seed=0).mask
    assert auto.meta["mask_source"] == ("alpha" if spec.save_as == "rgba" else "segmentation")
    assert (auto.mask & truth).sum() / (auto.mask | truth).sum() >= 0.85
    given = prepare_drawing(DrawingConfig(image=str(files["drawing"]), mask=str(files["mask"]),
                                          joints=str(files["joints"])))
    assert given.mask.shape == (spec.page_h, spec.page_w) and "left_hand" in given.joints2d
