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
