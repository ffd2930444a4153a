"""OpenPose-18 conventions (paper-code-notes §1.7), checked against a committed golden image and
against the conventions directly (palette, x0.6 limbs, joint radius, depth order, R/B swap)."""

from pathlib import Path

import numpy as np
import pytest

from rig2wave.render.openpose import LIMBS, OPENPOSE_JOINTS, PALETTE, draw_openpose, keypoints_from_world

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "openpose_golden.png"

# A hand-built frontal skeleton on a 96x128 canvas (x, y pixels), OpenPose-18 order.
KP = np.array([
    [48, 18], [48, 30], [36, 31], [30, 48], [26, 64], [60, 31], [66, 48], [70, 64],
    [41, 66], [40, 90], [39, 114], [55, 66], [56, 90], [57, 114], [45, 15], [51, 15], [42, 17], [54, 17],
], np.float64)
# depth (camera distance): the right arm is far, the left arm near
DEPTH = np.full(18, 5.0)
DEPTH[[2, 3, 4]] = 5.3
DEPTH[[5, 6, 7]] = 4.7
VALID = np.ones(18, bool)


def _swap(c):
    return tuple(c[::-1])


def test_matches_golden_image():
    from PIL import Image

    img = draw_openpose(KP, DEPTH, VALID, (96, 128))
    # produced once by Image.fromarray(img).save(GOLDEN), checked by eye against the conventions, committed
    assert GOLDEN.is_file(), f"golden image {GOLDEN} is missing"
    np.testing.assert_array_equal(img, np.asarray(Image.open(GOLDEN).convert("RGB")))


def test_conventions_palette_intensity_and_swap():
    rgb = draw_openpose(KP, DEPTH, VALID, (96, 128), channel_order="rgb")
    uni = draw_openpose(KP, DEPTH, VALID, (96, 128))
    np.testing.assert_array_equal(uni, rgb[..., ::-1])
    assert len(LIMBS) == 17 and len(PALETTE) == 18 and len(OPENPOSE_JOINTS) == 18
    assert (2, 16) not in LIMBS and (5, 17) not in LIMBS  # no ear-shoulder links
    # joints at full intensity (joint 4 = right wrist: nothing is drawn over it)
    assert tuple(rgb[64, 26]) == PALETTE[4]
    # a limb's middle at 0.6 x its palette colour (limb 8: right knee -> right ankle)
    mid = ((KP[9] + KP[10]) / 2).astype(int)
    assert tuple(rgb[mid[1], mid[0]]) == tuple(int(0.6 * c) for c in PALETTE[8])
    assert tuple(uni[mid[1], mid[0]]) == _swap(tuple(int(0.6 * c) for c in PALETTE[8]))
    # joint radius 4: inside at distance 4 along x, outside at 6 (background limb-free side)
    x, y = KP[4].astype(int)
    assert tuple(rgb[y, x - 4]) == PALETTE[4] and tuple(rgb[y, x - 6]) == (0, 0, 0)


def test_near_limbs_drawn_over_far_ones():
    # two crossing limbs: right upper arm (limb 2: 2->3) and left upper arm (limb 4: 5->6)
    kp = KP.copy()
    kp[2], kp[3], kp[5], kp[6] = [30, 40], [66, 60], [66, 40], [30, 60]
    valid = np.zeros(18, bool)
    valid[[2, 3, 5, 6]] = True
    centre = (50, 48)  # crossing point
    d = np.full(18, 5.0)
    d[[2, 3]] = 4.0  # right arm nearer
    img = draw_openpose(kp, d, valid, (96, 128), channel_order="rgb")
    assert tuple(img[centre[1], centre[0]]) == tuple(int(0.6 * c) for c in PALETTE[2])
    d[[2, 3]] = 6.0  # now farther
    img = draw_openpose(kp, d, valid, (96, 128), channel_order="rgb")
    assert tuple(img[centre[1], centre[0]]) == tuple(int(0.6 * c) for c in PALETTE[4])


def test_invalid_joints_and_their_limbs_are_not_drawn():
    valid = VALID.copy()
    valid[[16, 17]] = False  # ears missing
    a = draw_openpose(KP, DEPTH, valid, (96, 128), channel_order="rgb")
    present = {tuple(c) for c in a.reshape(-1, 3)}
    for i in (16, 17):
        assert PALETTE[i] not in present
    assert tuple(int(0.6 * c) for c in PALETTE[14]) not in present  # limb 14: r-eye -> r-ear
    with pytest.raises(ValueError, match="channel_order"):
        draw_openpose(KP, DEPTH, VALID, (96, 128), channel_order="bgr")


def test_keypoints_from_world_face_points_follow_head():
    from rig2wave.domain import forward_kinematics, rest_motion
    from rig2wave.render.camera import Camera
    from scipy.spatial.transform import Rotation
    from synthetic import skeleton

    sk = skeleton()
    m = rest_motion(sk, 1)
    m.rotations[0, sk.index("head")] = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    G = forward_kinematics(sk, m)
    cam = Camera.fit(64, 64, sk.rest_positions)
    kp, d, valid = keypoints_from_world(sk.names, G[0, :, :3, 3], cam)
    assert valid.all()
    head = G[0, sk.index("head")]
    for k in (0, 14, 15, 16, 17):  # rigid: the head's transform applied to the rest offsets
        j = sk.index(OPENPOSE_JOINTS[k])
        p = head[:3, :3] @ (sk.rest_positions[j] - sk.rest_positions[sk.index("head")]) + head[:3, 3]
        np.testing.assert_allclose(kp[k], cam.project(p[None])[0][0], atol=1e-4)
    assert d[0] < d[16]  # the nose is nearer than the ears


def test_face_points_hidden_when_seen_from_behind():
    from rig2wave.render.camera import Camera, CameraConfig
    from synthetic import skeleton

    sk = skeleton()
    cam = Camera.fit(64, 64, sk.rest_positions, cfg=CameraConfig(orbit_deg=360.0), num_frames=4)
    _, _, front = keypoints_from_world(sk.names, sk.rest_positions, cam, 0)
    _, _, side = keypoints_from_world(sk.names, sk.rest_positions, cam, 1)  # camera on the character's left
    _, _, back = keypoints_from_world(sk.names, sk.rest_positions, cam, 2)
    assert front.all()
    assert not back[[0, 14, 15]].any() and back[[16, 17]].all() and back[1:14].all()
    assert side[17] and not side[16]  # the left ear faces the camera, the right one is behind the head
    _, _, all_back = keypoints_from_world(sk.names, sk.rest_positions, cam, 2, hide_occluded_face=False)
    assert all_back.all()
