"""Atomic file and directory writes, and checked image reading.

Every output of rig2wave goes through these helpers, so a failed run never leaves a
half-written file: data is written to a temporary sibling and renamed into place.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import socket
import tempfile
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from rig2wave.errors import InputError
from rig2wave.runtime import info

_UMASK = os.umask(0)
os.umask(_UMASK)

#: Largest accepted image side in pixels; larger inputs are refused with a resize hint.
MAX_IMAGE_SIDE = 8192
#: Largest drawing area in pixels (build's work and memory grow with it: 4096x4096 takes ~28 CPU-s
#: and 1.1 GB); larger drawings are refused from the file header, before any decoding.
MAX_DRAWING_PIXELS = 4096 * 4096
#: Smallest accepted image side in pixels.
MIN_IMAGE_SIDE = 16


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``.

    The temporary name keeps the suffix, so libraries that dispatch on it still work; it is
    ``.STEM.tmp.HOST.PID.XXXXXXXX.SUFFIX``, so one a killed process left is removed by the next write into
    the same folder (_remove_stale_temp_files). On an exception the temporary file is removed and ``path``
    is left untouched.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"output '{path}' is a folder; give a file path (e.g. '{path / 'out.json'}')")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_temp_files(path.parent)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp.{_host()}.{os.getpid()}.", suffix=path.suffix,
                                   dir=path.parent)
    except OSError as exc:
        raise InputError(f"cannot write '{path}' ({exc.strerror or exc}); choose another output path") from None
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600 files; give outputs the usual permissions
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def _json_default(obj: Any):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    return write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def write_image(path: str | os.PathLike, img: np.ndarray) -> Path:
    """Write a uint8 (H, W), (H, W, 3) or (H, W, 4) array, or a uint16 (H, W) array, as PNG."""
    from PIL import Image

    img = np.ascontiguousarray(img)
    if img.dtype == np.bool_:
        img = img.astype(np.uint8) * 255
    if img.dtype not in (np.uint8, np.uint16):
        raise TypeError(f"write_image expects uint8/uint16, got {img.dtype}")
    with atomic_path(path) as tmp:
        Image.fromarray(img).save(tmp, format="PNG", compress_level=1)
    return Path(path)


#: marker file -> test of its parsed JSON: a folder holding one that passes is a rig2wave output
#: (run.json of every command, character.json of build, config.json of save_pretrained, state.json
#: of a training checkpoint)
OUTPUT_MARKERS = {
    "run.json": lambda m: "format_version" in m and "rig2wave" in m and "command" in m,
    "character.json": lambda m: "format_version" in m and "rig2wave" in m,
    "config.json": lambda m: "format_version" in m and str(m.get("kind", "")).startswith("rig2wave"),
    "state.json": lambda m: "format_version" in m and "step" in m and "trainable" in m,
}


#: markers of the folders the resumable commands add to (never replaced as a whole): a dataset
#: (``dataset build``) and a training run (``train``)
DATASET_MARKERS = {"dataset.json": lambda m: "format_version" in m and "options" in m}
TRAIN_MARKERS = {"train_config.json": lambda m: "format_version" in m and "config" in m}


def is_rig2wave_output(folder: str | os.PathLike, markers: dict | None = None) -> bool:
    """True if ``folder`` holds a marker file of ``markers`` (default OUTPUT_MARKERS) written by rig2wave."""
    folder = Path(folder)
    for name, test in (OUTPUT_MARKERS if markers is None else markers).items():
        try:
            meta = json.loads((folder / name).read_text(encoding="utf-8"))
        except (OSError, ValueError):  # UnicodeDecodeError is a ValueError
            continue
        if isinstance(meta, dict) and test(meta):
            return True
    return False


def check_out_dir(path: str | os.PathLike, protect: Iterable[str | os.PathLike] = (),
                  markers: dict | None = None, sealed: Iterable[str | os.PathLike] = ()) -> Path:
    """Check that folder ``path`` may be (re)written; returns it resolved.

    Refused with an InputError: a path that is a file; the current folder or one above it; a
    folder equal to or above a ``protect``ed path (the command's inputs), or inside a ``sealed``
    one (an input folder copied whole into the output); an existing non-empty folder that is not
    an earlier rig2wave output (a marker of ``markers``, default OUTPUT_MARKERS).
    """
    given = path
    path = Path(path).resolve()
    if path.exists() and not path.is_dir():
        raise InputError(f"output '{given}' exists and is not a folder; choose another --out")
    cwd = Path.cwd().resolve()
    if path == cwd or path in cwd.parents:
        raise InputError(f"refusing to replace '{given}': it is the current folder or holds it; "
                         "choose a new or empty --out")
    for p in protect:
        if p is None:
            continue
        rp = Path(p).resolve()
        if rp == path or path in rp.parents:
            raise InputError(f"refusing to replace '{given}': it holds the input '{p}'; "
                             "choose an --out outside the inputs")
    for p in sealed:
        if p is not None and Path(p).resolve() in path.parents:
            raise InputError(f"refusing to write '{given}' inside the input folder '{p}' (it is copied into the "
                             "output); choose an --out outside it")
    if path.is_dir() and any(path.iterdir()) and not is_rig2wave_output(path, markers):
        if markers is not None and is_rig2wave_output(path):
            raise InputError(f"refusing to write into '{given}': it is another rig2wave command's output "
                             f"(it lacks {' or '.join(markers)}); choose a new or empty --out")
        raise InputError(f"refusing to replace '{given}': it holds files rig2wave did not write; "
                         "choose a new or empty --out, or delete it yourself")
    return path


def check_out_file(path: str | os.PathLike, protect: Iterable[str | os.PathLike] = (), overwrite: bool = False,
                   what: str = "--out") -> Path:
    """Check that file ``path`` may be written; returns it. Refused with an InputError: a folder, one
    of the ``protect``ed input files, and an existing file unless ``overwrite``."""
    given, path = path, Path(path)
    if path.is_dir():
        raise InputError(f"{what} '{given}' is a folder; give a file path, e.g. '{path / 'report.json'}'")
    rp = path.resolve()
    for p in protect:
        if p is not None and Path(p).resolve() == rp:
            raise InputError(f"refusing to write {what} '{given}': it is the input '{p}'; choose another {what}")
    if path.exists() and not overwrite:
        raise InputError(f"{what} '{given}' exists; pass --overwrite to replace it, or choose another {what}")
    return path


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:40] or "host"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


#: folders whose stale temporary files this process has removed already (each folder is scanned once, so
#: writing F files into one folder stays O(F))
_SCANNED: set[str] = set()
#: an atomic_path temporary file: .STEM.tmp.HOST.PID.XXXXXXXX(.SUFFIX), XXXXXXXX from tempfile's alphabet
_TEMP_FILE = re.compile(r"^\..+\.tmp\.([A-Za-z0-9-]+)\.(\d+)\.[a-z0-9_]{8}(\.[^.]+)?$")
#: a temporary folder named as before host and process id were added: .NAME.tmp.XXXXXXXX (tempfile.mkdtemp)
_OLD_TEMP_DIR = re.compile(r"^\.(.+)\.tmp\.[a-z0-9_]{8}$")
#: an old-named temporary folder is removed only when nothing in it changed for this long (no live run idles so)
OLD_TEMP_IDLE_S = 24 * 3600


def _remove_stale_temp_files(folder: Path) -> list[Path]:
    """Remove the atomic_path temporary files in ``folder`` that dead processes on this host left (our name
    pattern, this host, a process id that no longer runs; regular files only); returns them."""
    key = str(folder.absolute())
    if os.name != "posix" or key in _SCANNED:
        return []
    _SCANNED.add(key)
    removed = []
    try:
        entries = [e for e in os.scandir(folder) if e.name.startswith(".") and ".tmp." in e.name]
    except OSError:
        return []
    for e in entries:
        m = _TEMP_FILE.match(e.name)
        if m is None or m.group(1) != _host() or _pid_alive(int(m.group(2))) or not e.is_file(follow_symlinks=False):
            continue
        with contextlib.suppress(OSError):
            os.unlink(e.path)
            removed.append(Path(e.path))
            info(f"removed '{e.path}', left by an interrupted run (process {m.group(2)})")
    return removed


def _old_temp_is_ours(e: Path) -> bool:
    """An old-named temporary folder (no process id in its name) counts as an interrupted rig2wave run's when
    it is ours (same user), holds a rig2wave marker (its run.json / character.json / ..., or character/'s)
    and nothing in it changed for OLD_TEMP_IDLE_S."""
    import time

    try:
        if e.is_symlink() or not e.is_dir() or e.stat().st_uid != os.getuid():
            return False
        if not (is_rig2wave_output(e) or is_rig2wave_output(e / "character")):
            return False
        newest = max([e.stat().st_mtime] + [p.stat().st_mtime for p in e.rglob("*") if not p.is_symlink()])
    except OSError:
        return False
    return time.time() - newest > OLD_TEMP_IDLE_S


def remove_stale_temps(path: str | os.PathLike) -> list[Path]:
    """Remove the hidden ``.NAME.tmp.HOST.PID.*`` folders beside ``path`` that atomic_dir runs of dead
    processes (``kill -9``, power loss) on this host left, and old-named ``.NAME.tmp.XXXXXXXX`` ones of
    earlier versions when provably ours (_old_temp_is_ours); returns them. Nothing else is touched.
    A dead run's ``.NAME.old.*`` folder (the previous output, moved aside during the swap) is moved back
    when ``path`` is missing."""
    path = Path(path)
    if os.name != "posix" or not path.parent.is_dir():
        return []
    pat = re.compile(rf"^\.{re.escape(path.name)}\.(tmp|old)\.([A-Za-z0-9-]+)\.(\d+)\.")
    removed = []
    for e in sorted(path.parent.iterdir()):
        o = _OLD_TEMP_DIR.match(e.name)
        if o is not None and o.group(1) == path.name and _old_temp_is_ours(e):
            shutil.rmtree(e, ignore_errors=True)
            removed.append(e)
            info(f"removed '{e}', left by an interrupted run of an earlier rig2wave (idle for over a day)")
            continue
        m = pat.match(e.name)
        if m is None or not e.is_dir() or e.is_symlink() or m.group(2) != _host() or _pid_alive(int(m.group(3))):
            continue
        if m.group(1) == "tmp":
            shutil.rmtree(e, ignore_errors=True)
            removed.append(e)
            info(f"removed '{e}', left by an interrupted run (process {m.group(3)})")
        elif not path.exists():
            os.replace(e, path)
            info(f"restored '{path}' from '{e}', left by an interrupted run (process {m.group(3)})")
    return removed


def temp_dir_beside(path: str | os.PathLike) -> Path:
    """A fresh hidden temporary folder ``.NAME.tmp.HOST.PID.*`` beside ``path`` (for writers that rename their
    result onto ``path``), after removing those of dead processes (remove_stale_temps)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path)
    return Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp.{_host()}.{os.getpid()}.", dir=path.parent))


def commit_beside(staged: Path, path: Path, tmpdir: Path) -> None:
    """Rename ``staged`` onto ``path``; an existing ``path`` folder is first moved into ``tmpdir`` (the
    writer's temp folder from temp_dir_beside, removed afterwards), since a rename cannot replace a folder."""
    if path.is_dir():
        os.replace(path, tmpdir / "old")
    os.replace(staged, path)


class StagedWriter:
    """Context-manager protocol of the writers that stage their result beside its path and rename it there:
    ``close()`` (commit) when the block succeeds, ``abort()`` (drop the staged files) when it raises."""

    def close(self):
        raise NotImplementedError

    def abort(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, protect: Iterable[str | os.PathLike] = (),
               sealed: Iterable[str | os.PathLike] = ()) -> Iterator[Path]:
    """Yield a fresh temporary directory beside ``path``; on success it replaces ``path``.

    ``path`` is checked first (check_out_dir: only an empty folder or an earlier rig2wave output is
    replaced, never one holding a ``protect``ed input). An existing ``path`` is kept until the new
    content is complete, so a failed run leaves the earlier output intact. Earlier rig2wave outputs
    nested in the old folder (e.g. ANIM/refined/) that the new content lacks are moved into it.
    Temporary folders are named ``.NAME.tmp.HOST.PID.*``: those of dead processes are removed by the
    next run (remove_stale_temps).
    """
    protect, sealed = list(protect), list(sealed)
    path = check_out_dir(path, protect, sealed=sealed)
    remove_stale_temps(path)
    tag = f"{_host()}.{os.getpid()}."
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp.{tag}", dir=path.parent))
    except OSError as exc:
        raise InputError(f"cannot create output folder '{path}' ({exc.strerror or exc}); choose another --out") from None
    os.chmod(tmp, 0o777 & ~_UMASK)  # mkdtemp makes 0700 folders
    try:
        yield tmp
        if path.exists():
            check_out_dir(path, protect, sealed=sealed)  # still replaceable after the work?
            nested = [e.name for e in sorted(path.iterdir()) if e.is_dir() and not e.is_symlink()
                      and not (tmp / e.name).exists() and is_rig2wave_output(e)]
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old.{tag}", dir=path.parent))
            old.rmdir()
            os.replace(path, old)
            os.replace(tmp, path)
            for name in nested:  # after the swap: a failure above loses nothing
                os.replace(old / name, path / name)
                info(f"kept the earlier result '{path / name}' (moved into the new '{path}')")
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def removed_if_left_empty(path: str | os.PathLike) -> Iterator[Path]:
    """For a run writing into folder ``path``: if the body fails and ``path`` did not exist before
    and is still empty, it is removed again (a failed run leaves no empty --out behind)."""
    path = Path(path).absolute()
    created = [p for p in (path, *path.parents) if not p.exists()]  # the folders the run may create
    try:
        yield path
    except BaseException:
        for p in created:  # innermost first; stops at the first one holding something
            if not p.is_dir() or any(p.iterdir()):
                break
            p.rmdir()
        raise


def check_writable_dir(path: str | os.PathLike) -> Path:
    """Make sure ``path`` can be created/written, or raise an InputError naming it."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".probe.", delete=True)
        probe.close()
    except OSError as exc:
        raise InputError(
            f"output directory '{path}' is not writable ({exc.strerror}); choose another --out"
        ) from None
    return path


def read_image(path: str | os.PathLike, mode: str | None = None, what: str = "image",
               max_pixels: int | None = None) -> np.ndarray:
    """Read an image file into a uint8 array with clear errors.

    ``mode``: None keeps the file's channels (L -> (H, W), RGB -> (H, W, 3), RGBA -> (H, W, 4));
    "L", "RGB" or "RGBA" converts. 16-bit and float images are scaled to 0..255 (not clipped).
    Refuses unreadable files, sides above MAX_IMAGE_SIDE or below MIN_IMAGE_SIDE, and areas above
    ``max_pixels`` (checked from the header, before decoding).
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if path.is_dir():
        raise InputError(f"{what} '{path}' is a folder, not an image file; give the path of a PNG or JPEG file")
    if not path.is_file():
        raise InputError(f"{what} '{path}' does not exist; check the path")
    Image.MAX_IMAGE_PIXELS = None  # we check the size ourselves, with a better message
    try:
        with Image.open(path) as im:
            w, h = im.size
            if max(w, h) > MAX_IMAGE_SIDE:
                raise InputError(
                    f"{what} '{path}' is {w}x{h} pixels, larger than the {MAX_IMAGE_SIDE}-pixel limit; "
                    f"resize it (e.g. to 1024 pixels on the long side) and try again"
                )
            if max_pixels is not None and w * h > max_pixels:
                raise InputError(
                    f"{what} '{path}' is {w}x{h} pixels ({w * h / 1e6:.0f} Mpixel), more than the "
                    f"{max_pixels / 1e6:.1f} Mpixel limit (e.g. 4096x4096); resize it (1024-2048 pixels "
                    f"on the long side is plenty) and try again")
            if w < MIN_IMAGE_SIDE or h < MIN_IMAGE_SIDE:
                raise InputError(f"{what} '{path}' is only {w}x{h} pixels; give an image of at least "
                                 f"{MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE} (a drawing is best 512 pixels or more)")
            im.load()
            if im.mode in ("I", "I;16", "I;16B", "I;16L", "I;16N", "F"):  # 16-bit / float: scale, do not clip
                im = _to_8bit(im)
            if mode is None:
                if im.mode in ("L", "RGB", "RGBA"):
                    out = im
                elif im.mode == "1":
                    out = im.convert("L")
                elif "A" in im.mode or (im.mode == "P" and "transparency" in im.info):
                    out = im.convert("RGBA")
                else:
                    out = im.convert("RGB")
            else:
                out = im.convert(mode)
            return np.asarray(out, dtype=np.uint8).copy()
    except InputError:
        raise
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise InputError(
            f"{what} '{path}' cannot be read as an image ({exc}); give a PNG or JPEG file"
        ) from None


def _to_8bit(im):
    """A 16-bit or float single-channel PIL image as mode "L", scaled by its range (16-bit: 0..65535
    -> 0..255; float: 0..1 when the values lie there, else 0..255 clipped)."""
    from PIL import Image

    a = np.asarray(im)
    if im.mode == "F":
        a = a.astype(np.float64)
        a = np.nan_to_num(a, nan=0.0, posinf=255.0, neginf=0.0)
        scale = 255.0 if a.size and 0.0 <= a.min() and a.max() <= 1.0 else 1.0
        return Image.fromarray(np.clip(np.round(a * scale), 0, 255).astype(np.uint8), "L")
    a = a.astype(np.int64)
    if im.mode == "I" and a.size and (a.min() < 0 or a.max() > 65535):  # 32-bit integers: their own range
        lo, hi = int(a.min()), int(a.max())
        return Image.fromarray(((a - lo) * 255 // max(hi - lo, 1)).astype(np.uint8), "L")
    return Image.fromarray(((np.clip(a, 0, 65535) * 255 + 32767) // 65535).astype(np.uint8), "L")


def read_mask(path: str | os.PathLike, what: str = "mask") -> np.ndarray:
    """Read a mask image as (H, W) bool: alpha if the file has one and it is not all opaque,
    else luminance > 127."""
    img = read_image(path, what=what)
    if img.ndim == 3 and img.shape[2] == 4 and img[..., 3].min() < 255:
        return img[..., 3] > 127
    if img.ndim == 3:
        img = img[..., :3].mean(axis=2)
    return img > 127


def write_run_json(out_dir: str | Path, record: dict[str, Any]) -> Path:
    """``out_dir/run.json`` (a ``runtime.run_record``), written atomically."""
    return write_json(Path(out_dir) / "run.json", record)
