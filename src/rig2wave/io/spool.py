"""``FrameSpool``: a per-frame array of a whole clip kept in an unnamed temporary file instead of memory.

Written once, in frame order (``append``), read back by frame slices (``spool[a:b]``): what the clip's
later passes (the renderer's frame chunks, the GLB's keyframe chunks) consume. The bytes live in the file
and the kernel's page cache, which is not the process's resident memory, so a clip of any length costs
one chunk of memory. The file has no name (``tempfile.TemporaryFile``: O_TMPFILE, or unlinked at once), so
it is never left behind, not even by ``kill -9``; it is freed when the spool is closed or collected.
"""

from __future__ import annotations

import tempfile
import threading
from pathlib import Path

import numpy as np


class FrameSpool:
    """(F, *frame_shape) values of ``dtype``, F growing with ``append``; ``spool[i]``, ``spool[a:b:s]``,
    ``len``, ``shape``, ``np.asarray(spool)`` read them back (fresh, writable arrays). ``dir``: where the
    unnamed file lives (None: the system's temporary folder; give a folder on disk, beside the output,
    where that is a RAM disk)."""

    def __init__(self, frame_shape: tuple[int, ...], dtype=np.float64, dir: str | Path | None = None) -> None:
        self.frame_shape = tuple(int(s) for s in frame_shape)
        self.dtype = np.dtype(dtype)
        self._frame_bytes = int(np.prod(self.frame_shape, dtype=np.int64)) * self.dtype.itemsize
        self._file = tempfile.TemporaryFile(dir=None if dir is None else str(dir), prefix=".rig2wave-spool.")
        self._lock = threading.Lock()
        self._n = 0

    def append(self, x: np.ndarray) -> None:
        """x (f, *frame_shape): the next f frames."""
        x = np.ascontiguousarray(x, self.dtype)
        if x.shape[1:] != self.frame_shape:
            raise ValueError(f"spool frames are {self.frame_shape}, got {x.shape[1:]}")
        with self._lock:
            self._file.seek(self._n * self._frame_bytes)
            self._file.write(memoryview(x).cast("B"))
            self._n += len(x)

    @property
    def shape(self) -> tuple[int, ...]:
        return (self._n, *self.frame_shape)

    @property
    def ndim(self) -> int:
        return 1 + len(self.frame_shape)

    def __len__(self) -> int:
        return self._n

    def _read(self, start: int, stop: int) -> np.ndarray:
        out = np.empty((max(stop - start, 0), *self.frame_shape), self.dtype)
        if len(out):
            with self._lock:
                self._file.flush()
                self._file.seek(start * self._frame_bytes)
                got = self._file.readinto(memoryview(out).cast("B"))
            if got != out.nbytes:
                raise OSError(f"spool: read {got} of {out.nbytes} bytes")
        return out

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            i = int(key) + (self._n if key < 0 else 0)
            if not 0 <= i < self._n:
                raise IndexError(key)
            return self._read(i, i + 1)[0]
        if isinstance(key, slice):
            start, stop, step = key.indices(self._n)
            if step == 1:
                return self._read(start, stop)
            idx = np.arange(start, stop, step)
            lo = int(idx.min()) if len(idx) else 0
            return self._read(lo, int(idx.max()) + 1 if len(idx) else 0)[idx - lo]
        if isinstance(key, tuple) and key and isinstance(key[0], slice):
            return self[key[0]][(slice(None),) + key[1:]]
        return np.asarray(self)[key]

    def __array__(self, dtype=None, copy=None):
        out = self._read(0, self._n)
        return out if dtype is None else out.astype(dtype)

    def close(self) -> None:
        self._file.close()
