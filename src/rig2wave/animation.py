"""Reading an animation folder (docs/conventions.md) back: :class:`Animation`, what
``rig2wave.animate(...)`` returns, with its frames and guidance sequences loaded lazily.

Nothing is decoded until asked for: ``anim.frames[10]`` reads one PNG, ``anim.frames.array()`` the
whole (F, H, W, C) uint8 clip, ``anim.guidance["depth"][0]`` one uint16 depth map.
"""

from __future__ import annotations

import json
import shutil
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from rig2wave.domain import Character
from rig2wave.errors import InputError

#: guidance sequence names (guidance/<name>/NNNN.png), as rig2wave.render.guidance.SEQUENCES
GUIDANCE_SEQUENCES = ("coarse", "mask", "coarse_masked", "pose", "depth", "silhouette")


class Frames(Sequence):
    """A lazily loaded sequence of PNG frames ``folder/0000.png`` ... (``len`` frames).

    ``frames[i]``: (H, W) or (H, W, C) array as stored (uint8; uint16 for depth), read on access;
    ``frames[a:b]`` a list; ``array()`` all of them stacked, (F, H, W[, C]); ``paths`` the files."""

    def __init__(self, folder: Path, count: int) -> None:
        self.folder = Path(folder)
        self.count = int(count)

    def __len__(self) -> int:
        return self.count

    @property
    def paths(self) -> list[Path]:
        return [self.folder / f"{i:04d}.png" for i in range(self.count)]

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self.count))]
        i = int(i)
        if i < 0:
            i += self.count
        if not 0 <= i < self.count:
            raise IndexError(f"frame {i} out of range 0..{self.count - 1}")
        from PIL import Image

        with Image.open(self.folder / f"{i:04d}.png") as im:
            return np.asarray(im)

    def __iter__(self) -> Iterator[np.ndarray]:
        for i in range(self.count):
            yield self[i]

    def array(self) -> np.ndarray:
        """(F, H, W[, C]) all frames stacked (F x H x W x C bytes of memory)."""
        first = self[0]
        out = np.empty((self.count,) + first.shape, first.dtype)
        out[0] = first
        for i in range(1, self.count):
            out[i] = self[i]
        return out

    def __array__(self, dtype=None, copy=None):
        a = self.array()
        return a if dtype is None else a.astype(dtype)

    def __repr__(self) -> str:
        return f"Frames('{self.folder}', {self.count})"


@dataclass
class Animation:
    """An animation folder, opened.

    path: the folder; fps: frames per second; num_frames: F; size: (W, H) pixels;
    timings_s: seconds per stage of the run that wrote it (run.json "timings_s");
    record: run.json as a dict (config, versions, camera, dynamics report, ...);
    character: the Character that was animated, when known (else ``load_character()`` reads
    OUT/character). ``frames`` / ``guidance[name]`` are lazy :class:`Frames`; ``mp4``, ``gif``,
    ``glb``: the files' paths, or None when not written; ``sheet``: the sprite sheet's JSON tables."""

    path: Path
    fps: float
    num_frames: int
    size: tuple[int, int]
    timings_s: dict[str, float] = field(default_factory=dict)
    record: dict[str, Any] = field(default_factory=dict)
    character: Character | None = None

    @classmethod
    def open(cls, path: str | Path, character: Character | None = None) -> "Animation":
        """Open a folder written by ``rig2wave animate`` (InputError when it is not one)."""
        path = Path(path)
        run = path / "run.json"
        try:
            record = json.loads(run.read_text())
            F, fps = int(record["num_frames"]), float(record["fps"])
            size = tuple(int(s) for s in str(record["config"]["size"]).lower().split("x"))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(f"'{path}' is not an animation folder ('{run}': {exc}); write one with "
                             f"rig2wave animate") from None
        return cls(path=path, fps=fps, num_frames=F, size=(size[0], size[1]),
                   timings_s=dict(record.get("timings_s", {})), record=record, character=character)

    @property
    def frames(self) -> Frames:
        """The frames users watch (frames/, written when "png" is among the formats)."""
        folder = self.path / "frames"
        if not folder.is_dir():
            raise InputError(f"'{self.path}' has no frames/ folder; animate with 'png' among the formats")
        return Frames(folder, self.num_frames)

    @property
    def guidance(self) -> dict[str, Frames]:
        """The guidance sequences by name (coarse, mask, coarse_masked, pose, depth, silhouette)."""
        g = self.path / "guidance"
        if not g.is_dir():
            raise InputError(f"'{self.path}' has no guidance/ folder; animate without --no-guidance")
        return {s: Frames(g / s, self.num_frames) for s in GUIDANCE_SEQUENCES if (g / s).is_dir()}

    def _file(self, name: str) -> Path | None:
        p = self.path / name
        return p if p.is_file() else None

    @property
    def mp4(self) -> Path | None:
        return self._file("video.mp4")

    @property
    def gif(self) -> Path | None:
        return self._file("video.gif")

    @property
    def glb(self) -> Path | None:
        return self._file("character.glb")

    @property
    def sheet(self) -> list[Path]:
        """The sprite sheet's JSON frame tables (one per atlas page; sheet/, format "sheet"), [] when not written."""
        d = self.path / "sheet"
        return sorted(d.glob("*.json")) if d.is_dir() else []

    def load_character(self) -> Character:
        """The animated character (OUT/character, read exactly)."""
        if self.character is None:
            from rig2wave.build import load_character

            self.character = load_character(self.path / "character")
        return self.character

    def keep_temporary(self, dest: str | Path) -> Path:
        """Move a temporary animation (``out=None``) to ``dest`` so it outlives this object."""
        dest = Path(dest)
        if dest.exists():
            raise InputError(f"'{dest}' exists; choose a new folder to keep the animation in")
        shutil.move(str(self.path), str(dest))
        self.path = dest
        return dest


def temporary_root() -> Path:
    """A fresh private temporary folder for an animation written with ``out=None``."""
    import tempfile

    return Path(tempfile.mkdtemp(prefix="rig2wave-animation-"))


def remove_with(owner: Animation, root: Path) -> None:
    """Remove the temporary folder ``root`` when ``owner`` is garbage-collected or at exit."""
    weakref.finalize(owner, shutil.rmtree, str(root), True)
