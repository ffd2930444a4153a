"""Build the domain-adaptation dataset (paper: Experiments, "Dataset Construction").

For every character (a drawing) and every motion: the character is built once (rig2wave.build),
then ``rig2wave.animate`` writes one animation folder per clip with the guidance sequences
(C, M, P, P_ref, I_ref, I_nc) and the stylised ground truth ``frames/`` (skinning + secondary
dynamics + drawing-style contours over the restored texture). Each character also gets a rest-pose
turntable clip (``turntable_frames`` frames, 60 in the paper: the root turns 360 degrees about +Y
with eased angles). The folder layout is rig2wave.training.manifest's.

Accepted ``drawings`` layouts (``discover_characters``):

1. **Character folders** ``DRAWINGS/<name>/`` holding the drawing as ``texture.png`` (AnimatedDrawings),
   ``drawing.png`` or ``image.png`` (also .jpg/.jpeg), and optionally ``mask.png`` (255 = character),
   ``char_cfg.yaml`` (joint annotations), ``hair_front.png``, ``hair_right.png``, ``sdi_front.png``,
   ``sdi_back.png``. ``DRAWINGS`` itself may be one such folder.
2. **Plain images** ``DRAWINGS/<name>.png|.jpg|.jpeg`` with optional siblings named
   ``<name>_mask.png``, ``<name>_char_cfg.yaml`` (or ``<name>.yaml``), ``<name>_hair_front.png``,
   ``<name>_hair_right.png``, ``<name>_sdi_front.png``, ``<name>_sdi_back.png``; files ending in one
   of these suffixes are companions, never drawings of their own.

Motions: a folder searched recursively for ``*.bvh`` (clip names are the relative paths, '/' -> '-',
without the suffix), or a comma list of built-in names and/or BVH paths.

Robustness and scale:

- resumable: a clip is finished when its ``clip.json`` (the manifest record, written last) exists
  and records the same content options; finished clips are skipped, a character whose folder loads is
  not rebuilt. The options that determine clip content (``content_options``: size, fps, max_frames,
  turntable_frames, dynamics, contours, build config, format version) are stored in ``dataset.json``
  by the first build; a later build into the same folder with other options is refused (InputError
  naming the options), so one dataset never mixes clip sizes or lengths. Adding drawings or motions
  with the same options resumes;
- split: decided from the full character list (``manifest.assign_splits``, so every shard computes
  the same one) and stored in ``dataset.json``; a later build with another --eval-fraction /
  --eval-characters re-splits: ``merge`` relabels every record's split from ``dataset.json``; a dataset of
  one character is split by clip instead (``manifest.clip_splits``: one motion held out for eval);
- failures are reported, not fatal: a character whose build fails (or a clip whose animation fails)
  is listed with its reason in ``summary.json`` and in the shard's ``parts/`` report;
- parallel: ``workers`` processes (spawned, one character per task);
- shardable: ``shard = (i, n)`` takes the characters whose stable hash is i mod n; every shard writes
  its own ``parts/shard-i-of-n.json``, and ``merge`` rebuilds ``manifest.jsonl`` and ``summary.json``
  from every finished clip's ``clip.json`` and every part, so shards may run independently on a
  cluster (each build ends with a merge; ``rig2wave dataset merge DIR`` merges again at the end).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rig2wave import FORMAT_VERSION
from rig2wave.config import check_range, to_dict, validate
from rig2wave.errors import ConfigError, InputError
from rig2wave.io.files import DATASET_MARKERS, check_out_dir, check_writable_dir, is_rig2wave_output, write_json
from rig2wave.runtime import Timings, info, progress, run_record
from rig2wave.training.manifest import MANIFEST, _bad_record, assign_splits, checksums, clip_splits

IMAGE_NAMES = ("texture", "drawing", "image")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
#: DrawingConfig field -> companion file stem (character folders) / suffix (plain images)
COMPANIONS = {"mask": "mask", "hair_front": "hair_front", "hair_right": "hair_right",
              "sdi_front": "sdi_front", "sdi_back": "sdi_back"}
JOINTS_NAME = "char_cfg.yaml"
TURNTABLE = "turntable"
CLIP_JSON = "clip.json"
DATASET_JSON = "dataset.json"
PARTS = "parts"


@dataclass
class DatasetConfig:
    """``rig2wave dataset build`` settings. size: "WxH" of every clip; fps: clip frame rate;
    max_frames: trim each motion clip to at most this many frames (None: whole motion);
    turntable_frames: frames of the rest-pose turntable (0: none); eval_fraction: share of
    characters held out (by a stable hash of the name); eval_characters: names forced into the eval
    split (the rest train), for small datasets where the hash split could leave one split empty;
    dynamics: secondary dynamics mode of animate ("auto" | "on" | "off"); workers: processes;
    shard: (i, n) or None; build_config: optional YAML with BuildConfig overrides."""

    drawings: str = ""
    motions: str = ""
    out: str = ""
    size: str = "512x512"
    fps: float = 8.0
    max_frames: int | None = None
    turntable_frames: int = 60
    eval_fraction: float = 0.2
    eval_characters: tuple[str, ...] = ()
    dynamics: str = "auto"
    contours: bool = True
    workers: int = 1
    shard: tuple[int, int] | None = None
    build_config: str | None = None

    def validate(self) -> None:
        check_range("dataset", "fps", self.fps, 1.0, 240.0)
        check_range("dataset", "eval_fraction", self.eval_fraction, 0.0, 1.0)
        check_range("dataset", "turntable_frames", self.turntable_frames, 0, 10_000)
        check_range("dataset", "workers", self.workers, 1, 256)
        if self.max_frames is not None:
            check_range("dataset", "max_frames", self.max_frames, 1, 10_000)
        if self.shard is not None:
            i, n = self.shard
            if not (n >= 1 and 0 <= i < n):
                raise ConfigError(f"dataset.shard = {i}/{n}; give i/n with 0 <= i < n, e.g. --shard 0/4")
        if self.dynamics not in ("auto", "on", "off"):
            raise ConfigError(f"dataset.dynamics = {self.dynamics!r}; use auto, on or off")
        from rig2wave.animate import AnimateConfig

        AnimateConfig(size=self.size).resolution()  # checks the "WxH" string


def parse_shard(text: str) -> tuple[int, int]:
    """ "i/n" -> (i, n)."""
    try:
        i, n = (int(s) for s in str(text).split("/"))
    except ValueError:
        raise ConfigError(f"--shard {text!r}; write it as i/n, e.g. 0/4 (shard 0 of 4)") from None
    return i, n


# ------------------------------------------------------------------------------------------ discovery
def _find(folder: Path, stem: str, suffixes=IMAGE_SUFFIXES) -> Path | None:
    for s in suffixes:
        p = folder / f"{stem}{s}"
        if p.is_file():
            return p
    return None


def _folder_character(folder: Path) -> dict[str, str] | None:
    image = next((p for p in (_find(folder, n) for n in IMAGE_NAMES) if p is not None), None)
    if image is None:
        return None
    files = {"image": str(image)}
    for key, stem in COMPANIONS.items():
        p = _find(folder, stem, (".png",))
        if p is not None:
            files[key] = str(p)
    if (folder / JOINTS_NAME).is_file():
        files["joints"] = str(folder / JOINTS_NAME)
    return files


def discover_characters(drawings: str | Path) -> dict[str, dict[str, str]]:
    """Character name -> DrawingConfig file fields (image, mask, joints, hair_*, sdi_*), sorted by
    name. Raises InputError when nothing usable is found (naming the accepted layouts)."""
    root = Path(drawings)
    if not root.is_dir():
        raise InputError(f"--drawings '{root}' is not a folder; give a folder of character folders or drawings")
    own = _folder_character(root)
    if own is not None:
        return {root.name: own}
    found: dict[str, dict[str, str]] = {}
    for sub in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        files = _folder_character(sub)
        if files is not None:
            found[sub.name] = files
    companion_suffixes = tuple(f"_{s}" for s in COMPANIONS.values())
    for img in sorted(p for p in root.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES):
        stem = img.stem
        if stem.endswith(companion_suffixes):
            continue
        files = {"image": str(img)}
        for key, suffix in COMPANIONS.items():
            p = root / f"{stem}_{suffix}.png"
            if p.is_file():
                files[key] = str(p)
        for joints in (root / f"{stem}_{JOINTS_NAME}", root / f"{stem}.yaml"):
            if joints.is_file():
                files["joints"] = str(joints)
                break
        if stem in found:
            raise InputError(f"character name '{stem}' is both a folder and an image in '{root}'; rename one")
        found[stem] = files
    if not found:
        raise InputError(f"no drawings found in '{root}': expected character folders holding texture.png / "
                         f"drawing.png / image.png (with optional mask.png, char_cfg.yaml, hair_*.png, sdi_*.png), "
                         f"or drawing images (.png/.jpg) with optional <name>_mask.png siblings")
    for name in found:
        if "__" in name:
            raise InputError(f"character name '{name}' contains '__', which separates character and motion in "
                             f"clip names; rename it")
    return dict(sorted(found.items()))


def discover_motions(motions: str) -> dict[str, str]:
    """Motion name -> built-in name or BVH path, from a folder (recursive *.bvh) or a comma list."""
    from rig2wave.motion import list_motions

    spec = str(motions).strip()
    p = Path(spec)
    if spec and p.is_dir():
        files = sorted(q for q in p.rglob("*") if q.is_file() and q.suffix.lower() == ".bvh")
        if not files:
            raise InputError(f"--motions folder '{p}' holds no .bvh files")
        out = {str(q.relative_to(p).with_suffix("")).replace("/", "-").replace("\\", "-"): str(q) for q in files}
    else:
        builtin = {n for n, _ in list_motions()}
        out = {}
        for item in (s.strip() for s in spec.split(",")):
            if not item:
                continue
            if item in builtin:
                out[item] = item
            elif Path(item).suffix.lower() == ".bvh":
                if not Path(item).is_file():
                    raise InputError(f"--motions: BVH file '{item}' does not exist")
                out[Path(item).stem] = item
            else:
                raise InputError(f"--motions: '{item}' is neither a folder, a .bvh file nor a built-in motion "
                                 f"({', '.join(sorted(builtin))})")
        if not out:
            raise InputError("--motions is empty; give a folder of BVH files or a comma list such as walk,wave")
    bad = [n for n in out if "__" in n or n == TURNTABLE]
    if bad:
        raise InputError(f"motion name(s) {bad} are reserved or contain '__'; rename the files")
    return out


def shard_of(name: str, n: int) -> int:
    """Stable shard index of a character (adding characters does not move the others)."""
    return int(hashlib.sha256(name.encode()).hexdigest()[:8], 16) % n


# ------------------------------------------------------------------------------------------ turntable
def eased_angles(num_frames: int) -> np.ndarray:
    """(F,) float64 radians from 0 to 2 pi with smoothstep easing (slow start and end)."""
    if num_frames == 1:
        return np.zeros(1)
    u = np.linspace(0.0, 1.0, num_frames)
    return 2 * math.pi * (3 * u**2 - 2 * u**3)


def turntable_motion(skeleton, num_frames: int, fps: float):
    """A domain.Motion holding the rest pose while the root turns 360 degrees about +Y (eased)."""
    from rig2wave.domain import rest_motion

    m = rest_motion(skeleton, num_frames, fps)
    th = eased_angles(num_frames)
    c, s = np.cos(th), np.sin(th)
    R = np.zeros((num_frames, 3, 3), np.float32)
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
    m.rotations[:, 0] = R
    m.meta = {"source": TURNTABLE, "angles_rad": [round(float(a), 6) for a in th]}
    return m


# ------------------------------------------------------------------------------------------ options + split
def content_options(cfg: DatasetConfig) -> dict[str, Any]:
    """The settings that determine the content of a clip (plain JSON): a dataset holds clips of one
    such set only. The build config counts by its content (not its path)."""
    from rig2wave.animate import AnimateConfig

    W, H = AnimateConfig(size=cfg.size).resolution()
    build = None
    if cfg.build_config:
        from rig2wave.config import read_yaml_mapping

        build = json.loads(json.dumps(read_yaml_mapping(cfg.build_config, "build config")))
    return {"format_version": FORMAT_VERSION, "size": f"{W}x{H}", "fps": float(cfg.fps),
            "max_frames": cfg.max_frames, "turntable_frames": cfg.turntable_frames, "dynamics": cfg.dynamics,
            "contours": cfg.contours, "build_config": build}


def _differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    return [f"{k} {old.get(k)!r} -> {new.get(k)!r}" for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]


def check_dataset_options(root: Path, options: dict[str, Any]) -> None:
    """Refuse a build into ``root`` whose dataset.json records other content options (InputError
    naming each differing option and the fix)."""
    path = root / DATASET_JSON
    if not path.is_file():
        return
    try:
        stored = json.loads(path.read_text())["options"]
    except (json.JSONDecodeError, KeyError, TypeError):
        raise InputError(f"'{path}' is corrupt; restore it or build into a new --out folder") from None
    diff = _differences(stored, options)
    if diff:
        raise InputError(f"dataset '{root}' was built with other options ({path}): {'; '.join(diff)} "
                         f"(stored -> this run). A dataset holds clips of one set of options: rerun with the "
                         f"stored options (adding drawings or motions resumes), or give a new --out folder")


# ------------------------------------------------------------------------------------------ per character
def _build_config(files: dict[str, str], cfg: DatasetConfig):
    from rig2wave.build import BuildConfig
    from rig2wave.config import from_dict

    data: dict[str, Any] = {}
    if cfg.build_config:
        from rig2wave.config import read_yaml_mapping

        data = read_yaml_mapping(cfg.build_config, "build config")
    data = json.loads(json.dumps(data))
    data.setdefault("drawing", {}).update(files)
    return from_dict(BuildConfig, data, where=cfg.build_config or "build")


def _animate_config(cfg: DatasetConfig):
    from rig2wave.animate import AnimateConfig

    base = AnimateConfig()
    motion = dataclasses.replace(base.motion, fps=cfg.fps, end=cfg.max_frames)
    dynamics = dataclasses.replace(base.dynamics, mode=cfg.dynamics)
    style = dataclasses.replace(base.style, enabled=cfg.contours)
    return validate(dataclasses.replace(base, size=cfg.size, fps=cfg.fps, motion=motion, dynamics=dynamics,
                                        style=style, formats=("png",), glb=False))


def clip_record(root: Path, clip: str, character: str, motion: str, split: str,
                options: dict[str, Any] | None = None) -> dict[str, Any]:
    """The manifest record of a finished clip folder (checksums of frames/ and guidance/; the
    content options it was made with under "options")."""
    clip_dir = root / "clips" / clip
    meta = json.loads((clip_dir / "guidance" / "meta.json").read_text())
    n = len(list((clip_dir / "frames").glob("*.png")))
    return {"format_version": FORMAT_VERSION, "clip": clip, "character": character, "motion": motion,
            "split": split, "num_frames": n, "fps": meta["fps"], "size": meta["size"],
            "path": f"clips/{clip}", "options": options,
            "files": checksums(root, [f"clips/{clip}/frames", f"clips/{clip}/guidance"])}


def _link_character(clip_dir: Path, name: str) -> None:
    """Replace the clip's copy of the character folder by a relative symlink to characters/<name>
    (one copy per character instead of one per clip); the copy stays where links are unsupported."""
    import os
    import shutil

    copy = clip_dir / "character"
    link = clip_dir / ".character.link"
    try:
        os.symlink(Path("..") / ".." / "characters" / name, link, target_is_directory=True)
    except OSError:
        return
    shutil.rmtree(copy)
    os.replace(link, copy)


def _load_or_build(name: str, files: dict[str, str], root: Path, cfg: DatasetConfig, report: dict):
    from rig2wave.build import build_character, load_character, save_character

    char_dir = root / "characters" / name
    if (char_dir / "character.json").is_file():
        try:
            report["build"] = "skipped (already built)"
            return load_character(char_dir), char_dir
        except InputError:
            pass  # corrupt: rebuild below
    timings = Timings()
    character = build_character(_build_config(files, cfg), timings)
    save_character(character, char_dir)
    report["build"] = "built"
    report["build_s"] = round(timings.total(), 3)
    return character, char_dir


def _finished(clip_json: Path, options: dict[str, Any]) -> str | None:
    """None when the clip is finished with these options, else why it is (re)built."""
    if not clip_json.is_file():
        return "built"
    try:
        stored = json.loads(clip_json.read_text()).get("options")
    except json.JSONDecodeError:
        return "rebuilt (corrupt clip.json)"
    if stored != options:
        diff = _differences(stored, options) if isinstance(stored, dict) else ["none recorded"]
        return f"rebuilt (clip.json records other options: {'; '.join(diff)})"
    return None


def process_character(name: str, files: dict[str, str], motions: dict[str, str], cfg: DatasetConfig,
                      split: str, clip_split: dict[str, str] | None = None) -> dict:
    """Build one character (in ``split``, "train" | "eval"; ``clip_split`` overrides it per clip) and all its
    clips; never raises for a bad
    drawing or motion: the report holds "status" ("ok" | "partial" | "failed") and a reason per
    failure. A clip whose clip.json records other content options is rebuilt, never reused."""
    from rig2wave.animate import animate

    root = Path(cfg.out)
    options = content_options(cfg)
    report: dict[str, Any] = {"character": name, "split": split, "files": files, "clips": {}}
    try:
        character, char_dir = _load_or_build(name, files, root, cfg, report)
    except Exception as exc:  # noqa: BLE001 - any failure of a user's drawing is reported, not fatal
        report.update(status="failed", build="failed", reason=f"{type(exc).__name__}: {exc}",
                      tracebacks={"build": traceback.format_exc(limit=6)})
        return report
    acfg = _animate_config(cfg)
    jobs = dict(motions)
    if cfg.turntable_frames > 0:
        jobs = {TURNTABLE: None, **jobs}
    failures = 0
    for motion, source in jobs.items():
        clip = f"{name}__{motion}"
        clip_dir = root / "clips" / clip
        why = _finished(clip_dir / CLIP_JSON, options)
        if why is None:
            report["clips"][clip] = "skipped (finished)"
            continue
        try:
            src = turntable_motion(character.skeleton, cfg.turntable_frames, cfg.fps) if source is None else source
            animate(character, src, acfg, clip_dir, character_dir=char_dir)
            _link_character(clip_dir, name)
            rec = clip_record(root, clip, name, motion, (clip_split or {}).get(clip, split), options)
            write_json(clip_dir / CLIP_JSON, rec)  # written last: marks the clip finished
            report["clips"][clip] = why
        except Exception as exc:  # noqa: BLE001 - a bad motion is reported, the others go on
            failures += 1
            report["clips"][clip] = f"failed: {type(exc).__name__}: {exc}"
            report.setdefault("tracebacks", {})[clip] = traceback.format_exc(limit=4)
    report["status"] = "ok" if failures == 0 else ("failed" if failures == len(jobs) else "partial")
    return report


def _worker(args) -> dict:
    name, files, motions, cfg_dict, split, clip_split = args
    from rig2wave import runtime
    from rig2wave.config import from_dict

    runtime.QUIET = True
    return process_character(name, files, motions, from_dict(DatasetConfig, cfg_dict, "dataset"), split, clip_split)


# ------------------------------------------------------------------------------------------ build + merge
def build_dataset(cfg: DatasetConfig) -> dict[str, Any]:
    """Build (or resume) this shard of the dataset, then merge; returns the merged summary."""
    validate(cfg)
    inputs = [cfg.drawings, cfg.build_config, *(m for m in str(cfg.motions).split(",") if m and Path(m).exists())]
    check_out_dir(cfg.out, inputs, markers=DATASET_MARKERS)  # a dataset is resumed; other folders are refused
    root = check_writable_dir(cfg.out)
    chars = discover_characters(cfg.drawings)
    motions = discover_motions(cfg.motions)
    unknown = [c for c in cfg.eval_characters if c not in chars]
    if unknown:
        raise ConfigError(f"--eval-characters {unknown} are not among the drawings ({', '.join(chars)})")
    options = content_options(cfg)
    check_dataset_options(root, options)
    split, split_note = assign_splits(chars, cfg.eval_fraction, cfg.eval_characters)
    jobs = ([TURNTABLE] if cfg.turntable_frames > 0 else []) + list(motions)
    by_clip, clip_note = clip_splits(chars, [f"{c}__{m}" for c in chars for m in jobs], cfg.eval_fraction,
                                     cfg.eval_characters)
    split_note = clip_note or split_note
    write_json(root / DATASET_JSON, {
        "format_version": FORMAT_VERSION, "options": options,
        "split": {"eval_fraction": cfg.eval_fraction, "eval_characters": list(cfg.eval_characters),
                  "note": split_note, "characters": split, "clips": by_clip}})
    if split_note:
        info(f"dataset: {split_note}")
    i, n = cfg.shard or (0, 1)
    mine = {k: v for k, v in chars.items() if shard_of(k, n) == i}
    info(f"dataset: {len(mine)} of {len(chars)} character(s) in shard {i}/{n}, {len(motions)} motion(s)"
         f"{' + turntable' if cfg.turntable_frames else ''}, {cfg.workers} worker(s)")
    timings = Timings()
    cfg_dict = to_dict(cfg)
    tasks = [(k, v, motions, cfg_dict, split[k], by_clip) for k, v in mine.items()]
    with timings("build"):
        if cfg.workers > 1 and len(tasks) > 1:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(min(cfg.workers, len(tasks))) as pool:
                reports = list(progress(pool.imap(_worker, tasks), "characters", total=len(tasks)))
        else:
            reports = [process_character(k, v, motions, cfg, s, c)
                       for k, v, _, _, s, c in progress(tasks, "characters", total=len(tasks))]
    part = {"format_version": FORMAT_VERSION, "shard": [i, n], "config": cfg_dict,
            "timings_s": timings.seconds, "characters": {r["character"]: r for r in reports}}
    write_json(root / PARTS / f"shard-{i}-of-{n}.json", part)
    write_json(root / PARTS / f"run-{i}-of-{n}.json", run_record("dataset build", cfg_dict, timings,
                                                               characters=len(mine), motions=list(motions)))
    return merge_dataset(root)


def _read_json(path: Path, fix: str) -> Any:
    """The parsed JSON file ``path``; a corrupt or unreadable one is an InputError saying ``fix``."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"'{path}' is corrupt ({type(exc).__name__}: {str(exc)[:120]}); {fix}") from None


def merge_dataset(root: str | Path) -> dict[str, Any]:
    """Rebuild manifest.jsonl from every finished clip's clip.json and summary.json from every
    shard's part (the newest report per character wins); returns the summary. Each record's split
    is the one dataset.json holds for its character (so a re-split relabels finished clips)."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"dataset folder '{root}' does not exist")
    if not is_rig2wave_output(root, DATASET_MARKERS):  # never rewrite summary.json/manifest.jsonl of any folder
        raise InputError(f"'{root}' is not a dataset folder (no valid {DATASET_JSON}); give the --out of "
                         "'rig2wave dataset build'")
    records = []
    for cj in sorted((root / "clips").glob(f"*/{CLIP_JSON}")):
        rec = _read_json(cj, "delete its clip folder and build again")
        if not isinstance(rec, dict) or not {"clip", "character", "split", "path", "files", "num_frames"} <= set(rec) \
                or _bad_record(rec):
            raise InputError(f"'{cj}' is not a clip record; delete its clip folder and build again")
        records.append(rec)
    split_info = _read_json(root / DATASET_JSON, "build the dataset again").get("split", {})
    if not isinstance(split_info, dict) or not isinstance(split_info.get("characters", {}), dict):
        raise InputError(f"'{root / DATASET_JSON}' has a malformed 'split'; build the dataset again")
    for r in records:
        r["split"] = split_info.get("clips", {}).get(r["clip"]) or split_info.get("characters", {}).get(
            r["character"], r["split"])
    characters: dict[str, dict] = {}
    parts = sorted((root / PARTS).glob("shard-*.json"), key=lambda p: p.stat().st_mtime)
    for p in parts:
        part = _read_json(p, "delete it and build that shard again")
        reps = part.get("characters") if isinstance(part, dict) else None
        if not isinstance(reps, dict) or not all(isinstance(r, dict) and isinstance(r.get("clips", {}), dict)
                                                 and all(isinstance(v, str) for v in r.get("clips", {}).values())
                                                 for r in reps.values()):
            raise InputError(f"'{p}' is not a shard report; delete it and build that shard again")
        for name, rep in reps.items():
            characters[name] = {k: v for k, v in rep.items() if k != "tracebacks"}
            characters[name].setdefault("clips", {})
    for name, rep in characters.items():
        rep["split"] = split_info.get("characters", {}).get(name, rep.get("split"))
    finished = {r["clip"] for r in records}
    for rep in characters.values():  # a clip finished by a later run of another shard counts as finished
        for clip, status in list(rep["clips"].items()):
            if clip in finished and not status.startswith(("built", "rebuilt", "skipped")):
                rep["clips"][clip] = "built (later run)"
    splits = {s: sorted({r["character"] for r in records if r["split"] == s}) for s in ("train", "eval")}
    summary = {
        "format_version": FORMAT_VERSION,
        "clips": len(records),
        "clips_by_split": {s: sum(r["split"] == s for r in records) for s in ("train", "eval")},
        "characters_by_split": splits,
        "split": {k: split_info[k] for k in ("eval_fraction", "eval_characters", "note") if k in split_info},
        "failed_characters": {n: r.get("reason", "") for n, r in characters.items() if r.get("status") == "failed"
                              and r.get("build") == "failed"},
        "failed_clips": {c: s for r in characters.values() for c, s in r["clips"].items() if s.startswith("failed")},
        "shards": [p.name for p in parts],
        "characters": characters,
    }
    from rig2wave.io.files import write_text

    # written only now: a refused merge (a corrupt part or record above) leaves every file as it was
    write_text(root / MANIFEST, "".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
    write_json(root / "summary.json", summary)
    if records:
        write_preview(root, records)
    return summary


def write_preview(root: Path, records: list[dict[str, Any]], max_clips: int = 12, columns: int = 6,
                  height: int = 96) -> Path:
    """preview.png: one row per clip (at most ``max_clips``), ``columns`` ground-truth frames evenly
    spread over the clip, each scaled to ``height`` pixels high."""
    import cv2

    from rig2wave.io.files import read_image, write_image

    rows = []
    for rec in records[:max_clips]:
        frames = sorted((root / rec["path"] / "frames").glob("*.png"))
        picks = [frames[int(i)] for i in np.linspace(0, len(frames) - 1, min(columns, len(frames)))]
        tiles = []
        for p in picks:
            img = read_image(p)[..., :3]
            w = max(1, round(img.shape[1] * height / img.shape[0]))
            tiles.append(cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA))
        row = np.concatenate(tiles, axis=1)
        cv2.putText(row, rec["clip"], (2, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (0, 0, 0), 1, cv2.LINE_AA)
        rows.append(row)
    width = max(r.shape[1] for r in rows)
    sheet = np.concatenate([np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255)
                            for r in rows], axis=0)
    return write_image(root / "preview.png", sheet)
