"""Automatic joints on generated stick figures with a raised arm (issue 11): the head chain stays in
the head, not in the raised arm."""

import numpy as np
import pytest

from rig2wave.assets.testset import SPECS, draw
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


@pytest.mark.parametrize("name", ["bun_trousers_hidden", "long_cape_hidden", "long_dress_hidden",
                                  "pigtails_dress_crossed", "short_cape_crossed"])
@pytest.mark.parametrize("seed", [0, 1])
def test_hidden_and_crossed_arms_fall_back_to_hanging_arms_with_a_warning(name, seed, capsys):
    """Arms the silhouette does not show (under the hair or a cloak, merged with the torso, crossed over
    it) are placed hanging at the sides, with one warning line, instead of on the hair, the head or the
    cloak's corners (PCK 0.40-0.76 and one refusal before)."""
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
