"""A fast PNG encoder for the frame and guidance sequences (many large, flat images per clip).

Every row uses PNG's "Up" filter (row minus the row above: flat regions and the background become
runs of zeros), deflated by ISA-L (the ``isal`` package, level 1) where installed, else by zlib at level 1 with
the run-length strategy. On this project's guidance images zlib is about 3x faster than Pillow at
``compress_level=1`` with files of about the same size or smaller (coarse 768x512: 5.5 ms / 71 kB vs 15 ms /
89 kB of CPU time on the 2-core machine); ISA-L is 5.7x faster again (char1 at 500x500, the 6 guidance images
and the frame: 13.5 -> 2.4 CPU-ms, 275 -> 293 kB). Lossless; any PNG reader decodes the result (tests compare
with Pillow's decoder); deterministic either way.

Supported arrays: (H, W) uint8 (grey), (H, W) uint16 (16-bit grey), (H, W, 3) uint8 (RGB),
(H, W, 4) uint8 (RGBA).

:class:`PngPool` encodes many PNGs on worker threads (zlib releases the GIL); :func:`as_rgb` composites
RGBA frames on white for the writers that need RGB.
"""

from __future__ import annotations

import os
import struct
import zlib
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

try:  # ISA-L's deflate (a zlib stream, any inflater reads it); zlib when it is not installed
    from isal import isal_zlib as _isal
except ImportError:  # pragma: no cover - the fallback
    _isal = None

#: (ndim, channels, dtype) -> (bit depth, PNG colour type)
_KINDS = {(2, 1, "uint8"): (8, 0), (2, 1, "uint16"): (16, 0), (3, 3, "uint8"): (8, 2), (3, 4, "uint8"): (8, 6)}

_UP = 2  # PNG filter type "Up"

#: Bytes of images a PngPool holds queued before submit waits (2-3 frames of 4096x4096 RGB).
MAX_PENDING_BYTES = 128 << 20


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(img: np.ndarray) -> bytes:
    """The PNG file bytes of ``img`` (see the module docstring for the accepted shapes/dtypes)."""
    img = np.asarray(img)
    channels = 1 if img.ndim == 2 else img.shape[2]
    key = (img.ndim, channels, img.dtype.name)
    if key not in _KINDS:
        raise ValueError(f"encode_png: unsupported image {img.shape} {img.dtype}; "
                         "use (H, W) uint8/uint16, (H, W, 3) or (H, W, 4) uint8")
    bit_depth, colour_type = _KINDS[key]
    h, w = img.shape[:2]
    if img.dtype == np.uint16:
        img = img.astype(">u2")
    rows = np.ascontiguousarray(img).reshape(h, -1).view(np.uint8)
    data = np.empty((h, rows.shape[1] + 1), np.uint8)
    data[:, 0] = _UP
    data[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=data[1:, 1:])  # uint8 wrap-around = PNG's modulo-256 filter
    if _isal is not None:
        idat = _isal.compress(data, 1)
    else:
        z = zlib.compressobj(1, zlib.DEFLATED, 15, 8, zlib.Z_RLE)
        idat = z.compress(data) + z.flush()
    header = struct.pack(">IIBBBBB", w, h, bit_depth, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


def write_png(path, img: np.ndarray) -> None:
    """Write ``encode_png(img)`` to ``path`` (callers stage it for an atomic rename)."""
    with open(path, "wb") as fh:
        fh.write(encode_png(img))


def as_rgb(frame: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: an RGBA frame composited on white (alpha in uint16, no overflow), RGB as is."""
    if frame.ndim == 3 and frame.shape[2] == 4:
        a = frame[..., 3:4].astype(np.uint16)
        return ((frame[..., :3] * a + 255 * (255 - a)) // 255).astype(np.uint8)
    return frame


class PngPool:
    """Encode PNGs on worker threads (zlib releases the GIL). Paths go into a staging folder that
    the caller renames atomically; ``close`` waits and re-raises the first error."""

    def __init__(self, workers: int | None = None, max_bytes: int = MAX_PENDING_BYTES) -> None:
        self.pool = ThreadPoolExecutor(max_workers=workers or min(4, (os.cpu_count() or 2)))
        self.futures: list[tuple[Future, int]] = []
        self.max_bytes = max_bytes
        self.pending_bytes = 0  # bytes of the submitted images not yet known to be written

    def submit(self, path: Path, img: np.ndarray) -> None:
        """Queue ``img`` for ``path``; waits for the oldest images while more than ``max_bytes`` (or
        256 images) are queued, so memory stays bounded at any frame size (a 4096x4096 RGB frame is 50 MB)."""
        img = np.asarray(img)
        self.futures.append((self.pool.submit(write_png, Path(path), img), img.nbytes))
        self.pending_bytes += img.nbytes
        while len(self.futures) > 1 and (self.pending_bytes > self.max_bytes or len(self.futures) > 256):
            f, n = self.futures.pop(0)
            f.result()
            self.pending_bytes -= n

    def close(self, raise_errors: bool = True) -> None:
        try:
            for f, _ in self.futures:
                if raise_errors:
                    f.result()
                else:
                    f.exception()
        finally:
            self.futures, self.pending_bytes = [], 0
            self.pool.shutdown(wait=True)
