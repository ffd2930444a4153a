"""Arms drawn over the torso get their own surfaces in front of a torso completed behind them (issue 11)."""

import numpy as np
import pytest

from rig2wave.assets.testset import SPECS, draw
from rig2wave.domain import LIMB_PARTS, Drawing
from rig2wave.drawing.joints import ad_to_canonical
from rig2wave.reconstruct import ReconstructConfig, reconstruct
from rig2wave.reconstruct.limbs import arm_centre_depth, arms_in_front, lines_off_arms
from rig2wave.reconstruct.surface import face_components
from rig2wave.reconstruct.texture import fill_behind_arms
from rig2wave.rig import compute_skin_weights, lift_skeleton

SPEC = {s.name: s for s in SPECS}


def _box_figure(hand_x: float):
    """A 100 x 60 px torso box with both arms hanging from its top corners; each hand at ``hand_x`` px from
    the centre line (negative: crossed onto the other side)."""
    mask = np.zeros((200, 160), bool)
    mask[40:140, 50:110] = True
    J = {"right_arm": np.array([52.0, 42.0]), "left_arm": np.array([108.0, 42.0]),
         "right_up_leg": np.array([60.0, 138.0]), "left_up_leg": np.array([100.0, 138.0]),
         "right_forearm": np.array([50.0, 90.0]), "left_forearm": np.array([110.0, 90.0]),
         "right_hand": np.array([80.0 - hand_x, 80.0]), "left_hand": np.array([80.0 + hand_x, 80.0])}
    return mask, J


def test_only_arms_whose_hand_lies_on_the_torso_are_cut_out():
    mask, J = _box_figure(-20.0)  # crossed: right hand at x = 100, left at 60, both inside the box
    arms = arms_in_front(mask, J)
    assert set(arms) == {"right", "left"}
    assert arms["right"][80, 100] and arms["left"][80, 60] and not arms["right"][130, 80]
    mask, J = _box_figure(60.0)  # hands out at the sides (x = 20 and 140): off the torso
    J["right_hand"][1] = J["left_hand"][1] = 170.0
    assert arms_in_front(mask, J) == {}


def test_arm_axis_lies_in_front_of_the_torso_and_rises_over_the_other_arm():
    t_body = np.zeros((20, 20), np.float32)
    t_body[4:16, 4:16] = 5.0
    t_arm = np.zeros_like(t_body)
    t_arm[9:11, :] = 1.5
    c = arm_centre_depth(t_body, t_arm, gap=0.5, step=1.0)
    assert (c - t_arm >= t_body + 0.5 - 1e-5).all()  # the tube never cuts the torso
    over = np.zeros((20, 20), bool)
    over[:, 9:11] = True
    c2 = arm_centre_depth(t_body, t_arm, gap=0.5, step=1.0, over=over)
    assert c2[10, 10] - t_arm[10, 10] >= c[10, 10] + t_arm[10, 10] + 0.5 - 1e-5  # over the other arm
    assert c2[10, 0] == pytest.approx(c[10, 0], abs=1e-3)  # and down again away from it


def test_fill_behind_arms_leaves_no_arm_colour():
    mask, J = _box_figure(-20.0)
    tex = np.zeros(mask.shape + (3,), np.uint8)
    tex[mask] = (40, 160, 160)  # the torso's cloth
    arms = arms_in_front(mask, J)
    arm_px = np.logical_or.reduce(list(arms.values()))
    tex[arm_px] = (250, 210, 180)  # skin drawn over it
    out = fill_behind_arms(tex, mask, J, arms, 2.0)
    inside = arm_px & mask
    assert np.abs(out[inside].astype(int) - (40, 160, 160)).max() <= 2  # the torso's own colour, never skin
    lines = np.ones(mask.shape, np.float32)
    parts = np.array([0, LIMB_PARTS["right"]])
    cleared = lines_off_arms(lines, mask, J, 2.0, parts)
    assert (cleared[arms["right"]] == 0).all()  # the right arm's lines leave the body's line texture
    far = np.ones(mask.shape, bool)
    far[20:160, 30:130] = False
    assert (cleared[far] == 1).all()  # lines away from the arm stay
    import cv2
    far_right = cv2.dilate(arms["right"].astype(np.uint8), np.ones((11, 11), np.uint8)) == 0
    left_only = arms["left"] & far_right
    assert left_only.any() and (cleared[left_only] == 1).all()  # no part 3: the left arm's lines stay


@pytest.fixture(scope="module")
def crossed():
    d = draw(SPEC["short_cape_crossed"], seed=0)
    J = ad_to_canonical({k: np.asarray(v, np.float64) for k, v in d.joints.items()}, d.mask)
    drawing = Drawing(image=d.image, image_nc=d.image, mask=d.mask, joints2d=J, contour_mask=np.zeros_like(d.mask),
                      line_width_px=2.5, line_color=np.array([120, 40, 30], np.uint8))
    rec = reconstruct(drawing, ReconstructConfig(grid_resolution=72))
    sk = lift_skeleton(J, rec.mesh, rec.framing)
    sj, sw = compute_skin_weights(rec.mesh, sk)
    return d, drawing, rec, sk, sj, sw


def test_crossed_arms_are_their_own_closed_surfaces_in_front_of_the_torso(crossed):
    d, drawing, rec, sk, sj, sw = crossed
    m = rec.mesh
    assert set(np.unique(m.part)) == {0, 2, 3}
    n, lab = face_components(m.faces, len(m.vertices))
    for p in (2, 3):  # every component is one part: no arm vertex shares a surface with the torso
        comps = np.unique(lab[m.part == p])
        assert np.isin(lab[m.part != p], comps).sum() == 0
    # in front: at the arm's pixels the torso's front surface lies behind every arm vertex
    px = rec.framing.to_pixels(m.vertices)
    body = m.part == 0
    for p in (2, 3):
        arm = np.nonzero(m.part == p)[0]
        on = arm[np.linalg.norm(px[arm, None, :2] - px[None, body, :2][:, ::50], axis=2).min(axis=1) < 2.0]
        assert len(on)
        z_front = np.max(m.vertices[body, 2])
        assert m.vertices[arm, 2].min() > -0.05 and np.median(m.vertices[arm, 2]) > 0.5 * z_front
    # the torso is whole behind the arms: its front covers the chest under the crossed forearms
    hand = np.asarray(drawing.joints2d["right_hand"])
    near = body & (np.linalg.norm(px - hand, axis=1) < 6) & (m.vertex_normals()[:, 2] > 0.5)
    assert near.sum() >= 3


def test_separate_arms_off_keeps_one_body_surface(crossed):
    d, drawing, rec, sk, sj, sw = crossed
    off = reconstruct(drawing, ReconstructConfig(grid_resolution=72, separate_arms=False))
    assert set(np.unique(off.mesh.part)) == {0} and off.arm_masks == {}
    with pytest.raises(Exception, match="separate_arms"):
        ReconstructConfig(separate_arms="yes").validate()


def test_arm_and_torso_skin_apart(crossed):
    d, drawing, rec, sk, sj, sw = crossed
    m = rec.mesh
    dom = sj[np.arange(len(sj)), np.argmax(sw, axis=1)]
    for side, p in LIMB_PARTS.items():
        own = {sk.index(f"{side}_{k}") for k in ("shoulder", "arm", "forearm", "hand")}
        used = set(np.unique(sj[m.part == p][sw[m.part == p] > 0]))
        assert used <= own, side  # an arm follows only its own arm, not the arm crossing it
        assert (np.isin(dom[m.part == p], [sk.index(f"{side}_forearm"), sk.index(f"{side}_hand")])).mean() > 0.2
    arm_joints = [sk.index(f"{s}_{k}") for s in ("right", "left") for k in ("forearm", "hand")]
    torso = m.part == 0
    w_arm = (sw * np.isin(sj, arm_joints))[torso].sum(axis=1)
    px = rec.framing.to_pixels(m.vertices[torso])
    hands = np.stack([drawing.joints2d["right_hand"], drawing.joints2d["left_hand"]])
    chest = np.linalg.norm(px[:, None, :] - hands[None], axis=2).min(axis=1) < 15
    assert chest.sum() > 10 and w_arm[chest].max() < 0.05  # the torso under the hands follows the torso


@pytest.mark.parametrize("name,sides", [("long_dress", set()), ("long_cape_hidden", set()), ("long_dress_hidden", set()),
                                        ("bun_trousers_hidden", {"right", "left"})])
def test_only_arms_drawn_against_the_torso_hanging_are_cut_out(name, sides):
    """A-pose arms stand apart; arms under a cloak or long hair are not drawn (no surface of their own); arms
    hanging drawn against the torso's sides (merged silhouette, skin colour) are cut out."""
    d = draw(SPEC[name], seed=0)
    J = ad_to_canonical({k: np.asarray(v, np.float64) for k, v in d.joints.items()}, d.mask)
    hair = d.hair_front if d.hair_front.any() else None
    assert set(arms_in_front(d.mask, J, d.image, hair)) == sides
