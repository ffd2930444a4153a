"""--export-bvh: the retargeted motion as a BVH that replays exactly; --bone-names mixamo."""

from __future__ import annotations

import numpy as np
import pytest

from rig2wave.domain import forward_kinematics
from rig2wave.errors import InputError
from rig2wave.io.bone_names import bone_names
from rig2wave.motion import MotionConfig, load_source, retarget
from rig2wave.motion.bvh import parse_bvh
from rig2wave.motion.export import check_export_path, export_motion_bvh
from rig2wave.motion.library import reference_skeleton


@pytest.mark.parametrize("names", ["rig2wave", "mixamo"])
def test_exported_bvh_replays_the_motion(tmp_path, names):
    sk = reference_skeleton()
    m = retarget(load_source("wave"), sk)
    p = export_motion_bvh(tmp_path / "m.bvh", sk, m, names)
    d = parse_bvh(p)
    assert d.num_frames == m.num_frames and d.fps == pytest.approx(m.fps)
    assert "nose" not in d.names and "mixamorig:Nose" not in d.names  # face points follow the head
    # read back as a source (its own names recognised), the joints are where the motion puts them
    s = load_source(p, MotionConfig(unit="cm"))
    _, P = s.fk()
    G = forward_kinematics(sk, m)[..., :3, 3]
    want = bone_names(sk.names, names)
    for j, n in enumerate(sk.names):
        if want[j] in s.names:
            np.testing.assert_allclose(P[:, s.index(want[j])], G[:, j], atol=1e-4, err_msg=n)
    assert s.meta["mapping_profile"] == "standard"


def test_mixamo_names_cover_extra_limbs_and_free_joints():
    got = bone_names(["hips", "chest", "left_forearm", "right_arm_2", "head_top", "tail1", "left_eye"], "mixamo")
    assert got == ["mixamorig:Hips", "mixamorig:Spine1", "mixamorig:LeftForeArm", "mixamorig:RightArm_2",
                   "mixamorig:HeadTop_End", "tail1", "mixamorig:LeftEye"]
    assert bone_names(["hips", "mixamorig:Hips"], "mixamo") == ["mixamorig:Hips", "mixamorig:Hips_1"]


def test_export_path_replaces_a_file_only_with_overwrite(tmp_path):
    (tmp_path / "old.bvh").write_text("HIERARCHY\n")
    with pytest.raises(InputError, match="'.*old.bvh' exists; pass --overwrite to replace it"):
        check_export_path(tmp_path / "old.bvh")
    assert check_export_path(tmp_path / "old.bvh", overwrite=True) == tmp_path / "old.bvh"
    with pytest.raises(InputError, match="it is the input"):  # an input never, --overwrite or not
        check_export_path(tmp_path / "old.bvh", protect=[None, tmp_path / "old.bvh"], overwrite=True)
    with pytest.raises(InputError, match="is a folder"):
        check_export_path(tmp_path)
    with pytest.raises(InputError, match="does not exist; create it"):
        check_export_path(tmp_path / "no" / "m.bvh")
    assert check_export_path(tmp_path / "new.bvh") == tmp_path / "new.bvh"
