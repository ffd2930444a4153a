import numpy as np

from rig2wave.reconstruct import ReconstructConfig, reconstruct
from rig2wave.reconstruct.texture import back_texture, dilate_outside, pad_texture

from helpers import make_drawing


def test_pad_texture_takes_nearest_foreground_colour():
    img = np.full((20, 20, 3), 255, np.uint8)
    mask = np.zeros((20, 20), bool)
    mask[5:15, 5:10] = True
    mask[5:15, 10:15] = True
    img[5:15, 5:10] = (10, 20, 30)
    img[5:15, 10:15] = (200, 0, 0)
    out = pad_texture(img, mask, 3)
    assert np.array_equal(out[mask], img[mask])
    assert tuple(out[9, 3]) == (10, 20, 30) and tuple(out[9, 16]) == (200, 0, 0)
    assert tuple(out[9, 1]) == (255, 255, 255)  # beyond the band: untouched


def test_back_texture_removes_dark_features_without_hair():
    img = np.full((100, 60, 3), 255, np.uint8)
    mask = np.zeros((100, 60), bool)
    mask[10:95, 15:45] = True
    img[mask] = (230, 190, 160)
    img[20:23, 22:25] = (20, 20, 20)  # an eye in the head (top sixth)
    img[60:63, 22:25] = (20, 20, 20)  # a button lower down: on the front only
    img[75:95, 15:45] = (30, 30, 40)  # dark trousers, wider than the median window, stay
    back = back_texture(img, mask, None, None, {})
    assert np.abs(back[21, 23].astype(int) - (230, 190, 160)).sum() < 30
    assert np.abs(back[61, 23].astype(int) - (230, 190, 160)).sum() < 30
    assert np.abs(back[85, 30].astype(int) - (30, 30, 40)).sum() < 10


def test_dilate_outside_only_grows_past_the_silhouette():
    mask = np.zeros((20, 20), bool)
    mask[:, :10] = True
    sdi = np.zeros_like(mask)
    sdi[5:8, 7:10] = True
    out = dilate_outside(sdi, mask, 2)
    assert out[6, 11] and not out[6, 5] and np.array_equal(out[mask], sdi[mask])


def test_sdi_back_projection_on_a_sphere():
    """Left half painted in the front mask: front-facing vertices left of centre get 1, the
    others 0; the back mask (everything) applies to back-facing vertices only."""
    y, x = np.mgrid[0:128, 0:128]
    mask = (x - 63.5) ** 2 + (y - 63.5) ** 2 < 40 ** 2
    left = mask & (x < 64)
    rec = reconstruct(make_drawing(mask, sdi_front=left), ReconstructConfig(grid_resolution=64))
    v, w = rec.mesh.vertices, rec.sdi_weight
    nz = rec.mesh.vertex_normals()[:, 2]
    margin = (ReconstructConfig().sdi_dilate_px + 2) * rec.framing.metres_per_px  # rim dilation
    assert np.all(w[(nz >= 0) & (v[:, 0] < -margin)] == 1)
    assert np.all(w[(nz >= 0) & (v[:, 0] > margin)] == 0)
    assert np.all(w[nz < 0] == 0)
    rec2 = reconstruct(make_drawing(mask, sdi_back=mask), ReconstructConfig(grid_resolution=64))
    nz2 = rec2.mesh.vertex_normals()[:, 2]
    assert np.all(rec2.sdi_weight[nz2 < 0] == 1) and np.all(rec2.sdi_weight[nz2 >= 0] == 0)


def test_complete_rim_replaces_paper_on_the_band_only():
    from rig2wave.reconstruct.texture import complete_rim

    mask = np.zeros((40, 40), bool)
    mask[5:35, 5:35] = True
    img = np.full((40, 40, 3), 255, np.uint8)
    img[mask] = (200, 60, 60)
    img[5:35, 5] = 255      # a column of paper on the silhouette band
    img[20, 20] = (250, 250, 250)  # a white eye highlight deep inside stays
    img[6, 10] = (20, 20, 20)      # a dark outline pixel on the band stays
    out = complete_rim(img, mask, 3.0)
    assert (out[5:35, 5] == (200, 60, 60)).all()
    assert tuple(out[20, 20]) == (250, 250, 250) and tuple(out[6, 10]) == (20, 20, 20)
    assert np.array_equal(out[~mask], img[~mask])


def test_back_texture_shows_the_torso_behind_crossed_arms():
    import cv2

    from rig2wave.reconstruct.texture import arms_over_torso

    H = W = 120
    j = {k: np.array(v, float) for k, v in {
        "right_arm": (38, 25), "left_arm": (82, 25), "right_up_leg": (45, 98), "left_up_leg": (75, 98),
        "right_forearm": (28, 62), "right_hand": (72, 50), "left_forearm": (92, 62), "left_hand": (48, 54)}.items()}
    torso = np.zeros((H, W), np.uint8)
    torso[20:100, 40:80] = 1
    arms = np.zeros((H, W), np.uint8)
    for s in ("right", "left"):
        pts = np.round(np.stack([j[f"{s}_arm"], j[f"{s}_forearm"], j[f"{s}_hand"]])).astype(np.int32)
        cv2.polylines(arms, [pts], False, 1, thickness=10)
    mask = (torso | arms) > 0
    img = np.zeros((H, W, 3), np.uint8)
    img[torso > 0] = (40, 160, 160)  # the shirt
    img[arms > 0] = (230, 180, 140)  # the arms, drawn over it (crossed on the chest)
    over, own = arms_over_torso(mask, j)
    assert over[52, 60] and not over[85, 60] and own[85, 60]
    back = back_texture(img, mask, None, None, j)
    assert np.abs(back[52, 60].astype(int) - (40, 160, 160)).sum() < 30  # the back of the torso
    assert np.array_equal(back[85, 60], img[85, 60])
    assert np.array_equal(back[40, 32], img[40, 32])  # the upper arm beside the torso keeps its colour


def test_restore_hair_gives_back_hair_the_contour_removal_repainted():
    from rig2wave.reconstruct.texture import restore_hair

    img = np.full((30, 30, 3), (240, 200, 170), np.uint8)
    hair = np.zeros((30, 30), bool)
    hair[2:12, 2:28] = True
    img[hair] = (60, 40, 30)
    nc = img.copy()
    nc[8:12, 5:20] = (240, 200, 170)  # the fringe, inpainted in skin colour
    out = restore_hair(nc, img, hair)
    assert np.array_equal(out, img)
    assert np.array_equal(restore_hair(img, img, hair), img)


def test_limb_groups_follow_the_chains_of_the_skeleton():
    from rig2wave.domain import canonical_parents, canonical_skeleton_names
    from rig2wave.reconstruct.texture import limb_groups

    names = canonical_skeleton_names()
    J = len(names)
    g = limb_groups(canonical_parents(), np.arange(J)[:, None], np.ones((J, 1)))
    of = dict(zip(names, g))
    assert of["right_hand"] == of["right_forearm"] == of["right_arm"] == of["right_shoulder"]
    assert of["left_foot"] == of["left_up_leg"] != of["right_up_leg"]
    assert of["head"] == of["neck"] and of["chest"] == of["spine"] != of["hips"]
    assert len({of["right_hand"], of["left_hand"], of["head"], of["chest"], of["hips"]}) == 5
    # the strongest of several influences decides
    two = limb_groups(canonical_parents(), np.array([[names.index("chest"), names.index("left_hand")]]),
                      np.array([[0.3, 0.7]]))
    assert two[0] == of["left_hand"]


def test_inpaint_by_label_fills_each_part_from_its_own_colours():
    from rig2wave.reconstruct.texture import inpaint_by_label

    tex = np.zeros((20, 20, 3), np.uint8)
    tex[:, :10] = (200, 0, 0)   # part 0 on the left
    tex[:, 10:] = (0, 0, 200)   # part 1 on the right
    tex[:, 6:14] = (0, 255, 0)  # hair drawn over both
    labels = np.zeros((20, 20), np.int32)
    labels[:, 10:] = 1
    hidden = np.zeros((20, 20), bool)
    hidden[:, 6:14] = True
    out = inpaint_by_label(tex, labels, hidden, ~hidden)
    assert (out[:, 6:10] == (200, 0, 0)).all() and (out[:, 10:14] == (0, 0, 200)).all()
    np.testing.assert_array_equal(out[~hidden], tex[~hidden])
    # a part with no visible pixel of its own takes the nearest visible colour of any part
    labels[:, 8:12] = 2
    out = inpaint_by_label(tex, labels, hidden, ~hidden)
    assert not (out[hidden] == (0, 255, 0)).all(axis=-1).any()


def test_hidden_surface_textures_complete_the_body_under_the_hair():
    from rig2wave.domain import Framing
    from rig2wave.reconstruct.texture import hidden_surface_textures, surface_textures

    H = W = 40
    mask = np.zeros((H, W), bool)
    mask[4:36, 8:32] = True
    img = np.full((H, W, 3), 255, np.uint8)
    img[mask] = (230, 180, 150)          # torso (skin)
    img[4:36, 8:14] = (40, 90, 200)      # an arm on the image's left (blue sleeve)
    hair = np.zeros((H, W), bool)
    hair[4:30, 8:18] = True              # long hair over the arm and the torso's side
    img[hair] = (90, 50, 20)
    framing = Framing((H, W), (20.0, 36.0), 0.05)
    ys, xs = np.mgrid[4:36, 8:32]
    px = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)
    world = np.concatenate([(px - (20.0, 36.0)) * (0.05, -0.05), np.zeros((len(px), 1))], 1)
    vertices = np.concatenate([world, world])
    normals = np.concatenate([np.tile([0, 0, 1.0], (len(px), 1)), np.tile([0, 0, -1.0], (len(px), 1))])
    group = np.tile(np.where(px[:, 0] < 14, 1, 0), 2)  # arm pixels move with the arm
    joints = {}
    front, back = hidden_surface_textures(img, mask, hair, joints, 1.0, 2, framing, vertices, normals, group)
    hair_rgb = np.array((90, 50, 20))
    for t in (front, back):
        d = np.linalg.norm(t[mask].astype(float) - hair_rgb, axis=-1)
        assert d.min() > 60  # no hair colour left on the body
    assert (np.abs(front[10:28, 9:13].astype(int) - (40, 90, 200)) <= 2).all()     # the arm: its sleeve
    assert (np.abs(front[10:28, 15:17].astype(int) - (230, 180, 150)) <= 2).all()  # the torso: skin
    f0, _ = surface_textures(img, mask, hair, None, joints, 1.0, 2)
    np.testing.assert_array_equal(front[mask & ~hair], f0[mask & ~hair])  # visible: unchanged
    assert hidden_surface_textures(img, mask, None, joints, 1.0, 2, framing, vertices, normals, group) is None
