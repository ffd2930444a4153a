import numpy as np
import pytest

from rig2wave.errors import InputError
from rig2wave.motion import rotations as rot
from rig2wave.motion.bvh import parse_bvh, write_bvh
from rig2wave.motion.library import builtin_source

TINY = """HIERARCHY
ROOT Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT Slider
  {
    OFFSET 0 1 0
    CHANNELS 4 Zrotation Xposition Yposition Zposition
    JOINT Tip
    {
      OFFSET 0 2 0
      CHANNELS 2 Xrotation Yrotation
      End Site
      {
        OFFSET 0 1 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 1 0 0 0
1 2 3 90 0 0 90 0.5 1 0 90 0
"""


def _write(tmp_path, text, name="m.bvh"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_any_channel_layout_position_channels_and_end_sites(tmp_path):
    d = parse_bvh(_write(tmp_path, TINY))
    assert d.names == ["Root", "Slider", "Tip", "Tip_End"]
    assert d.end_site.tolist() == [False, False, False, True]
    assert d.fps == pytest.approx(25.0)
    R, T = d.local_transforms()
    # frame 1: root yaw 90, slider Z 90 with its translation replaced by (0.5, 1, 0), tip X 90
    np.testing.assert_allclose(R[1, 0], rot.axis_rotation("Y", np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(R[1, 1], rot.axis_rotation("Z", np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(R[1, 2], rot.axis_rotation("X", np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(T[1, 1], [0.5, 1, 0])
    np.testing.assert_allclose(T[1, 0], [1, 2, 3])
    np.testing.assert_allclose(T[0, 2], [0, 2, 0])  # no position channels: the OFFSET


def test_shared_bvh_files_parse(shared_data):
    for rel, frames, joints in (("cmu1/jumping_jacks.bvh", 125, 38), ("fair1/dab.bvh", 339, 34),
                                ("fair1/jumping.bvh", 654, 34)):
        d = parse_bvh(shared_data / "bvh" / rel)
        assert d.num_frames == frames and len(d.names) == joints
        assert "Head_End" in d.names


def test_write_read_roundtrip(tmp_path):
    s = builtin_source("wave")
    p = write_bvh(tmp_path / "w.bvh", s.names, s.parents, s.offsets, s.rotations, s.translations[:, 0], s.fps,
                  order="YXZ", end_site=s.end_site, scale=100.0)
    d = parse_bvh(p)
    assert d.names == s.names and d.fps == pytest.approx(30.0)
    R, T = d.local_transforms()
    np.testing.assert_allclose(R, s.rotations, atol=1e-6)  # 6 decimals of a degree
    np.testing.assert_allclose(T / 100.0, s.translations, atol=1e-7)


BAD = {
    "truncated hierarchy": (TINY[:200], "truncated"),
    "truncated frames": (TINY.rsplit("\n", 2)[0] + "\n", "holds only 1 frame lines"),
    "short frame line": (TINY.replace("1 2 3 90 0 0 90 0.5 1 0 90 0", "1 2 3 90 0 0 90 0.5"), "line 25: 8 values"),
    "nan": (TINY.replace("1 2 3 90", "1 2 3 nan"), "line 25 (frame 1): Yrotation of joint 'Root'"),
    "absurd": (TINY.replace("1 2 3 90", "1 2 3 1e9"), "exceeds"),
    "zero frames": (TINY.replace("Frames: 2", "Frames: 0"), "0 frames"),
    "missing channels": (TINY.replace("    CHANNELS 4 Zrotation Xposition Yposition Zposition\n", ""),
                         "joint 'Slider' has no CHANNELS line"),
    "bad channel": (TINY.replace("Zrotation Xposition", "Qrotation Xposition"), "unknown channel 'Qrotation'"),
    "two roots": (TINY.replace("MOTION", "ROOT Other\n{\n OFFSET 0 0 0\n CHANNELS 0\n}\nMOTION"), "several ROOT"),
    "not a number": (TINY.replace("OFFSET 0 1 0", "OFFSET 0 x 0"), "line 8: expected a number"),
    "no motion": (TINY.split("MOTION")[0], "no MOTION section"),
    "not bvh": ("hello world\n", "does not start with HIERARCHY"),
    "bad frame time": (TINY.replace("Frame Time: 0.04", "Frame Time: 0"), "Frame Time"),
    "extra frames": (TINY + "0 0 0 0 0 0 0 0 1 0 0 0\n", "more frame lines"),
    "non-numeric value": (TINY.replace("1 2 3 90", "1 2 3 abc"), "'abc' is not a number"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_clear_errors(tmp_path, case):
    text, needle = BAD[case]
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as exc:
        parse_bvh(p)
    msg = str(exc.value)
    assert str(p) in msg and needle in msg, msg


def test_unreadable_file(tmp_path):
    with pytest.raises(InputError, match="cannot be read"):
        parse_bvh(tmp_path / "missing.bvh")


def test_bom_crlf_and_names_with_spaces(tmp_path):
    text = "\ufeff" + TINY.replace("JOINT Slider", "JOINT Left Slider").replace("\n", "\r\n")
    p = tmp_path / "w.bvh"
    p.write_bytes(text.encode("utf-8"))
    d = parse_bvh(p)
    assert d.names[1] == "Left Slider" and d.num_frames == 2
