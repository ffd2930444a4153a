"""QA fixes of `rig2wave dataset build`: resumes refuse changed content options; the split never
leaves train or eval empty (from the full character list); a re-split relabels finished clips."""

import itertools
import json
import random
import shutil

import pytest

from rig2wave.cli import main
from rig2wave.errors import InputError
from rig2wave.training import dataset_build as db
from rig2wave.training.manifest import assign_splits, read_manifest, split_for, split_hash

POOL = ["twin", "alice", "bob", "carol", "dave", "erin", "frank"]


def test_assign_splits_never_leaves_a_split_empty():
    for k in (2, 3):
        for names in itertools.combinations(POOL, k):
            split, note = assign_splits(names, 0.2)
            assert set(split.values()) == {"train", "eval"}, names
            natural = {n: split_for(n, 0.2) for n in names}
            if set(natural.values()) == {"train", "eval"}:
                assert split == natural and note is None  # the hash split stands when it is not empty
            else:
                moved = [n for n in names if split[n] != natural[n]]
                assert len(moved) == 1 and moved[0] in note
                pick = min if split[moved[0]] == "eval" else max
                assert moved[0] == pick(names, key=split_hash)
    shuffled = POOL[:]
    random.Random(0).shuffle(shuffled)  # shards see the same list in any order: the same split
    assert assign_splits(shuffled, 0.2) == assign_splits(POOL, 0.2)
    assert assign_splits(["twin", "bob"], 0.2)[0] == {"twin": "eval", "bob": "train"}  # both hash to train
    assert assign_splits(["twin", "bob"], 0.2, ["bob"]) == ({"twin": "train", "bob": "eval"}, None)
    assert assign_splits(["twin"], 0.2)[0] == {"twin": "train"}  # one character: nothing to move
    assert set(assign_splits(["twin", "bob"], 0.0)[0].values()) == {"train"}  # 0 asks for no eval


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    from rig2wave.assets import EXAMPLE_DIR

    root = tmp_path_factory.mktemp("dsfix")
    draw = root / "drawings"
    for name in ("twin", "bob"):  # both hash to train at eval_fraction 0.2
        shutil.copytree(EXAMPLE_DIR, draw / name)
    return draw, root / "ds"


def _args(draw, out, motions="wave", *extra):
    return ["dataset", "build", "--drawings", str(draw), "--motions", motions, "--out", str(out),
            "--size", "32x32", "--max-frames", "2", "--turntable-frames", "0", "--quiet", *extra]


def test_split_resume_options_and_resplit(two, capsys):
    draw, out = two
    assert main(_args(draw, out)) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["characters_by_split"] == {"train": ["bob"], "eval": ["twin"]}
    assert "moved 'twin'" in summary["split"]["note"] and "moved 'twin'" in printed and "eval 1" in printed
    stored = json.loads((out / "dataset.json").read_text())["options"]
    assert stored["size"] == "32x32" and stored["max_frames"] == 2 and stored["turntable_frames"] == 0
    wave = out / "clips/twin__wave/frames/0000.png"
    before = wave.stat().st_mtime_ns

    # other content options into the same folder: refused, naming each option and the fix; nothing rebuilt
    bad = _args(draw, out)
    bad[bad.index("--size") + 1], bad[bad.index("--max-frames") + 1] = "40x40", "3"
    assert main(bad) == 2
    err = capsys.readouterr().err
    assert "size '32x32' -> '40x40'" in err and "max_frames 2 -> 3" in err and "new --out" in err
    cfg = db.DatasetConfig(drawings=str(draw), motions="wave", out=str(out), size="32x32", max_frames=2,
                           turntable_frames=4)
    with pytest.raises(InputError, match="turntable_frames 0 -> 4"):
        db.build_dataset(cfg)

    # a new motion with the same options resumes; a re-split by --eval-characters relabels finished clips
    assert main(_args(draw, out, "wave,walk", "--eval-characters", "bob")) == 0
    recs = {r["clip"]: r for r in read_manifest(out)}
    assert sorted(recs) == ["bob__walk", "bob__wave", "twin__walk", "twin__wave"]
    assert {c: r["split"] for c, r in recs.items()} == {"bob__walk": "eval", "bob__wave": "eval",
                                                         "twin__walk": "train", "twin__wave": "train"}
    assert wave.stat().st_mtime_ns == before  # relabelled, not rebuilt
    summary = json.loads((out / "summary.json").read_text())
    assert summary["characters"]["twin"]["clips"] == {"twin__wave": "skipped (finished)", "twin__walk": "built"}
    assert summary["characters"]["twin"]["split"] == "train" and summary["split"]["eval_characters"] == ["bob"]

    # a clip whose clip.json records other options is rebuilt, never reused
    cj = out / "clips/bob__walk/clip.json"
    rec = json.loads(cj.read_text())
    rec["options"]["size"] = "64x64"
    cj.write_text(json.dumps(rec))
    summary = db.build_dataset(db.DatasetConfig(drawings=str(draw), motions="wave,walk", out=str(out),
                                                size="32x32", max_frames=2, turntable_frames=0))
    status = summary["characters"]["bob"]["clips"]["bob__walk"]
    assert status.startswith("rebuilt") and "size '64x64' -> '32x32'" in status
    assert json.loads(cj.read_text())["options"]["size"] == "32x32"
    # the default split again (no --eval-characters): twin back in eval
    assert summary["characters_by_split"] == {"train": ["bob"], "eval": ["twin"]}
