"""Property-based fuzzing of the readers and the CLI option parsers (issue 9, "What must hold").

Every generated input ends in success or in a Rig2WaveError whose message is one line; through the CLI,
in exit 0 or in exit 2 with exactly one 'rig2wave: error:' line on stderr; and no file outside --out
changes (the inputs' folder is hashed before and after). The budget is fixed and small: derandomized
(the same examples on every run), few examples per property, a generous per-example deadline, no
example database (nothing is written into the checkout).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import os
import tempfile
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rig2wave.cli import main  # noqa: E402
from rig2wave.errors import Rig2WaveError  # noqa: E402

#: no shrinking phase: a failure is reported as generated (shrinking can take minutes), the budget stays fixed
#: RIG2WAVE_FUZZ_EXAMPLES=500 fuzzes deeper (and RIG2WAVE_FUZZ_RANDOM=1 with fresh examples) by hand
FUZZ = settings(derandomize=not os.environ.get("RIG2WAVE_FUZZ_RANDOM"), database=None, deadline=timedelta(seconds=10),
                max_examples=int(os.environ.get("RIG2WAVE_FUZZ_EXAMPLES", "30")),
                phases=[Phase.explicit, Phase.generate],
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def _tree_hash(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        h.update(str(p.relative_to(root)).encode())
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def _one_line(exc: Exception) -> None:
    assert isinstance(exc, Rig2WaveError), f"{type(exc).__name__}: {exc}"
    msg = str(exc)
    assert msg and "\n" not in msg and len(msg) < 5000, msg[:300]


def _reader_outcome(fn, *args, **kwargs):
    """fn's result, or None after checking that it failed with a one-line Rig2WaveError."""
    try:
        return fn(*args, **kwargs)
    except Rig2WaveError as exc:
        _one_line(exc)
        return None


def _cli(argv: list[str], inputs: Path) -> int:
    """Run the CLI in-process; exit 0, or 2 with one 'rig2wave: error:' line; ``inputs`` unchanged."""
    before = _tree_hash(inputs)
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main(argv)
    assert rc in (0, 2), (argv, rc, err.getvalue()[-500:])
    if rc == 2:
        lines = err.getvalue().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rig2wave: error: ") and len(lines[0]) < 1200, (argv, lines)
    assert _tree_hash(inputs) == before, f"{argv} changed a file outside --out"
    return rc


# ------------------------------------------------------------------------------------------ BVH
CHANNELS = ["Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"]
numbers = st.one_of(st.floats(-1e3, 1e3, allow_nan=False), st.sampled_from([float("nan"), float("inf"), 1e300, 0.0]))
tokens = st.one_of(st.sampled_from(["{", "}", "JOINT", "End", "Site", "ROOT", "OFFSET", "CHANNELS", "MOTION",
                                    "Frames:", "Frame", "Time:", "7", "-1", "x", "\ufeff", "\x00"]),
                   st.text(max_size=6))


@st.composite
def bvh_texts(draw) -> str:
    """A BVH: a random joint tree with random channels and frames, then a few token-level mutations."""
    n_joints = draw(st.integers(1, 6))
    parents = [-1] + [draw(st.integers(0, j - 1)) for j in range(1, n_joints)]
    chans = [draw(st.lists(st.sampled_from(CHANNELS), max_size=6, unique=True)) for _ in range(n_joints)]
    children = {j: [c for c in range(n_joints) if parents[c] == j] for j in range(n_joints)}
    lines: list[str] = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:  # the test's own writer may recurse: depth <= 6
        ind = " " * depth
        lines.append(f"{ind}{'ROOT' if j == 0 else 'JOINT'} j{j}")
        lines.append(f"{ind}{{")
        off = draw(st.lists(numbers, min_size=3, max_size=3))
        lines.append(f"{ind} OFFSET {' '.join(repr(v) for v in off)}")
        lines.append(f"{ind} CHANNELS {len(chans[j])} {' '.join(chans[j])}")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j] and draw(st.booleans()):
            lines.extend([f"{ind} End Site", f"{ind} {{", f"{ind}  OFFSET 0 1 0", f"{ind} }}"])
        lines.append(f"{ind}}}")

    emit(0, 0)
    n_ch = sum(len(c) for c in chans)
    frames = draw(st.integers(0, 4))
    declared = draw(st.one_of(st.just(frames), st.integers(-1, 6)))
    lines += ["MOTION", f"Frames: {declared}", f"Frame Time: {draw(st.sampled_from(['0.0333333', '0', '1e9', 'x']))}"]
    for _ in range(frames):
        lines.append(" ".join(repr(v) for v in draw(st.lists(numbers, min_size=n_ch, max_size=n_ch))))
    for _ in range(draw(st.integers(0, 3))):  # mutations: replace, insert or delete a token
        k = draw(st.integers(0, len(lines) - 1))
        words = lines[k].split() or [""]
        i = draw(st.integers(0, len(words) - 1))
        op = draw(st.sampled_from(["replace", "insert", "delete", "drop_line"]))
        if op == "replace":
            words[i] = draw(tokens)
        elif op == "insert":
            words.insert(i, draw(tokens))
        elif op == "delete":
            del words[i]
        lines[k] = "" if op == "drop_line" else " ".join(words)
    return "\n".join(lines) + "\n"


@FUZZ
@given(text=bvh_texts(), keep=st.one_of(st.none(), st.integers(-2, 5)))
def test_fuzz_bvh_reader(text, keep):
    from rig2wave.motion.bvh import parse_bvh

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.bvh"
        p.write_text(text, encoding="utf-8", errors="surrogatepass")
        data = _reader_outcome(parse_bvh, p, None if keep is None else (lambda n, t: keep))
        if data is not None:
            J = len(data.names)
            assert data.parents.shape == (J,) and data.offsets.shape == (J, 3) and data.num_frames >= 1
            assert data.frames.shape[1] == sum(len(c) for c in data.channels)
            assert np.isfinite(data.frames).all() and np.isfinite(data.offsets).all()
            R, T = data.local_transforms()
            assert R.shape == (data.num_frames, J, 3, 3) and np.isfinite(T).all()


# ------------------------------------------------------------------------------------------ char_cfg
AD = ["root", "hip", "torso", "neck", "right_shoulder", "right_elbow", "right_hand", "left_shoulder", "left_elbow",
      "left_hand", "right_hip", "right_knee", "right_foot", "left_hip", "left_knee", "left_foot"]
AD_PARENT = {"root": None, "hip": "root", "torso": "hip", "neck": "torso", "right_shoulder": "torso",
             "right_elbow": "right_shoulder", "right_hand": "right_elbow", "left_shoulder": "torso",
             "left_elbow": "left_shoulder", "left_hand": "left_elbow", "right_hip": "root", "right_knee": "right_hip",
             "right_foot": "right_knee", "left_hip": "root", "left_knee": "left_hip", "left_foot": "left_knee"}
junk = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True), st.text(max_size=8),
                 st.lists(st.integers(-5, 70), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))


@st.composite
def char_cfgs(draw):
    """An AnimatedDrawings char_cfg for a 64x64 drawing, with some joints, keys and values broken."""
    skeleton = []
    for name in draw(st.lists(st.sampled_from(AD), min_size=1, max_size=16, unique=True)):
        e = {"name": name, "parent": AD_PARENT[name],
             "loc": [draw(st.integers(8, 56)), draw(st.integers(4, 60))]}
        if draw(st.integers(0, 5)) == 0:
            e[draw(st.sampled_from(["name", "parent", "loc"]))] = draw(junk)
        if draw(st.integers(0, 9)) == 0:
            del e[draw(st.sampled_from(["name", "parent", "loc"]))]
        skeleton.append(e)
    data = {"width": 64, "height": 64, "skeleton": skeleton}
    if draw(st.integers(0, 4)) == 0:
        data[draw(st.sampled_from(["width", "height", "skeleton"]))] = draw(junk)
    return data


@FUZZ
@given(data=char_cfgs(), raw=st.one_of(st.none(), st.text(max_size=40)))
def test_fuzz_char_cfg_reader(data, raw):
    from rig2wave.drawing.char_cfg import read_char_cfg_joints

    mask = np.zeros((64, 64), bool)
    mask[2:62, 6:58] = True
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "char_cfg.yaml"
        p.write_text(yaml.safe_dump(data) if raw is None else raw + yaml.safe_dump(data))
        out = _reader_outcome(read_char_cfg_joints, p, (64, 64), mask=mask)
        if out is not None:
            assert all(np.isfinite(v).all() and v.shape == (2,) for v in out.joints.values())


# ------------------------------------------------------------------------------------------ config YAML
yaml_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**9, 10**9), st.floats(), st.text(max_size=10)),
    lambda kids: st.one_of(st.lists(kids, max_size=3), st.dictionaries(st.text(max_size=6), kids, max_size=3)),
    max_leaves=8)
animate_keys = st.sampled_from(["size", "fps", "skinning", "formats", "transparent", "camera", "motion", "style",
                                "dynamics", "guidance", "glb", "write_guidance", "unknown_key"])
sub_keys = st.sampled_from(["projection", "orbit_deg", "scale", "fov_deg", "start", "end", "up_axis", "unit", "mode",
                            "preset", "enabled", "max_frames", "fps", "mapping"])
configs = st.dictionaries(animate_keys, st.one_of(yaml_values, st.dictionaries(sub_keys, yaml_values, max_size=3)),
                          max_size=4)
yaml_junk = st.sampled_from(["a: &x 1\nb: *x\n", "[", "a: [1, 2\n", "!!python/object/apply:os.system ['true']\n",
                             "\t- x", "a: !!binary AAAA\n", "? [a]\n: 1\n", "%YAML 9.9\n---\n"])


@FUZZ
@given(data=configs, junk_text=st.one_of(st.none(), yaml_junk), cls_name=st.sampled_from(["animate", "build",
                                                                                          "refine", "train"]))
def test_fuzz_config_yaml(data, junk_text, cls_name):
    from rig2wave.config import load_yaml

    if cls_name == "animate":
        from rig2wave.animate import AnimateConfig as cls
    elif cls_name == "build":
        from rig2wave.build import BuildConfig as cls
    elif cls_name == "refine":
        from rig2wave.diffusion.pipeline import RefineConfig as cls
    else:
        from rig2wave.training.train import TrainConfig as cls
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "c.yaml"
        try:
            text = yaml.safe_dump(data, allow_unicode=True)
        except yaml.YAMLError:
            text = "{}"
        p.write_text(junk_text or text, encoding="utf-8", errors="surrogatepass")
        cfg = _reader_outcome(load_yaml, cls, p)
        if cfg is not None and cls_name == "animate":
            _reader_outcome(cfg.resolution)


# ------------------------------------------------------------------------------------------ manifests
records = st.one_of(
    st.fixed_dictionaries({"clip": st.text(max_size=5), "character": st.text(max_size=5),
                           "split": st.sampled_from(["train", "eval", "x"]), "path": st.text(max_size=5),
                           "files": st.one_of(st.dictionaries(st.text(max_size=4), st.text(max_size=4), max_size=2),
                                              yaml_values),
                           "num_frames": st.one_of(st.integers(-2, 9), yaml_values)}),
    yaml_values)


@FUZZ
@given(lines=st.lists(st.one_of(records.map(json.dumps), st.text(max_size=12)), max_size=4),
       dataset_json=st.one_of(st.none(), yaml_values, st.just({"format_version": 1, "options": {}, "split": {}})),
       shard=st.one_of(st.none(), yaml_values, st.text(max_size=12)),
       clip=st.one_of(st.none(), records))
def test_fuzz_manifest_and_merge(lines, dataset_json, shard, clip):
    from rig2wave.training.dataset_build import merge_dataset
    from rig2wave.training.manifest import read_manifest, verify_record

    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "ds"
        root.mkdir()
        (root / "manifest.jsonl").write_text("\n".join(lines))
        if dataset_json is not None:
            (root / "dataset.json").write_text(json.dumps(dataset_json))
        if shard is not None:
            (root / "parts").mkdir()
            (root / "parts" / "shard-0-of-1.json").write_text(shard if isinstance(shard, str) else json.dumps(shard))
        if clip is not None:
            (root / "clips" / "a__b").mkdir(parents=True)
            (root / "clips" / "a__b" / "clip.json").write_text(json.dumps(clip))
        recs = _reader_outcome(read_manifest, root)
        for r in recs or []:
            _reader_outcome(verify_record, root, r)
        before = _tree_hash(Path(d))
        summary = _reader_outcome(merge_dataset, root)
        if summary is None:
            assert _tree_hash(Path(d)) == before  # a refused merge writes nothing
        else:
            assert {"clips", "characters", "failed_clips"} <= set(summary)


# ------------------------------------------------------------------------------------------ CLI options
opt_values = st.one_of(st.sampled_from(["0", "-1", "1e308", "nan", "inf", "-inf", "", ",", "x", "0x0", "64x64",
                                        "99999x1", "16x16", "1/0", "0/1", "2/1", "cuda", "cuda:99", "cpu", "mps",
                                        "cuda:300", "cuda:x", "4096x4096"]),
                       st.text(max_size=6), st.integers(-10**6, 10**6).map(str), st.floats().map(str))
ANIMATE_OPTS = ["--size", "--fps", "--start", "--end", "--skinning", "--format", "--projection", "--orbit",
                "--dynamics", "--dynamics-preset", "--up-axis", "--unit", "--heading", "--pose-channel-order", "--seed"]


@st.composite
def option_lists(draw, names):
    argv = []
    for name in draw(st.lists(st.sampled_from(names), max_size=4, unique=True)):
        argv += [name, draw(opt_values)]
    return argv


@FUZZ
@given(opts=option_lists(ANIMATE_OPTS))
def test_fuzz_animate_options(opts):
    with tempfile.TemporaryDirectory() as d:
        inputs = Path(d) / "in"
        inputs.mkdir()
        (inputs / "keep.txt").write_text("the user's file")
        # the drawing does not exist: valid options end in that one-line error, before any work
        _cli(["animate", str(inputs / "none.png"), "--motion", "wave", *opts, "--quiet", "--out",
              str(Path(d) / "out")], inputs)
        assert not (Path(d) / "out").exists()


@FUZZ
@given(opts=option_lists(["--up-axis", "--unit", "--heading"]), preview=st.booleans())
def test_fuzz_motions_options(opts, preview):
    with tempfile.TemporaryDirectory() as d:
        inputs = Path(d) / "in"
        inputs.mkdir()
        bvh = inputs / "m.bvh"
        bvh.write_text(_wave_bvh())
        out = ["--preview", str(Path(d) / "pv")] if preview else []
        _cli(["motions", str(bvh), *opts, *out, "--quiet"], inputs)


@FUZZ
@given(cmd=st.sampled_from(["train", "refine", "dataset build", "evaluate", "build"]),
       opts=st.data())
def test_fuzz_other_command_options(cmd, opts):
    names = {"train": ["--steps", "--lr", "--batch-size", "--size", "--device", "--frames", "--seed"],
             "refine": ["--steps", "--alpha", "--beta", "--context", "--overlap", "--device", "--variant",
                        "--guide-scale", "--noise-prior-t", "--vae-chunk"],
             "dataset build": ["--shard", "--workers", "--size", "--fps", "--max-frames", "--turntable-frames",
                               "--eval-fraction", "--eval-characters", "--dynamics"],
             "evaluate": ["--metrics", "--batch-size", "--metric-device", "--metric-dtype"],
             "build": ["--mask", "--joints", "--hair-front", "--build-config"]}[cmd]
    argv = opts.draw(option_lists(names))
    with tempfile.TemporaryDirectory() as d:
        inputs = Path(d) / "in"
        inputs.mkdir()
        (inputs / "keep.txt").write_text("the user's file")
        missing = str(inputs / "none")
        head = {"train": ["train", "--dataset", missing], "refine": ["refine", missing, "--weights", missing],
                "dataset build": ["dataset", "build", "--drawings", missing, "--motions", "wave"],
                "evaluate": ["evaluate", missing, "--reference", missing],
                "build": ["build", missing]}[cmd]
        rc = _cli([*head, *argv, "--out", str(Path(d) / "out")], inputs)
        assert rc == 2  # the inputs do not exist


@functools.lru_cache(maxsize=1)
def _wave_bvh() -> str:
    """The built-in 'wave' clip as BVH text, cut to its first 8 frames."""
    from rig2wave.motion import export_builtin

    with tempfile.TemporaryDirectory() as d:
        lines = [p for p in export_builtin(d) if p.stem == "wave"][0].read_text().splitlines()
    m = lines.index("MOTION")
    return "\n".join(lines[:m] + ["MOTION", "Frames: 8", lines[m + 2]] + lines[m + 3:m + 11]) + "\n"
