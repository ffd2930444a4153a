"""Sprite sheet for game engines: the frames packed into PNG atlas pages plus a JSON frame table.

Layout (``SheetWriter(path, fps, max_size)``, ``path`` a folder, written atomically: a temporary sibling
renamed into place on :meth:`SheetWriter.close`):

* one page: ``sheet.png`` + ``sheet.json``; more pages (the frames do not fit ``max_size`` x ``max_size``):
  ``sheet-0.png`` + ``sheet-0.json``, ``sheet-1.png`` + ... (TexturePacker's multipack naming; each JSON lists
  the others in ``meta.related_multi_packs``).
* the frames on a grid, row-major, in clip order, untrimmed, unrotated; the grid is about square for one
  page (:func:`sheet_layout`); at most :data:`MAX_PAGES` pages.
* the JSON is the "JSON hash" of TexturePacker / Aseprite (Phaser, PixiJS, Godot and Unity importers read
  it): ``frames`` maps ``"frame_0000"`` -> ``{"frame": {x, y, w, h}, "rotated": false, "trimmed": false,
  "spriteSourceSize", "sourceSize", "duration"}`` (ms; frame i starts at round(1000 i / fps) ms) plus
  ``"index"`` (the clip frame); ``meta`` holds ``app``, ``version``, ``format`` ("RGBA8888" or "RGB888"),
  ``image``, ``size``, ``scale``, ``frameTags`` (Aseprite: one forward tag over the page's frames), ``fps``,
  ``frame_count``, ``page``/``pages``, ``sheet_format`` (``"rig2wave-sheet"``) and ``sheet_format_version``.

Memory: one page at a time ((max_size, max_size, 4) uint8 at most), not the clip.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from rig2wave.errors import ConfigError
from rig2wave.io.files import StagedWriter, commit_beside, temp_dir_beside

#: The sheet's own format name and version (in every JSON's ``meta``).
SHEET_FORMAT, SHEET_FORMAT_VERSION = "rig2wave-sheet", 1

#: At most this many atlas pages per clip.
MAX_PAGES = 64


def frame_durations_ms(n: int, fps: float) -> list[int]:
    """Per-frame durations in whole ms, frame i starting at round(1000 i / fps) ms (no drift)."""
    starts = np.round(np.arange(n + 1) * 1000.0 / fps).astype(np.int64)
    return np.diff(starts).tolist()


def sheet_layout(n: int, w: int, h: int, max_size: int) -> tuple[int, int, int]:
    """(columns, rows per page, pages) for ``n`` frames of ``w`` x ``h`` pixels in pages of at most
    ``max_size`` x ``max_size``; one page is about square. ConfigError (naming the value and the fix) when a
    frame is larger than a page or the clip needs more than MAX_PAGES pages."""
    if w > max_size or h > max_size:
        raise ConfigError(f"animate.sheet_max_size = {max_size} is smaller than a {w}x{h} frame; raise "
                          f"--sheet-max-size (at most 8192) or lower --size")
    max_cols, max_rows = max_size // w, max_size // h
    per_page = max_cols * max_rows
    pages = -(-n // per_page)
    if pages > MAX_PAGES:
        raise ConfigError(f"a sprite sheet of {n} frames of {w}x{h} needs {pages} pages of {max_size}x{max_size}, "
                          f"more than {MAX_PAGES}; trim the clip (--start/--end), lower --size or raise "
                          f"--sheet-max-size")
    if pages == 1:  # about square: cols * w ~ rows * h
        cols = min(max_cols, max(1, math.ceil(math.sqrt(n * h / w))))
        rows = -(-n // cols)
        if rows > max_rows:
            cols = -(-n // max_rows)
            rows = -(-n // cols)
        return cols, rows, 1
    return max_cols, max_rows, pages


class SheetWriter(StagedWriter):
    """Stream (H, W, 3|4) uint8 frames into the sprite-sheet folder ``path`` (module docstring)."""

    def __init__(self, path: str | os.PathLike, fps: float, max_size: int = 4096, num_frames: int | None = None,
                 name: str = "sheet", tag: str = "clip") -> None:
        """``num_frames``: the clip length when known (one page is then about square; else rows fill the
        page width); ``tag``: the name of the frame tag (the motion's)."""
        self.path, self.fps, self.max_size, self.name, self.tag = Path(path), float(fps), int(max_size), name, tag
        self.num_frames_hint = num_frames
        self._tmpdir = temp_dir_beside(self.path)  # .NAME.tmp.HOST.PID.*: removed by the next run if killed
        self._out = self._tmpdir / "sheet"
        self._out.mkdir()
        self.page: np.ndarray | None = None  # the page being filled, and its frame count
        self.n_page = 0
        self.tables: list[dict] = []  # per written page: its frames table
        self.shape: tuple[int, ...] | None = None
        self.layout: tuple[int, int, int] | None = None
        self.num_frames = 0

    def append(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame, np.uint8)
        if self.shape is None:
            self.shape = frame.shape
            h, w = frame.shape[:2]
            # the page grid: from the frame count when known (about square), else the largest grid
            n = self.num_frames_hint or (self.max_size // max(w, 1)) * (self.max_size // max(h, 1)) + 1
            self.layout = sheet_layout(n, w, h, self.max_size)
        elif frame.shape != self.shape:
            raise ValueError(f"sheet frames must share one shape: {frame.shape} after {self.shape}")
        cols, rows, _ = self.layout
        if self.num_frames >= cols * rows * MAX_PAGES:
            h, w = self.shape[:2]
            raise ConfigError(f"a sprite sheet of more than {self.num_frames} frames of {w}x{h} needs more than "
                              f"{MAX_PAGES} pages of {self.max_size}x{self.max_size}; trim the clip (--start/--end), "
                              f"lower --size or raise --sheet-max-size")
        if self.n_page == 0:
            self.page = np.zeros((rows * self.shape[0], cols * self.shape[1], self.shape[2]), np.uint8)
        h, w = self.shape[:2]
        y, x = (self.n_page // cols) * h, (self.n_page % cols) * w
        self.page[y:y + h, x:x + w] = frame
        self.n_page += 1
        self.num_frames += 1
        if self.n_page == cols * rows:  # the page is full
            self._flush()

    def _flush(self) -> None:
        from rig2wave.io.png import encode_png

        n = self.n_page
        if n == 0:
            return
        cols = self.layout[0]
        h, w = self.shape[:2]
        page = self.page[: -(-n // cols) * h, : min(n, cols) * w]
        first = self.num_frames - n
        table = {}
        for k in range(n):
            y, x = (k // cols) * h, (k % cols) * w
            table[f"frame_{first + k:04d}"] = {"frame": {"x": x, "y": y, "w": w, "h": h}, "rotated": False,
                                                 "trimmed": False,
                                                 "spriteSourceSize": {"x": 0, "y": 0, "w": w, "h": h},
                                                 "sourceSize": {"w": w, "h": h}, "index": first + k}
        (self._out / f"page{len(self.tables)}.png").write_bytes(encode_png(np.ascontiguousarray(page)))
        self.tables.append({"frames": table, "size": {"w": page.shape[1], "h": page.shape[0]}})
        self.page, self.n_page = None, 0

    def close(self) -> Path:
        """Write the last page and the JSON tables, rename the folder onto ``path``; returns it."""
        from rig2wave import __version__
        from rig2wave.errors import InputError

        try:
            if self.num_frames == 0:
                raise InputError(f"sprite sheet '{self.path}': no frames to write")
            self._flush()
            durations = frame_durations_ms(self.num_frames, self.fps)
            pages = len(self.tables)
            names = [self.name] if pages == 1 else [f"{self.name}-{k}" for k in range(pages)]
            for k, t in enumerate(self.tables):
                (self._out / f"page{k}.png").rename(self._out / f"{names[k]}.png")
                for v in t["frames"].values():
                    v["duration"] = durations[v["index"]]
                idx = [v["index"] for v in t["frames"].values()]
                meta = {"app": "rig2wave", "version": __version__, "image": f"{names[k]}.png",
                        "format": "RGBA8888" if self.shape[2] == 4 else "RGB888", "size": t["size"], "scale": "1",
                        "frameTags": [{"name": self.tag, "from": 0, "to": len(idx) - 1, "direction": "forward"}],
                        "fps": self.fps, "frame_count": self.num_frames, "page": k, "pages": pages,
                        "first_frame": idx[0], "related_multi_packs": [f"{m}.json" for m in names if m != names[k]],
                        "sheet_format": SHEET_FORMAT, "sheet_format_version": SHEET_FORMAT_VERSION}
                text = json.dumps({"frames": t["frames"], "meta": meta}, indent=1)
                (self._out / f"{names[k]}.json").write_text(text + "\n")
            commit_beside(self._out, self.path, self._tmpdir)
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
        return self.path

    def abort(self) -> None:
        self.page = None
        shutil.rmtree(self._tmpdir, ignore_errors=True)
