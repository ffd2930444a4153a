"""BVH files as other exporters write them (tests/motion/bvh_exporters.py) retarget to the same motion.

Mixamo, CMU (cgspeed, 120 fps), Motionbuilder, 3ds Max Biped (Z-up, inches, positions on every joint),
Unreal and Blender names (``_l`` / ``.L``), Rokoko's ``Reference`` root, Truebones' ``root``, Xsens MVN, Daz
Genesis (Bend/Twist joints, per-joint rotation orders), OptiTrack (mm, 6 channels everywhere), tabs/CRLF/
scientific notation, an FBX-converted Z-up body below a turning 'Armature' root, Kinect, iPi, MikuMikuDance,
a mirrored (left-handed, Unity) export, one frame: the character's joints land where the plain walk puts them.
"""

from __future__ import annotations

import numpy as np
import pytest

import bvh_exporters as E
from rig2wave.domain import forward_kinematics
from rig2wave.errors import InputError
from rig2wave.motion import MotionConfig, load_source, retarget
from rig2wave.motion import rotations as rot
from rig2wave.motion.bvh import parse_bvh
from rig2wave.motion.library import reference_skeleton
from rig2wave.motion.mapping import map_joints, shared_prefix
from rig2wave.motion.retarget import rest_facing

#: exporter -> (up axis it writes, its frame rate)
EXPECT = {"mixamo": ("y", 30), "cmu_cgspeed": ("y", 120), "motionbuilder": ("y", 120), "max_biped": ("z", 30),
          "unreal": ("y", 24), "blender_zup": ("z", 25), "rokoko_reference": ("y", 30), "truebones_root": ("y", 30),
          "xsens": ("y", 60), "daz": ("y", 30), "optitrack": ("y", 120), "armature_zup": ("y", 30), "upper_body": ("y", 30), "kinect_v2": ("y", 30), "ipi": ("y", 30), "mmd": ("y", 30), "unity_mirrored": ("y", 30), "text_oddities": ("y", 30),
          "one_frame": ("y", 30)}


@pytest.mark.parametrize("kind", E.KINDS)
def test_exporter_file_retargets_like_the_walk_it_holds(tmp_path, kind):
    path, orig = E.write(kind, tmp_path / f"{kind}.bvh", frames=16)
    up, fps = EXPECT[kind]
    src = load_source(path)
    assert (src.meta["up_axis"], src.fps, src.meta["mirrored"]) == (up, fps, kind == "unity_mirrored")
    assert set(orig.joint_map) <= set(src.joint_map)  # every canonical joint found by name or structure
    sk = reference_skeleton()
    cfg = MotionConfig(fps=fps)  # the walk resampled as the exporter sampled it
    P = forward_kinematics(sk, retarget(src, sk, cfg))[..., :3, 3]
    P0 = forward_kinematics(sk, retarget(orig, sk, cfg))[..., :3, 3]
    assert P.shape == P0.shape
    # within 1 cm everywhere (extra spine/neck joints move where the trunk bends by a few mm), face included:
    # a rest pose facing -Z or +X (Rokoko, Truebones) turned the head backwards by 0.19 m before
    np.testing.assert_allclose(P, P0, atol=0.01)


def test_rest_facing_turns_a_rest_pose_that_faces_away():
    s = E._walk(1)
    P = s.rest_positions()
    sj = {k: s.index(v) for k, v in s.joint_map.items()}
    assert np.array_equal(rest_facing(P, sj), np.eye(3))  # faces +Z already: exactly nothing
    for deg in (90.0, 180.0, -90.0):
        Y = rot.axis_rotation("Y", np.radians(deg))
        np.testing.assert_allclose(rest_facing(P @ Y.T, sj), Y.T, atol=1e-12)
    lat = sum((P[sj[f"left_{k}"]] - P[sj[f"right_{k}"]]) / np.linalg.norm(P[sj[f"left_{k}"]] - P[sj[f"right_{k}"]])
              for k in ("up_leg", "arm"))
    F = rot.frame_from_axes(P[sj["head"]] - P[sj["hips"]], lat)  # the walk's own body frame (1 deg off upright)
    for Q in (rot.axis_rotation("Z", -np.pi / 2), rot.axis_rotation("X", np.pi / 2) @ rot.axis_rotation("Y", 1.0)):
        lying = P @ Q.T  # a rest pose lying along +X or -Z (and turned): stood up and turned to face +Z
        np.testing.assert_allclose(lying @ rest_facing(lying, sj).T, P @ F, atol=1e-12)


def test_names_with_side_suffixes_prefixes_and_bend_joints():
    s = E._walk(1)
    rest = s.rest_positions()
    for kind, hits in (("max_biped", {"left_leg": "Bip01 L Calf", "hips": "Bip01 Pelvis"}),
                       ("unreal", {"left_forearm": "lowerarm_l", "right_up_leg": "thigh_r"}),
                       ("blender_zup", {"left_arm": "upper_arm.L", "right_leg": "shin.R"}),
                       ("daz", {"left_arm": "lShldrBend", "left_forearm": "lForearmBend", "left_up_leg": "lThighBend"}),
                       ("optitrack", {"left_arm": "Skeleton_LUArm", "right_forearm": "Skeleton_RFArm"})):
        b, _ = E.build(kind, frames=1)
        m, _ = map_joints(b.names, b.parents, b.rest_positions())
        assert {k: m[k] for k in hits} == hits, kind
    assert shared_prefix(["Bip01", "Bip01 Pelvis", "Bip01 L Thigh"]) == "Bip01 "
    assert shared_prefix(["Character1_Hips", "Character1_LeftLeg"]) == "Character1_"
    assert shared_prefix(["Hips", "Head", "LeftArm"]) == ""
    assert shared_prefix(["Left_Arm", "Left_Leg", "Right_Arm", "Right_Leg", "Hips"]) == ""  # no majority
    assert rest.shape[0] == len(s.names)


def test_keywords_in_any_case_and_a_pose_file(tmp_path):
    path, _ = E.write("one_frame", tmp_path / "a.bvh", frames=1)
    text = path.read_text()
    odd = (text.replace("JOINT", "Joint").replace("End Site", "End site").replace("Xrotation", "XROTATION")
           .replace("Frames: 1", "Frames:1").replace("Frame Time: 0.033333", "Frame Time: 0"))
    (tmp_path / "b.bvh").write_text(odd)
    a, b = parse_bvh(path), parse_bvh(tmp_path / "b.bvh")
    assert a.names == b.names and np.array_equal(a.frames, b.frames) and b.fps == pytest.approx(30.0)
    assert a.channels == b.channels


def test_decimal_commas_are_named_with_the_fix(tmp_path):
    path, _ = E.write("one_frame", tmp_path / "a.bvh", frames=1)
    head, body = path.read_text().rsplit("Frame Time: 0.033333\n", 1)
    (tmp_path / "c.bvh").write_text(head + "Frame Time: 0.033333\n" + body.replace(".", ","))
    with pytest.raises(InputError, match=r"c\.bvh', line \d+: '[-0-9,]+' is not a number; the file writes decimal "
                                         r"commas: export it with '\.' as the decimal separator"):
        parse_bvh(tmp_path / "c.bvh")


def test_upper_body_capture_keeps_the_legs_at_rest(tmp_path):
    """A file without legs (a seated or webcam capture) drives the trunk, arms and head; the character's legs
    stand in their rest pose on the ground (it was 'unknown skeleton': no legs to map)."""
    path, orig = E.write("upper_body", tmp_path / "u.bvh", frames=16)
    src = load_source(path)
    assert "left_foot" not in src.joint_map and src.meta["metres_per_unit"] == pytest.approx(0.01, rel=0.01)
    sk = reference_skeleton()
    P = forward_kinematics(sk, retarget(src, sk))[..., :3, 3]
    P0 = forward_kinematics(sk, retarget(orig, sk))[..., :3, 3]
    for a, b in (("left_arm", "left_forearm"), ("right_forearm", "right_hand"), ("chest", "head")):
        u, v = P[:, sk.index(b)] - P[:, sk.index(a)], P0[:, sk.index(b)] - P0[:, sk.index(a)]
        cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
        assert cos.min() > 0.9999, (a, b)
    Q = sk.rest_positions
    feet = [sk.index("left_foot"), sk.index("right_foot")]
    assert P[:, feet, 1].min() == pytest.approx(Q[feet, 1].min(), abs=1e-4)  # on the ground


def test_legs_under_other_names_still_ask_for_a_mapping(tmp_path):
    s, ex = E.build("one_frame", frames=1)
    s = E._renamed(s, {n: n.replace("UpLeg", "Oberschenkel").replace("Leg", "Bein").replace("Foot", "Fuss")
                       for n in s.names if n.startswith(("Left", "Right")) and ("Leg" in n or "Foot" in n)})
    path = E.write_exporter_bvh(tmp_path / "de.bvh", s, ex)
    with pytest.raises(InputError, match="(?s)cannot find the joints left_up_leg, left_leg, left_foot.*--mapping FILE"):
        load_source(path)


def test_fingers_named_alike_below_both_hands_are_read(tmp_path):
    """'Thumb1' below both hands (exporters that name fingers without a side): the second is 'Thumb1.001'
    (it was 'appears twice' and nothing was read)."""
    s, ex = E.build("one_frame", frames=1)
    s = E.add_leaf(s, "LeftHand", "Thumb1", [0.02, 0.0, 0.0])
    s = E.add_leaf(s, "RightHand", "Thumb1", [-0.02, 0.0, 0.0])
    path = E.write_exporter_bvh(tmp_path / "t.bvh", s, ex)
    d = parse_bvh(path)
    assert "Thumb1" in d.names and "Thumb1.001" in d.names and d.meta["renamed_joints"] == {"Thumb1.001": "Thumb1"}
    assert load_source(path).joint_map["left_hand"] == "LeftHand"


def test_japanese_joint_names_in_shift_jis(tmp_path):
    """MikuMikuDance converters write the Japanese bone names in Shift-JIS: read as such, mapped by the mmd
    profile (the names were replacement characters before)."""
    path, _ = E.write("mmd", tmp_path / "a.bvh", frames=1)
    sjis = tmp_path / "sjis.bvh"
    sjis.write_bytes(path.read_text(encoding="utf-8").encode("cp932"))
    src = load_source(sjis)
    assert src.meta["mapping_profile"] == "mmd" and src.joint_map["left_forearm"] == "左ひじ"
