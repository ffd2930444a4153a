import numpy as np
import pytest

from rig2wave.errors import ConfigError, InputError
from rig2wave.motion import MotionConfig, load_source
from rig2wave.motion.library import NAMES, PARENTS, REST
from rig2wave.motion.mapping import REQUIRED, load_mapping_file, map_joints, normalize


def _renamed(table: dict[str, str], prefix: str = "") -> list[str]:
    return [prefix + table.get(n, n) for n in NAMES]


def test_mixamo_prefixes():
    for prefix in ("mixamorig:", "mixamorig_", "mixamorig1:", ""):
        m, profile = map_joints(_renamed({}, prefix), PARENTS, REST)
        assert m["left_up_leg"] == f"{prefix}LeftUpLeg" and m["chest"] == f"{prefix}Spine1"
        assert m["left_shoulder"] == f"{prefix}LeftShoulder" and m["left_arm"] == f"{prefix}LeftArm"
        assert m["head_top"] == f"{prefix}Head_End" and m["spine"] == f"{prefix}Spine"
    assert normalize("mixamorig:Left_Up-Leg") == "leftupleg"


def test_cmu_cgspeed_names():
    names = _renamed({"Spine": "LowerBack", "Spine1": "Spine"})
    m, _ = map_joints(names, PARENTS, REST)
    assert m["spine"] == "LowerBack" and m["chest"] == "Spine" and m["left_forearm"] == "LeftForeArm"


def test_rokoko_names():
    ren = {"Spine": "Spine1", "Spine1": "Spine4", **{f"{s}UpLeg": f"{s}Thigh" for s in ("Left", "Right")},
           **{f"{s}Leg": f"{s}Shin" for s in ("Left", "Right")}}
    m, _ = map_joints(_renamed(ren), PARENTS, REST)
    assert m["left_up_leg"] == "LeftThigh" and m["right_leg"] == "RightShin" and m["chest"] == "Spine4"


def test_animated_drawings_files(shared_data):
    cmu = load_source(shared_data / "bvh" / "cmu1" / "jumping_jacks.bvh")
    assert cmu.meta["mapping_profile"] == "cmu_asf"
    assert (cmu.joint_map["left_arm"], cmu.joint_map["left_forearm"], cmu.joint_map["left_shoulder"]) == \
        ("LeftShoulder", "LeftElbow", "LeftCollar")
    assert cmu.joint_map["chest"] == "Chest2" and cmu.joint_map["neck"] == "Neck"  # lowerneck sits on Chest2
    fair = load_source(shared_data / "bvh" / "fair1" / "dab.bvh")
    assert fair.meta["up_axis"] == "z" and cmu.meta["up_axis"] == "y"
    assert fair.joint_map["chest"] == "Spine3" and fair.joint_map["left_up_leg"] == "LeftUpLeg"


def test_unknown_skeleton_error_lists_found_and_needed():
    names = [f"bone{i}" for i in range(len(NAMES))]
    with pytest.raises(InputError) as exc:
        map_joints(names, PARENTS, REST, "BVH file 'x.bvh'")
    msg = str(exc.value)
    assert "x.bvh" in msg and "bone7" in msg and all(r in msg for r in REQUIRED) and "--mapping" in msg


def test_user_mapping_file(tmp_path):
    names = _renamed({"LeftForeArm": "L_Elbow_Thing"})
    with pytest.raises(InputError, match="left_forearm"):
        map_joints(names, PARENTS, REST)
    f = tmp_path / "map.yaml"
    f.write_text("left_forearm: L_Elbow_Thing\nneck: null\n")
    m, profile = map_joints(names, PARENTS, REST, user=load_mapping_file(f), user_file=str(f))
    assert m["left_forearm"] == "L_Elbow_Thing" and "neck" not in m and profile == f"standard+{f}"
    f.write_text("left_forearm: NoSuchJoint\n")
    with pytest.raises(InputError, match="no joint 'NoSuchJoint'"):
        map_joints(names, PARENTS, REST, user=load_mapping_file(f), user_file=str(f))
    f.write_text("left_elbow: L_Elbow_Thing\n")
    with pytest.raises(ConfigError, match="unknown canonical joint"):
        load_mapping_file(f)


def test_mapping_must_follow_hierarchy(tmp_path):
    f = tmp_path / "map.yaml"
    f.write_text("left_forearm: RightForeArm\n")
    with pytest.raises(InputError, match="is not below"):
        map_joints(list(NAMES), PARENTS, REST, user=load_mapping_file(f), user_file=str(f))


def test_mapping_through_config_and_bvh(tmp_path):
    from rig2wave.motion.bvh import write_bvh
    from rig2wave.motion.library import builtin_source

    s = builtin_source("bow")
    names = [n.replace("LeftForeArm", "LBone07") for n in s.names]
    p = write_bvh(tmp_path / "b.bvh", names, s.parents, s.offsets, s.rotations, s.translations[:, 0], s.fps,
                  end_site=s.end_site)
    with pytest.raises(InputError, match="joints found: .*LBone07"):
        load_source(p)
    (tmp_path / "m.yaml").write_text("left_forearm: LBone07\n")
    src = load_source(p, MotionConfig(mapping=str(tmp_path / "m.yaml")))
    assert src.joint_map["left_forearm"] == "LBone07" and np.isfinite(src.rotations).all()


def test_retarget_applies_the_configs_reading_settings(tmp_path):
    """load_source(path) then retarget(..., cfg with a mapping) reads the file with cfg's mapping."""
    from rig2wave.motion import reference_skeleton, retarget
    from rig2wave.motion.bvh import write_bvh
    from rig2wave.motion.library import builtin_source

    s = builtin_source("bow")
    names = [n.replace("LeftArm", "LeftArmX") for n in s.names]
    p = write_bvh(tmp_path / "b.bvh", names, s.parents, s.offsets, s.rotations, s.translations[:, 0], s.fps,
                  end_site=s.end_site)
    (tmp_path / "a.yaml").write_text("left_arm: LeftArmX\n")
    src = load_source(p, MotionConfig(mapping=str(tmp_path / "a.yaml")))
    assert src.joint_map["left_arm"] == "LeftArmX"
    assert retarget(src, reference_skeleton(), MotionConfig(mapping=str(tmp_path / "a.yaml"))).num_frames == 90
    # a different mapping in the retarget config re-reads the file with it (here: an invalid one)
    (tmp_path / "b.yaml").write_text("left_arm: LeftArmX\nleft_forearm: null\n")
    with pytest.raises(InputError, match="left_forearm"):
        retarget(src, reference_skeleton(), MotionConfig(mapping=str(tmp_path / "b.yaml")))
