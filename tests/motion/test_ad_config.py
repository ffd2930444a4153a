"""AnimatedDrawings motion configs (--motion motion.yaml) and retarget configs (--mapping, tuple tags read safely)."""

from __future__ import annotations

import numpy as np
import pytest

from bvh_conventions import write_convention
from rig2wave.errors import ConfigError, InputError
from rig2wave.motion import MotionConfig, load_source, retarget
from rig2wave.motion.ad_config import read_retarget_config
from rig2wave.motion.library import reference_skeleton
from rig2wave.motion.mapping import load_mapping_file

FAIR1 = {"hips": "Hips", "chest": "Spine3", "neck": "Neck", "left_arm": "LeftArm", "left_forearm": "LeftForeArm",
         "left_hand": "LeftHand", "right_up_leg": "RightUpLeg", "right_leg": "RightLeg", "right_foot": "RightFoot"}


def test_every_shared_retarget_config_is_read(shared_data):
    R = shared_data / "config" / "retarget"
    got = {p.stem: read_retarget_config(p) for p in sorted(R.glob("*.yaml"))}
    assert set(got) >= {"fair1_ppf", "fair1_spf", "cmu1_pfp", "mixamo_fff", "six_arms", "four_legs"}
    for name in ("fair1_ppf", "fair1_spf", "six_arms"):
        assert FAIR1.items() <= got[name].mapping.items(), name
    assert {"left_arm": "LeftShoulder", "left_forearm": "LeftElbow", "left_hand": "LeftWrist", "chest": "Chest2",
            "head": "Head", "left_up_leg": "LeftHip"}.items() <= got["cmu1_pfp"].mapping.items()
    assert got["mixamo_fff"].mapping["chest"] == "Spine2" and got["mixamo_fff"].mapping["head"] == "Head"
    assert "left_elbow2" in got["six_arms"].ignored  # extra arms follow their twins
    four = got["four_legs"]
    assert four.front_legs == {"left": "left", "right": "right"} and four.mapping["left_leg"] == "LeftLeg"
    assert load_mapping_file(R / "fair1_ppf.yaml") == got["fair1_ppf"].mapping


def test_every_shared_motion_config_plays_its_frames(shared_data):
    C = shared_data / "config" / "motion"
    for name, up, frames in (("dab", "z", 339), ("jumping", "z", 504), ("jumping_jacks", "y", 125)):
        s = load_source(C / f"{name}.yaml")
        assert (s.meta["up_axis"], s.num_frames, s.meta["format"]) == (up, frames, "ad_motion"), name
    s = load_source(C / "dab.yaml", MotionConfig(mapping=str(shared_data / "config/retarget/fair1_ppf.yaml")))
    assert s.joint_map["chest"] == "Spine3" and "fair1_ppf.yaml" in s.meta["mapping_profile"]


def _motion_cfg(folder, bvh_rel, **keys):
    text = f"filepath: {bvh_rel}\n" + "".join(f"{k}: {v}\n" for k, v in keys.items())
    (folder / "motion.yaml").write_text(text)
    return folder / "motion.yaml"


def test_generated_motion_config_frames_up_and_relative_path(tmp_path):
    (tmp_path / "examples/bvh").mkdir(parents=True)
    (tmp_path / "examples/config/motion").mkdir(parents=True)
    write_convention(tmp_path / "examples/bvh/walk.bvh", "along_x", "y", 100.0, frames=40)
    cfg = _motion_cfg(tmp_path / "examples/config/motion", "examples/bvh/walk.bvh", start_frame_idx=5,
                      end_frame_idx=25, up="+y", scale=0.005, groundplane_joint="LeftFoot")
    whole = load_source(tmp_path / "examples/bvh/walk.bvh")
    s = load_source(cfg)
    assert s.num_frames == 20 and s.meta["ad_frames"] == [5, 25] and s.meta["up_axis"] == "y"
    np.testing.assert_array_equal(s.rotations, whole.rotations[5:25])
    assert s.meta["ad_recorded"] == {"groundplane_joint": "LeftFoot", "scale": 0.005}
    m = retarget(s, reference_skeleton(), MotionConfig(fps=15, unit="cm"))  # re-read: keeps the frames
    assert m.rotations.shape[0] == 10


@pytest.mark.parametrize("keys, match", [
    ({"start_frame_idx": 30, "end_frame_idx": 10}, "must be greater than start_frame_idx 30"),
    ({"up": "'-x'"}, "takes '\\+y' or '\\+z'"),
    ({"scale": -1}, "scale = -1"),
    ({"start_frame_idx": 999}, "start_frame_idx 999 is past the end"),
])
def test_motion_config_errors(tmp_path, keys, match):
    write_convention(tmp_path / "w.bvh", frames=20)
    cfg = _motion_cfg(tmp_path, "w.bvh", **keys)
    with pytest.raises(InputError, match=match) as e:
        load_source(cfg)
    assert str(cfg) in str(e.value)


def test_missing_bvh_and_wrong_kind_of_yaml(tmp_path):
    cfg = _motion_cfg(tmp_path, "nowhere/w.bvh", up="+z")
    with pytest.raises(InputError, match="filepath 'nowhere/w.bvh' is found neither next to the config"):
        load_source(cfg)
    (tmp_path / "r.yaml").write_text("char_joint_bvh_joints_mapping:\n  torso: !!python/tuple [Hips, Spine]\n")
    with pytest.raises(InputError, match="is an AnimatedDrawings retarget config, not a motion; pass it with --mapping"):
        load_source(tmp_path / "r.yaml")
    (tmp_path / "c.yaml").write_text("width: 3\nheight: 3\nskeleton: []\n")
    with pytest.raises(InputError, match="not an AnimatedDrawings motion config"):
        load_source(tmp_path / "c.yaml")


def test_tuple_tags_only_no_python_objects(tmp_path):
    p = tmp_path / "r.yaml"
    p.write_text("char_joint_bvh_joints_mapping:\n  left_elbow: !!python/tuple\n  - LeftArm\n  - LeftForeArm\n"
                 "  neck: !!python/tuple [Hips, Head]\n")
    assert read_retarget_config(p).mapping == {"left_forearm": "LeftForeArm", "head": "Head", "left_arm": "LeftArm"}
    marker = tmp_path / "ran"
    p.write_text(f"char_joint_bvh_joints_mapping:\n  x: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(ConfigError, match="cannot be read as YAML"):
        load_mapping_file(p)
    assert not marker.exists()
    p.write_text("char_joint_bvh_joints_mapping:\n  left_elbow: [LeftArm]\n")
    with pytest.raises(InputError, match="left_elbow = \\['LeftArm'\\]; give two BVH joint names"):
        read_retarget_config(p)
