"""The dataset manifest: JSON lines, one record per clip, with checksums.

Layout of a dataset folder (written by ``rig2wave dataset build``)::

    DATASET/
      characters/<character>/       build output (character.glb, character.json, ...)
      clips/<character>__<motion>/  an animation folder (docs/conventions.md) whose frames/ is the
                                    stylised ground truth; clip.json (its manifest record) marks it
                                    finished; character/ links to characters/<character>;
                                    <character>__turntable is the rest-pose turntable
      dataset.json                  the content options every clip shares (a build with others is
                                    refused) and the train/eval split of every character
      manifest.jsonl                one record per finished clip (all shards merged)
      summary.json                  characters/clips built, skipped and failed, with reasons
      parts/shard-i-of-n.json       each shard's own report (merged into summary.json); run-i-of-n.json
      preview.png                   ground-truth frames of the first clips, one row per clip

A record: {"format_version", "clip", "character", "motion", "split", "num_frames", "fps",
"size": [W, H], "path": "clips/<clip>", "options": {content options}, "files": {relative path: sha256}}.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Iterable

from rig2wave.errors import InputError

MANIFEST = "manifest.jsonl"


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def checksums(root: Path, rel_dirs: Iterable[str]) -> dict[str, str]:
    """sha256 of every file under root/<rel_dir> for each rel_dir, keyed by path relative to root."""
    out = {}
    for rel in rel_dirs:
        base = root / rel
        files = [base] if base.is_file() else sorted(p for p in base.rglob("*") if p.is_file())
        for p in files:
            out[str(p.relative_to(root))] = sha256_file(p)
    return out


def split_hash(character: str, salt: str = "rig2wave") -> float:
    """Stable number in [0, 1] of a character name: the split draws eval characters below eval_fraction."""
    return int(hashlib.sha256(f"{salt}:{character}".encode()).hexdigest()[:8], 16) / 0xFFFFFFFF


def split_for(character: str, eval_fraction: float, salt: str = "rig2wave") -> str:
    """Deterministic train/eval split of one character by its hash alone (every clip of a character in
    one split); ``assign_splits`` decides a whole dataset's split."""
    return "eval" if split_hash(character, salt) < eval_fraction else "train"


def assign_splits(characters: Iterable[str], eval_fraction: float,
                  eval_characters: Iterable[str] = ()) -> tuple[dict[str, str], str | None]:
    """Character -> "train" | "eval" for the full character list, and the note of a forced move (or None).

    eval_characters (if any) go to eval and the rest to train, exactly. Otherwise each character is
    split by its hash (``split_for``); with two or more characters, a split left empty although
    0 < eval_fraction < 1 gets one character deterministically: the smallest hash moves to an empty eval,
    the largest hash to an empty train. A pure function of the names, so independent shards agree."""
    names = sorted(set(characters))
    forced = set(eval_characters)
    if forced:
        return {n: "eval" if n in forced else "train" for n in names}, None
    split = {n: split_for(n, eval_fraction) for n in names}
    note = None
    if len(names) >= 2 and 0.0 < eval_fraction < 1.0:
        for empty, pick, other in (("eval", min, "train"), ("train", max, "eval")):
            if empty not in split.values():
                moved = pick(names, key=split_hash)
                split[moved] = empty
                note = (f"the hash split (eval_fraction {eval_fraction}) left '{empty}' empty; moved "
                        f"'{moved}' ({'smallest' if pick is min else 'largest'} split hash) from {other} to {empty}")
    return split, note


def clip_splits(characters: Iterable[str], clips: Iterable[str], eval_fraction: float,
                eval_characters: Iterable[str] = ()) -> tuple[dict[str, str], str | None]:
    """Clip -> split overrides for a dataset of ONE character (where a split by character must leave one
    split empty), and the note saying so; ``{}``, None otherwise. With 0 < eval_fraction < 1, no
    eval_characters and at least two clips, the clip with the smallest ``split_hash`` goes to eval and
    the others stay in the character's split (train), so training validates on a held-out motion. A pure
    function of the names, like ``assign_splits``."""
    names, clips = sorted(set(characters)), sorted(set(clips))
    if len(names) != 1 or tuple(eval_characters) or not 0.0 < eval_fraction < 1.0 or len(clips) < 2:
        return {}, None
    held = min(clips, key=split_hash)
    others = [c for c in clips if c != held]
    return ({held: "eval", **{c: "train" for c in others}},
            f"one character: its clips are split by motion ('{held}' held out for eval, {len(others)} train)")


def _inside(rel: str) -> bool:
    """A relative path that stays inside the dataset folder (no absolute path, no '..')."""
    p = Path(rel)
    return bool(rel) and not p.is_absolute() and ".." not in p.parts


def _bad_record(rec: dict[str, Any]) -> str | None:
    """Why a manifest record is malformed (wrong types, paths leaving the dataset), or None."""
    for key in ("clip", "character", "split", "path"):
        if not isinstance(rec[key], str) or not rec[key]:
            return f"'{key}' must be a non-empty string"
    n = rec["num_frames"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        return f"'num_frames' = {str(n)[:40]!r} must be a positive integer"
    files = rec["files"]
    if not isinstance(files, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in files.items()):
        return "'files' must map relative paths to sha256 strings"
    bad = [k for k in (rec["path"], *files) if not _inside(k)]
    if bad:
        return f"path {bad[0][:80]!r} leaves the dataset folder"
    return None


def read_manifest(dataset: Path) -> list[dict[str, Any]]:
    path = Path(dataset) / MANIFEST
    if not path.is_file():
        raise InputError(f"dataset '{dataset}' has no {MANIFEST}; build it with 'rig2wave dataset build'")
    records = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}:{n} is not valid JSON ({exc.msg}); rebuild the manifest "
                             f"with 'rig2wave dataset build --out {dataset}'") from None
        if not isinstance(rec, dict):
            raise InputError(f"{path}:{n} is not a JSON object; rebuild the manifest")
        for key in ("clip", "character", "split", "path", "files", "num_frames"):
            if key not in rec:
                raise InputError(f"{path}:{n} lacks the key '{key}'; rebuild the manifest")
        why = _bad_record(rec)
        if why:
            raise InputError(f"{path}:{n}: {why}; rebuild the manifest with 'rig2wave dataset merge {dataset}'")
        records.append(rec)
    if not records:
        raise InputError(f"{path} lists no clips; build the dataset first")
    return records


def verify_record(dataset: Path, rec: dict[str, Any], full: bool = False) -> None:
    """Check that a clip's files exist (and, with full=True, match their checksums)."""
    dataset = Path(dataset)
    for rel, digest in rec["files"].items():
        p = dataset / rel
        if not p.is_file():
            raise InputError(f"dataset clip '{rec['clip']}' is missing '{p}'; rebuild it with "
                             f"'rig2wave dataset build' (finished clips are skipped) or remove it from {MANIFEST}")
        if full and sha256_file(p) != digest:
            raise InputError(f"dataset file '{p}' does not match its checksum in {MANIFEST}; "
                             f"the clip is corrupt: delete clips/{rec['clip']} and rebuild")
