import json
import shutil

import numpy as np
import pytest

from rig2wave.cli import main
from rig2wave.domain import forward_kinematics
from rig2wave.errors import ConfigError, InputError
from rig2wave.training import dataset_build as db
from rig2wave.training.manifest import read_manifest, verify_record


def _example_folder(dst):
    from rig2wave.assets import EXAMPLE_DIR

    shutil.copytree(EXAMPLE_DIR, dst)
    return dst


def test_discover_character_folders_and_plain_images(tmp_path):
    ex = _example_folder(tmp_path / "d" / "girl")
    (tmp_path / "d" / "solo.png").write_bytes((ex / "drawing.png").read_bytes())
    (tmp_path / "d" / "solo_mask.png").write_bytes((ex / "hair_front.png").read_bytes())
    (tmp_path / "d" / "solo_sdi_front.png").write_bytes((ex / "sdi_front.png").read_bytes())
    (tmp_path / "d" / "solo_char_cfg.yaml").write_text((ex / "char_cfg.yaml").read_text())
    found = db.discover_characters(tmp_path / "d")
    assert list(found) == ["girl", "solo"]  # companions are not drawings of their own
    assert found["girl"]["image"].endswith("drawing.png") and found["girl"]["joints"].endswith("char_cfg.yaml")
    assert set(found["girl"]) == {"image", "joints", "hair_front", "sdi_front", "sdi_back"}
    assert found["solo"]["mask"].endswith("solo_mask.png") and found["solo"]["sdi_front"].endswith("solo_sdi_front.png")
    assert found["solo"]["joints"].endswith("solo_char_cfg.yaml")
    assert list(db.discover_characters(ex)) == ["girl"]  # the folder itself is one character
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no drawings found"):
        db.discover_characters(tmp_path / "empty")


def test_discover_motions(tmp_path, shared_data):
    m = db.discover_motions(str(shared_data / "bvh"))
    assert {"cmu1-jumping_jacks", "fair1-dab", "fair1-jumping"} <= set(m)
    assert db.discover_motions("walk, wave") == {"walk": "walk", "wave": "wave"}
    with pytest.raises(InputError, match="neither a folder"):
        db.discover_motions("walk,moonwalk")


def test_turntable_motion_turns_once_with_easing():
    from rig2wave.motion import reference_skeleton

    sk = reference_skeleton()
    m = db.turntable_motion(sk, 60, 8.0)
    th = db.eased_angles(60)
    assert th[0] == 0 and th[-1] == pytest.approx(2 * np.pi)
    steps = np.diff(th)
    assert steps[0] < steps[30] and steps[-1] < steps[30] and (steps > 0).all()  # eased, monotonic
    assert np.allclose(m.rotations[:, 1:], np.eye(3), atol=1e-6)  # rest pose below the root
    G = forward_kinematics(sk, m)
    hand = sk.index("right_hand")
    root = sk.rest_positions[0]
    r = sk.rest_positions[hand] - root
    k = 15  # a quarter turn or so: the hand's offset is rotated about +Y, height kept
    c, s = np.cos(th[k]), np.sin(th[k])
    expect = np.array([c * r[0] + s * r[2], r[1], -s * r[0] + c * r[2]]) + root
    np.testing.assert_allclose(G[k, hand, :3, 3], expect, atol=1e-5)


def test_shards_partition_the_characters():
    names = [f"c{i}" for i in range(40)]
    parts = [{n for n in names if db.shard_of(n, 3) == i} for i in range(3)]
    assert set().union(*parts) == set(names) and sum(map(len, parts)) == 40
    assert all(parts)
    with pytest.raises(ConfigError, match="i/n"):
        db.parse_shard("2")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("dsb")
    draw = root / "drawings"
    _example_folder(draw / "girl")
    (draw / "broken").mkdir()
    (draw / "broken" / "texture.png").write_bytes(b"not a png")
    out = root / "ds"
    rc = main(["dataset", "build", "--drawings", str(draw), "--motions", "wave", "--out", str(out),
               "--size", "48x48", "--max-frames", "4", "--turntable-frames", "5", "--quiet"])
    assert rc == 0
    return draw, out


def test_build_writes_clips_manifest_and_reports_failures(built):
    draw, out = built
    recs = read_manifest(out)
    assert sorted(r["clip"] for r in recs) == ["girl__turntable", "girl__wave"]
    by = {r["clip"]: r for r in recs}
    assert by["girl__turntable"]["num_frames"] == 5 and by["girl__wave"]["num_frames"] == 4
    assert by["girl__wave"]["size"] == [48, 48]
    for r in recs:
        verify_record(out, r, full=True)
        clip = out / r["path"]
        for sub in ("frames", "guidance/coarse", "guidance/mask", "guidance/pose", "guidance/silhouette"):
            assert len(list((clip / sub).glob("*.png"))) == r["num_frames"], sub
        for ref in ("image.png", "image_nc.png", "pose.png"):
            assert (clip / "guidance" / "ref" / ref).is_file()
        assert (clip / "character" / "character.json").is_file()  # the build, linked
    summary = json.loads((out / "summary.json").read_text())
    assert "texture.png" in summary["failed_characters"]["broken"]  # reported with its reason, not fatal
    assert summary["clips"] == 2
    assert (out / "preview.png").is_file()


def test_build_resumes_and_rebuilds_unfinished_clips(built):
    draw, out = built
    before = (out / "clips/girl__wave/frames/0000.png").stat().st_mtime_ns
    (out / "clips/girl__turntable/clip.json").unlink()  # an interrupted clip
    cfg = db.DatasetConfig(drawings=str(draw), motions="wave", out=str(out), size="48x48", max_frames=4,
                           turntable_frames=5)
    summary = db.build_dataset(cfg)
    rep = summary["characters"]["girl"]
    assert rep["build"].startswith("skipped") and rep["clips"]["girl__wave"].startswith("skipped")
    assert rep["clips"]["girl__turntable"] == "built"
    assert (out / "clips/girl__wave/frames/0000.png").stat().st_mtime_ns == before
    assert summary["clips"] == 2


def test_merge_from_clip_json_of_independent_shards(built, tmp_path):
    _, out = built
    (out / "manifest.jsonl").unlink()
    assert main(["dataset", "merge", str(out), "--quiet"]) == 0
    assert sorted(r["clip"] for r in read_manifest(out)) == ["girl__turntable", "girl__wave"]


def test_parallel_workers_give_the_same_files(built, tmp_path):
    draw, out = built
    par = tmp_path / "drawings"
    shutil.copytree(draw / "girl", par / "girl")
    shutil.copytree(draw / "girl", par / "twin")
    cfg = db.DatasetConfig(drawings=str(par), motions="wave", out=str(tmp_path / "ds"), size="48x48", max_frames=4,
                           turntable_frames=5, workers=2)
    summary = db.build_dataset(cfg)
    assert summary["clips"] == 4 and not summary["failed_clips"]
    serial = {r["clip"]: r for r in read_manifest(out)}
    for r in read_manifest(tmp_path / "ds"):
        if r["character"] == "girl":  # same inputs, another process: byte-identical clips
            assert r["files"] == serial[r["clip"]]["files"]


def test_independent_shards_merge_into_one_manifest(built, tmp_path):
    draw, _ = built
    par = tmp_path / "drawings"
    for name in ("girl", "alice"):  # shard_of: girl -> 0, alice -> 1 of 2
        shutil.copytree(draw / "girl", par / name)
    out = tmp_path / "ds"
    common = ["dataset", "build", "--drawings", str(par), "--motions", "wave", "--out", str(out), "--size", "48x48",
              "--max-frames", "3", "--turntable-frames", "0", "--quiet"]
    assert main(common + ["--shard", "1/2"]) == 0
    assert [r["character"] for r in read_manifest(out)] == ["alice"]
    assert main(common + ["--shard", "0/2"]) == 0  # another machine's shard, same folder
    assert sorted(r["clip"] for r in read_manifest(out)) == ["alice__wave", "girl__wave"]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["shards"]) == {"shard-0-of-2.json", "shard-1-of-2.json"}
    assert set(summary["characters"]) == {"girl", "alice"}
