"""One character: its clips are split by motion so that training has held-out clips to validate on."""

from rig2wave.training.manifest import clip_splits, split_hash


def test_one_character_holds_out_the_clip_with_the_smallest_hash():
    clips = ["ex__turntable", "ex__walk", "ex__wave"]
    by_clip, note = clip_splits(["ex"], clips, 0.2)
    held = min(clips, key=split_hash)
    assert by_clip == {c: "eval" if c == held else "train" for c in clips}
    assert list(by_clip.values()).count("eval") == 1 and held in note
    assert clip_splits(["ex"], list(reversed(clips)), 0.2) == (by_clip, note)  # order-free


def test_no_clip_split_when_the_character_split_works():
    assert clip_splits(["a", "b"], ["a__walk", "b__walk"], 0.2) == ({}, None)
    assert clip_splits(["ex"], ["ex__walk"], 0.2) == ({}, None)  # one clip: nothing to hold out
    assert clip_splits(["ex"], ["ex__walk", "ex__wave"], 0.0) == ({}, None)  # no eval wanted
    assert clip_splits(["ex"], ["ex__walk", "ex__wave"], 0.2, ["ex"]) == ({}, None)  # the user chose
