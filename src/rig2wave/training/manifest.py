"""The dataset manifest: JSON lines, one record per clip, with checksums.

Layout of a dataset folder (written by ``rig2wave dataset build``)::

    DATASET/
      characters/<character>/       build output (character.glb, character.json, ...)
      clips/<character>__<motion>/  an animation folder (docs/conventions.md) whose frames/ is the
                                    stylised ground truth; clip.json (its manifest record) marks it
                                    finished; character/ links to characters/<character>;
                                    <character>__turntable is the rest-pose turntable
      manifest.jsonl                one record per finished clip (all shards merged)
      summary.json                  characters/clips built, skipped and failed, with reasons
      parts/shard-i-of-n.json       each shard's own report (merged into summary.json); run-i-of-n.json
      preview.png                   ground-truth frames of the first clips, one row per clip

A record: {"format_version", "clip", "character", "motion", "split", "num_frames", "fps",
"size": [W, H], "path": "clips/<clip>", "files": {relative path: sha256}}.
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


def split_for(character: str, eval_fraction: float, salt: str = "rig2wave") -> str:
    """Deterministic train/eval split by character (every clip of a character in one split)."""
    h = int(hashlib.sha256(f"{salt}:{character}".encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
    return "eval" if h < eval_fraction else "train"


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
        for key in ("clip", "character", "split", "path", "files", "num_frames"):
            if key not in rec:
                raise InputError(f"{path}:{n} lacks the key '{key}'; rebuild the manifest")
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
