import numpy as np
import pytest
from motion_helpers import a_pose_skeleton, skeleton_from_source

from rig2wave.domain import forward_kinematics
from rig2wave.errors import InputError
from rig2wave.motion import MotionConfig, load_source, retarget
from rig2wave.motion import rotations as rot
from rig2wave.motion.retarget import BONE_CHILD, detect_contacts, heading_rotation, prepare_source

LEG_BONES = {f"{s}_{p}" for s in ("left", "right") for p in ("up_leg", "leg")}
SHARED_BVH = ["cmu1/jumping_jacks.bvh", "fair1/dab.bvh", "fair1/jumping.bvh"]


def direction_errors(src, skeleton, motion, cfg):
    """Degrees between each target bone and its source chain, per frame (after rest alignment the
    target copies the source's directions; hips/chest measured on their up vector)."""
    s = prepare_source(src, cfg)
    _, P = s.fk()
    sj = {k: s.index(v) for k, v in s.joint_map.items()}
    if cfg.heading == "first_frame":
        P = P @ heading_rotation(P[0], sj).T
    X = forward_kinematics(skeleton, motion)[:, :, :3, 3].astype(np.float64)
    out = {}
    for j, c in list(BONE_CHILD.items()) + [("hips", "spine"), ("chest", "neck")]:
        if j in skeleton.names and c in skeleton.names and j in sj and c in sj:
            dt = X[:, skeleton.index(c)] - X[:, skeleton.index(j)]
            ds = P[:, sj[c]] - P[:, sj[j]]
            cos = np.sum(dt * ds, -1) / np.linalg.norm(dt, axis=-1) / np.linalg.norm(ds, axis=-1)
            out[j] = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return out


def bone_lengths(skeleton, motion):
    X = forward_kinematics(skeleton, motion)[:, :, :3, 3].astype(np.float64)
    p = skeleton.parents
    return np.linalg.norm(X[:, 1:] - X[:, p[1:]], axis=-1)


def ankle_clearance(skeleton, motion):
    X = forward_kinematics(skeleton, motion)[:, :, :3, 3]
    feet = [skeleton.index("left_foot"), skeleton.index("right_foot")]
    return X[:, feet, 1] - skeleton.rest_positions[feet, 1]


@pytest.mark.parametrize("rel", SHARED_BVH)
def test_shared_bvh_onto_a_pose(shared_data, rel):
    src = load_source(shared_data / "bvh" / rel)
    sk = a_pose_skeleton()
    raw_cfg = MotionConfig(foot_cleanup=False)
    raw = retarget(src, sk, raw_cfg)
    err = direction_errors(src, sk, raw, raw_cfg)
    allerr = np.concatenate(list(err.values()))
    assert allerr.mean() < 1.0 and allerr.max() < 2.0
    cfg = MotionConfig()
    m = retarget(src, sk, cfg)
    assert m.num_frames == raw.num_frames and np.isfinite(m.rotations).all()
    err = direction_errors(src, sk, m, cfg)
    unaffected = np.concatenate([v for k, v in err.items() if k not in LEG_BONES])
    assert unaffected.mean() < 1.0
    L = bone_lengths(sk, m)
    np.testing.assert_allclose(L, np.broadcast_to(L[0], L.shape), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(L[0], np.linalg.norm(sk.offsets()[1:], axis=-1), rtol=1e-4, atol=1e-5)
    assert ankle_clearance(sk, m).min() > -0.005  # feet above ground
    # turning preserved: the pelvis' heading change over the clip matches the source's
    s = prepare_source(src, cfg)
    _, P = s.fk()
    yaw_s = _pelvis_yaw(P, [s.index(s.joint_map[n]) for n in ("left_up_leg", "right_up_leg")])
    X = forward_kinematics(sk, m)[:, :, :3, 3]
    yaw_t = _pelvis_yaw(X, [sk.index("left_up_leg"), sk.index("right_up_leg")])
    np.testing.assert_allclose(yaw_t - yaw_t[0], yaw_s - yaw_s[0], atol=np.radians(3))


def _pelvis_yaw(P, lr):
    lat = P[:, lr[0]] - P[:, lr[1]]
    return np.unwrap(np.arctan2(-lat[:, 2], lat[:, 0]))


def test_round_trip_onto_own_skeleton_is_exact():
    """The built-in source skeleton maps one-to-one onto canonical joints: source -> its own rest pose."""
    src = load_source("dance")
    sk = skeleton_from_source(src)
    cfg = MotionConfig(foot_cleanup=False, heading="source")
    m = retarget(src, sk, cfg)
    W, P = src.fk()
    idx = [src.index(src.joint_map[n]) for n in sk.names]
    G = forward_kinematics(sk, m).astype(np.float64)
    np.testing.assert_allclose(G[:, :, :3, :3], W[:, idx], atol=2e-6)  # world rotations
    np.testing.assert_allclose(G[:, :, :3, 3], P[:, idx], atol=2e-6)  # and positions (scale 1, grounded)
    assert m.meta["scale"] == pytest.approx(1.0)


def test_round_trip_shared_bvh_limbs(shared_data):
    """fair1's trunk has more joints than the canonical set; its limbs and hips must come back exactly."""
    src = load_source(shared_data / "bvh" / "fair1" / "dab.bvh")
    sk = skeleton_from_source(src)
    m = retarget(src, sk, MotionConfig(foot_cleanup=False, heading="source"))
    W, _ = src.fk()
    G = forward_kinematics(sk, m).astype(np.float64)
    for n in ("hips", "neck", "head", "left_arm", "left_forearm", "left_hand", "right_up_leg", "right_leg",
              "right_foot", "right_shoulder"):
        np.testing.assert_allclose(G[:, sk.index(n), :3, :3], W[:, src.index(src.joint_map[n])], atol=2e-6)


def test_root_scaled_by_leg_length():
    src = load_source("walk")
    sk = a_pose_skeleton()
    small = sk.__class__(sk.names, sk.parents, sk.rest_positions * 0.5)
    cfg = MotionConfig(foot_cleanup=False)
    m1, m2 = retarget(src, sk, cfg), retarget(src, small, cfg)
    d1 = m1.root_positions[-1, [0, 2]] - m1.root_positions[0, [0, 2]]
    d2 = m2.root_positions[-1, [0, 2]] - m2.root_positions[0, [0, 2]]
    np.testing.assert_allclose(d2, 0.5 * d1, rtol=1e-4, atol=1e-5)
    _, P = src.fk()
    assert d1[1] / (P[-1, 0, 2] - P[0, 0, 2]) == pytest.approx(m1.meta["scale"], rel=1e-4)
    assert d1[1] > 3.0  # walking moves forwards (+Z)


def test_spin_turns_full_circle():
    sk = a_pose_skeleton()
    m = retarget(load_source("spin"), sk)
    X = forward_kinematics(sk, m)[:, :, :3, 3]
    yaw = _pelvis_yaw(X, [sk.index("left_up_leg"), sk.index("right_up_leg")])
    assert abs(np.degrees(yaw[-1] - yaw[0])) == pytest.approx(360, abs=3)


def test_foot_cleanup_plants_feet(shared_data):
    src = load_source(shared_data / "bvh" / "fair1" / "dab.bvh")
    sk = a_pose_skeleton()
    m = retarget(src, sk, MotionConfig())
    X = forward_kinematics(sk, m)[:, :, :3, 3].astype(np.float64)
    raw = forward_kinematics(sk, retarget(src, sk, MotionConfig(foot_cleanup=False)))[:, :, :3, 3]
    total = 0
    for side, segs in m.meta["contacts"].items():
        f = sk.index(f"{side}_foot")
        for a, b in segs:
            total += b - a
            hv = np.linalg.norm(np.diff(X[a:b, f][:, [0, 2]], axis=0), axis=-1)
            assert hv.max() < 0.01  # < 1 cm per frame while planted
        if segs:
            a, b = max(segs, key=lambda s: s[1] - s[0])
            raw_slide = np.ptp(raw[a:b, f][:, [0, 2]], axis=0).max()
            new_slide = np.ptp(X[a:b, f][:, [0, 2]], axis=0).max()
            assert new_slide < raw_slide or raw_slide < 1e-4
    assert total > 0.2 * 2 * m.num_frames


def test_detect_contacts_hysteresis_and_min_duration():
    cfg = MotionConfig(contact_speed=1.0, contact_height=0.05, contact_min_frames=3)
    A = np.zeros((30, 3))
    A[10:20, 1] = 0.3  # lifted foot
    A[22:, 1] = [0.03, 0.04, 0.05, 0.06, 0.065, 0.06, 0.05, 0.04]  # above 0.05 but below 1.5 x 0.05
    planted = detect_contacts(A, 0.0, 30.0, cfg)
    assert planted[:8].all() and not planted[9:21].any() and planted[21:].all()
    B = np.full((20, 3), 0.3)
    B[8:10, 1] = 0.0  # a 2-frame touch is shorter than contact_min_frames
    fast = MotionConfig(contact_speed=100.0, contact_height=0.05, contact_min_frames=3)
    assert detect_contacts(B, 0.0, 30.0, MotionConfig(contact_speed=100.0, contact_min_frames=2))[8:10].all()
    assert not detect_contacts(B, 0.0, 30.0, fast).any()


def test_resample_and_trim():
    src = load_source("wave")  # 120 frames at 30 fps
    sk = a_pose_skeleton()
    m60 = retarget(src, sk, MotionConfig(fps=60, foot_cleanup=False))
    m30 = retarget(src, sk, MotionConfig(foot_cleanup=False))
    assert m60.fps == 60 and m60.num_frames == 239
    np.testing.assert_allclose(m60.rotations[::2], m30.rotations, atol=1e-5)
    # odd frames are the slerp midpoints of the source's local rotations
    s60 = src.resampled(60.0)
    q = rot.quat_continuous(rot.matrix_to_quat(src.rotations), axis=0)
    mid = rot.quat_to_matrix(rot.slerp(q[10], q[11], np.full(q.shape[1], 0.5)))
    np.testing.assert_allclose(s60.rotations[21], mid, atol=1e-12)
    part = retarget(src, sk, MotionConfig(fps=60, start=20, end=50, foot_cleanup=False, heading="source"))
    full = retarget(src, sk, MotionConfig(fps=60, foot_cleanup=False, heading="source"))
    assert part.num_frames == 30
    np.testing.assert_allclose(part.rotations, full.rotations[20:50], atol=1e-5)


def test_too_long_refused_with_trim_hint():
    src = load_source("idle")
    with pytest.raises(InputError, match="--start/--end"):
        retarget(src, a_pose_skeleton(), MotionConfig(fps=240, max_frames=500))
    m = retarget(src, a_pose_skeleton(), MotionConfig(fps=240, max_frames=500, start=100, end=600))
    assert m.num_frames == 500
    with pytest.raises(InputError, match="past its end"):
        retarget(src, a_pose_skeleton(), MotionConfig(start=5000))


def test_extra_and_landmark_joints_follow_parent():
    from rig2wave.domain import Skeleton

    sk = a_pose_skeleton()
    names = list(sk.names) + ["tail"]
    rest = np.vstack([sk.rest_positions, [[0, 0.9, -0.2]]])
    sk2 = Skeleton(names, np.append(sk.parents, sk.index("hips")), rest)
    m = retarget(load_source("dance"), sk2)
    for n in ("tail", "nose", "left_eye", "head_top"):
        np.testing.assert_allclose(m.rotations[:, sk2.index(n)], np.broadcast_to(np.eye(3), (m.num_frames, 3, 3)),
                                   atol=1e-6)


def test_hips_below_an_extra_root_with_constant_yaw():
    """A 'Reference' root above the hips (as some exporters write) turned by 90 degrees: the
    mapping finds the hips anyway and heading='first_frame' removes the constant turn."""
    from dataclasses import replace

    src = load_source("walk")
    F, J = src.rotations.shape[:2]
    yaw = rot.axis_rotation("Y", np.pi / 2)
    R = np.concatenate([np.broadcast_to(yaw, (F, 1, 3, 3)), src.rotations], axis=1)
    T = np.concatenate([np.zeros((F, 1, 3)), src.translations], axis=1)
    wrapped = replace(src, names=["Reference"] + src.names, parents=np.concatenate([[-1], src.parents + 1]),
                      offsets=np.vstack([[0, 0, 0], src.offsets]), rotations=R, translations=T,
                      end_site=np.concatenate([[False], src.end_site]))
    sk = a_pose_skeleton()
    a, b = retarget(src, sk), retarget(wrapped, sk)
    np.testing.assert_allclose(b.rotations, a.rotations, atol=1e-5)
    np.testing.assert_allclose(b.root_positions, a.root_positions, atol=1e-5)
    keep = retarget(wrapped, sk, MotionConfig(heading="source"))
    X = forward_kinematics(sk, keep)[:, :, :3, 3]
    assert X[-1, 0, 0] - X[0, 0, 0] > 3.0  # walking along +X now (forward turned by +90 deg about Y)
