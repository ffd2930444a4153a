"""The app's workflow without a browser: what a re-build re-uses, and bad inputs as one-line messages."""

import io

import numpy as np
import pytest
from PIL import Image

from rig2wave.errors import InputError
from rig2wave.reconstruct import ReconstructConfig
from rig2wave.ui.workflow import Limits, Workspace


def _png(mask):
    buf = io.BytesIO()
    Image.fromarray(mask.astype(np.uint8) * 255).save(buf, format="PNG")
    return buf.getvalue()


def test_rebuild_reuses_what_is_still_valid(tmp_path, monkeypatch):
    import rig2wave.reconstruct as rec_mod

    calls = []
    real = rec_mod.reconstruct
    monkeypatch.setattr(rec_mod, "reconstruct", lambda *a, **k: calls.append(1) or real(*a, **k))
    ws = Workspace(tmp_path / "s", reconstruct_cfg=ReconstructConfig(grid_resolution=80))
    info = ws.set_drawing(None, example=True)
    joints = info["joints"]
    assert ws.build(joints, {})["reused"] == [] and len(calls) == 1
    sk0, sdi0 = ws.character.skeleton.rest_positions.copy(), ws.character.sdi_weight.copy()

    moved = dict(joints, right_elbow=[joints["right_elbow"][0] - 10, joints["right_elbow"][1] + 6])
    r = ws.build(moved, {})
    assert "reconstruction" in r["reused"] and "rig" not in r["reused"] and len(calls) == 1
    i = ws.character.skeleton.index("right_forearm")
    assert not np.allclose(ws.character.skeleton.rest_positions[i], sk0[i])
    assert np.array_equal(ws.character.sdi_weight, sdi0)

    sdi = np.zeros((info["height"], info["width"]), bool)
    sdi[300:340, 220:300] = True  # paint a new SDI region on the dress
    r = ws.build(moved, {"sdi_front": _png(sdi)})
    assert r["reused"] == ["reconstruction", "rig"] and len(calls) == 1
    assert (ws.character.sdi_weight > sdi0 + 0.5).sum() > 20
    assert ws.build(moved, {"sdi_front": _png(sdi)})["reused"] == ["everything"]

    head = dict(moved, neck=[joints["neck"][0] + 6, joints["neck"][1]])  # the head shapes the hair layering
    assert "reconstruction" not in ws.build(head, {"sdi_front": _png(sdi)})["reused"] and len(calls) == 2
    assert (tmp_path / "s" / "character" / "character.json").is_file() and (tmp_path / "s" / "turntable.png").is_file()
    with pytest.raises(InputError, match="mask is empty"):  # an erased mask is a message, not a build
        ws.build(head, {"mask": _png(np.zeros_like(sdi))})
    with pytest.raises(InputError, match="outside the drawing"):
        ws.build(dict(head, neck=[-5, 40]), {})


def test_bad_inputs_are_messages(tmp_path):
    ws = Workspace(tmp_path / "s")
    with pytest.raises(InputError, match="upload a drawing"):
        ws.build(None, {})
    with pytest.raises(InputError, match="BVH"):
        ws.set_bvh(b"HIERARCHY\nROOT Hips\n{ garbage")
    assert not (tmp_path / "s" / "motion.bvh").exists()
    from rig2wave.motion import export_builtin

    bvh = next(p for p in export_builtin(tmp_path / "bvh") if p.name == "wave.bvh")
    info = ws.set_bvh(bvh.read_bytes())
    assert info["frames"] > 10 and (tmp_path / "s" / "motion.bvh").read_bytes() == bvh.read_bytes()
    with pytest.raises(InputError, match="more than"):
        Workspace(tmp_path / "t", limits=Limits(max_upload_bytes=100)).set_bvh(bvh.read_bytes())
    with pytest.raises(InputError, match="build the character first"):
        ws.animate("wave", 128, None, "soft", 4)
    with pytest.raises(InputError, match="animate first"):
        ws.download("video.mp4")
    with pytest.raises(InputError, match="no such download"):
        ws.download("../../etc/passwd")
