"""Automatic joints on generated stick figures with a raised arm (issue 11): the head chain stays in
the head, not in the raised arm."""

import numpy as np
import pytest

from rig2wave.assets.testset import EXTRA_SPECS, SPECS, draw
from rig2wave.drawing.detect_joints import hair_by_colour
from rig2wave.drawing.foreground import segment_paper
from rig2wave.drawing.joints import ad_to_canonical, auto_joints, pck

SPEC = {s.name: s for s in SPECS}


@pytest.mark.parametrize("name", ["stick_raised", "stick_arm_up", "long_trousers_raised", "pigtails_trousers_raised"])
def test_raised_arms_keep_the_head_chain_in_the_head(name):
    d = draw(SPEC[name], seed=0)
    truth = ad_to_canonical({k: np.asarray(v, np.float64) for k, v in d.joints.items()}, d.mask)
    hair = d.hair_front if d.hair_front.any() else None
    pred = auto_joints(d.mask, d.image, hair)
    rows = np.nonzero(d.mask.any(axis=1))[0]
    h = float(rows.max() - rows.min() + 1)
    for k in ("neck", "head", "head_top"):
        assert np.linalg.norm(pred[k] - truth[k]) < 0.1 * h, k
    assert pck(pred, truth, h) >= 0.9


@pytest.mark.parametrize("name", ["bun_trousers_hidden", "long_cape_hidden", "long_dress_hidden"])
@pytest.mark.parametrize("seed", [0, 1])
def test_hidden_arms_fall_back_to_hanging_arms_with_a_warning(name, seed, capsys):
    """Arms the silhouette does not show (under the hair or a cloak, merged with the torso) are placed
    hanging at the sides, with one warning line, instead of on the hair, the head or the cloak's corners
    (PCK 0.40-0.76 and one refusal before)."""
    d = draw(SPEC[name], seed=seed)
    truth = ad_to_canonical({k: np.asarray(v, np.float64) for k, v in d.joints.items()}, d.mask)
    hair = d.hair_front if d.hair_front.any() else None
    pred = auto_joints(d.mask, d.image, hair)
    rows = np.nonzero(d.mask.any(axis=1))[0]
    h = float(rows.max() - rows.min() + 1)
    assert pck(pred, truth, h) >= 0.85
    for side in ("right", "left"):  # shoulder and elbow where the arm hangs (or crosses) from
        for k in (f"{side}_arm", f"{side}_forearm"):
            assert np.linalg.norm(pred[k] - truth[k]) < 0.1 * h, k
    err = capsys.readouterr().err
    assert err.count("warning: automatic joints found no") == 1 and "--joints" in err


def _mirrored(d):
    """The drawing flipped left-right, its joints' sides swapped (the character's right stays its right)."""
    W = d.mask.shape[1]
    swap = {"right": "left", "left": "right"}
    J = {}
    for k, v in d.joints.items():
        side = k.split("_")[0]
        J[swap[side] + k[len(side):] if side in swap else k] = (W - 1 - v[0], v[1])
    return d.image[:, ::-1].copy(), d.mask[:, ::-1].copy(), d.hair_front[:, ::-1].copy(), J


@pytest.mark.parametrize("name", ["pigtails_dress_crossed", "short_cape_crossed"])
@pytest.mark.parametrize("seed,mirror", [(0, False), (1, False), (2, True)])
def test_crossed_forearms_are_found_on_the_chest(name, seed, mirror, capsys):
    """Forearms crossed over the chest (merged with the torso's silhouette) are found by their skin colour:
    elbows and hands within 0.1 x height (PCK 0.88 with the hands at the hips before), one info line, no
    fallback warning."""
    d = draw(SPEC[name], seed=seed)
    image, mask, hair, joints = _mirrored(d) if mirror else (d.image, d.mask, d.hair_front, d.joints)
    truth = ad_to_canonical({k: np.asarray(v, np.float64) for k, v in joints.items()}, mask)
    pred = auto_joints(mask, image, hair if hair.any() else None)
    rows = np.nonzero(mask.any(axis=1))[0]
    h = float(rows.max() - rows.min() + 1)
    for side in ("right", "left"):
        for k in (f"{side}_arm", f"{side}_forearm", f"{side}_hand"):
            assert np.linalg.norm(pred[k] - truth[k]) < 0.1 * h, k
    assert pred["right_hand"][0] > pred["left_hand"][0]  # crossed: the right hand on the image's right
    assert pck(pred, truth, h) >= 0.95
    err = capsys.readouterr().err
    assert "crossed over the chest" in err and "found no" not in err


def test_without_the_image_crossed_arms_still_hang():
    """The skin cue needs the drawing: from the silhouette alone crossed arms hang at the sides."""
    d = draw(SPEC["short_cape_crossed"], seed=0)
    pred = auto_joints(d.mask)
    assert pred["right_hand"][0] < pred["left_hand"][0]


def _plain_path(image):
    """What ``rig2wave build drawing.png`` gives auto_joints: the segmented mask (segment_paper with the
    drawing stage's defaults), the drawing with the paper outside it white, and no hair mask."""
    m = segment_paper(image)
    rgb = image.copy()
    rgb[~m] = 255
    return m, rgb


PLAIN = {s.name: s for s in SPECS + EXTRA_SPECS}


@pytest.mark.parametrize("name", ["long_arms_trousers", "chibi_bob_dress", "noisy_jpeg", "bob_skirt_raised",
                                  "long_trousers_raised"])
@pytest.mark.parametrize("seed,mirror", [(0, False), (1, True)])
def test_plain_drawing_path_keeps_the_drawn_arms(name, seed, mirror, capsys):
    """On the plain-drawing path (segmented mask, no hair mask) arms that are plainly drawn are found: the
    hair is found by its colour (a raised arm merged with a bob is no head fork), long arms hanging into the
    lower quarter are hands. PCK@0.1 0.76-0.92 with both or the raised arm 'placed hanging' before (QA F1)."""
    d = draw(PLAIN[name], seed=seed)
    image, mask, _, joints = _mirrored(d) if mirror else (d.image, d.mask, d.hair_front, d.joints)
    truth = ad_to_canonical({k: np.asarray(v, np.float64) for k, v in joints.items()}, mask)
    seg, rgb = _plain_path(image)
    pred = auto_joints(seg, rgb, None)
    rows = np.nonzero(mask.any(axis=1))[0]
    h = float(rows.max() - rows.min() + 1)
    for side in ("right", "left"):
        for k in (f"{side}_arm", f"{side}_forearm", f"{side}_hand"):
            assert np.linalg.norm(pred[k] - truth[k]) < 0.1 * h, k
    assert pck(pred, truth, h) >= 0.95
    assert "found no" not in capsys.readouterr().err


def test_hair_by_colour_finds_a_bob_and_nothing_on_a_stick_figure():
    """The hair found by its colour covers most of a bob's drawn hair and little else; a stick figure (its
    head the paper's colour) has none."""
    d = draw(SPEC["bob_skirt_raised"], seed=0)
    hair = hair_by_colour(d.mask, d.image)
    assert hair is not None
    assert (hair & d.hair_front).sum() >= 0.7 * d.hair_front.sum()
    assert (hair & ~d.hair_front).sum() <= 0.15 * hair.sum()
    s = draw(SPEC["stick_arm_up"], seed=0)
    assert hair_by_colour(s.mask, s.image) is None


@pytest.mark.parametrize("seed", [0, 2, 3])
def test_raised_stick_arm_beside_the_head_on_a_grown_mask(seed, capsys):
    """QA F4: the true mask grown by 2 px (as segment_paper grows it) closes the gap between a raised stick arm
    and the head: the head lost its own skeleton end and the arm read as a fork of the head ('found no right
    arm', PCK 0.76 / 0.76 / 0.80 for seeds 0, 2, 3). Now the head is the widest node on the centre line, the arm
    keeps off the head: the raised hand within 0.1 x height, no warning (PCK 0.80 / 0.80 / 1.00: the stick
    figure's shoulder on the bar is still placed near the neck)."""
    import cv2

    d = draw(SPEC["stick_arm_up"], seed=seed)
    grown = cv2.dilate(d.mask.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))) > 0
    truth = ad_to_canonical({k: np.asarray(v, np.float64) for k, v in d.joints.items()}, d.mask)
    pred = auto_joints(grown, d.image, None)
    rows = np.nonzero(d.mask.any(axis=1))[0]
    h = float(rows.max() - rows.min() + 1)
    for k in ("right_hand", "head", "head_top"):
        assert np.linalg.norm(pred[k] - truth[k]) < 0.1 * h, k
    assert pck(pred, truth, h) >= 0.8
    assert "found no" not in capsys.readouterr().err
