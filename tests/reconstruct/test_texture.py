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
