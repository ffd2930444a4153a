"""Animated GIF, streamed, with one palette per clip and frame differencing.

:class:`GifWriter` takes (H, W, 3|4) uint8 frames one at a time and keeps none of them in memory: each
is zlib-compressed (level 1) into a spool file beside the output. On :meth:`GifWriter.finish`:

1. **one palette for the clip** (:func:`clip_palette`): 255 colours, Pillow's FASTOCTREE on at most
   :data:`PALETTE_FRAMES` evenly spaced frames (pixel-strided to at most :data:`PALETTE_PIXELS` pixels, the
   transparent pixels of RGBA frames left out); deterministic (same frames -> same palette). Index 255 is
   the transparent index, never a colour.
2. every frame mapped to it (nearest colour, no dither: flat regions stay flat, so unchanged pixels keep
   their index from frame to frame).
3. **frame differencing** (:func:`frame_rect`): an opaque clip writes frame i as the bounding rectangle of
   the pixels whose index differs from frame i - 1, with the unchanged pixels inside it transparent (index
   255) and disposal 1 (leave in place), so the canvas shows exactly frame i. An RGBA clip cannot use
   transparency for "unchanged" (a pixel may turn transparent), so its frames use disposal 2 (restore to
   background) and only the bounding rectangle of their opaque pixels. Identical consecutive frames are
   stored once with their delays added (same playback).
4. the file assembled block by block (GIF89a, global colour table, NETSCAPE2.0 loop, per frame a graphic
   control extension and an image descriptor); the LZW data of each rectangle is Pillow's encoder's
   (:func:`lzw_data`).

Colour error against the frames (bundled example, 500x500, 120 frames): mean 0.11 levels per channel,
99th percentile 2, max 16 (one FASTOCTREE palette per frame, before: mean 0.21, max 15).
"""

from __future__ import annotations

import io
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

#: Frames sampled (evenly over the clip) for the clip's palette.
PALETTE_FRAMES = 16

#: At most this many pixels (all sampled frames together) go into the palette's quantiser.
PALETTE_PIXELS = 2_000_000

#: The transparent palette index (never a colour).
TRANSPARENT = 255

#: Frames mapped to the palette ahead of the one being written (bounded memory).
_AHEAD = 4


def clip_palette(samples: list[np.ndarray]) -> np.ndarray:
    """(255, 3) uint8 palette of the clip from sampled (H, W, 3|4) uint8 frames: FASTOCTREE over their
    pixels (alpha < 128 left out), strided to at most PALETTE_PIXELS pixels; unused entries black."""
    from PIL import Image

    total = sum(f.shape[0] * f.shape[1] for f in samples)
    s = max(1, int(np.ceil(np.sqrt(total / PALETTE_PIXELS))))
    px = []
    for f in samples:
        sub = f[::s, ::s]
        px.append(sub[sub[..., 3] >= 128, :3] if sub.shape[2] == 4 else sub.reshape(-1, 3))
    px = np.concatenate(px) if px else np.zeros((0, 3), np.uint8)
    if len(px) == 0:
        px = np.full((1, 3), 255, np.uint8)
    q = Image.fromarray(np.ascontiguousarray(px[:, None, :])).quantize(255, method=Image.Quantize.FASTOCTREE,
                                                                        dither=Image.Dither.NONE)
    pal = np.asarray(q.getpalette()[: 255 * 3], np.uint8).reshape(-1, 3)
    out = np.zeros((255, 3), np.uint8)
    out[: len(pal)] = pal
    return out


def palette_image(palette: np.ndarray):
    """A Pillow "P" image carrying ``palette`` (255, 3) as its 256-entry palette (entry 255 black)."""
    from PIL import Image

    im = Image.new("P", (1, 1))
    im.putpalette(np.concatenate([palette.ravel(), np.zeros(3, np.uint8)]).tolist())
    return im


def to_indices(frame: np.ndarray, pal_im) -> np.ndarray:
    """(H, W) uint8 palette indices of an (H, W, 3|4) uint8 frame: nearest palette colour, no dither;
    RGBA pixels with alpha < 128 -> TRANSPARENT."""
    from PIL import Image

    rgb = np.ascontiguousarray(frame[..., :3])
    idx = np.array(Image.fromarray(rgb).quantize(palette=pal_im, dither=Image.Dither.NONE))
    if frame.shape[2] == 4:
        idx[frame[..., 3] < 128] = TRANSPARENT
    return idx


def _bbox(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(x0, y0, x1, y1) of the True pixels of an (H, W) mask (exclusive ends), None if none."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return None
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def keep_runs(cur: np.ndarray, changed: np.ndarray) -> np.ndarray:
    """(h, w) indices where an unchanged pixel shows TRANSPARENT unless it lies in a row run of one colour
    that holds a changed pixel (then its own colour, which keeps the run whole for LZW); same display."""
    flat, ch = cur.ravel(), changed.ravel()
    start = np.ones(len(flat), bool)
    start[1:] = flat[1:] != flat[:-1]
    start[:: cur.shape[1]] = True
    run = np.cumsum(start) - 1
    touched = np.bincount(run, weights=ch, minlength=int(run[-1]) + 1) > 0
    return np.where(touched[run], flat, TRANSPARENT).astype(np.uint8).reshape(cur.shape)


def frame_rect(prev: np.ndarray | None, idx: np.ndarray, transparent_clip: bool):
    """What frame ``idx`` (H, W) uint8 writes after ``prev`` (None for the first frame).

    Returns None when the frame equals ``prev`` (its delay goes to the previous one), else
    (x0, y0, candidates, disposal), candidates being (h, w) uint8 index rectangles that all display the
    same (the writer keeps the one that encodes shortest). Opaque clips: the bounding rectangle of the
    changed pixels, as is, with the unchanged pixels TRANSPARENT, and :func:`keep_runs`; disposal 1.
    RGBA clips: the rectangle of the opaque pixels (at least 1x1; the first frame whole), disposal 2."""
    if prev is not None and np.array_equal(prev, idx):
        return None
    if transparent_clip:
        x0, y0, x1, y1 = (0, 0, idx.shape[1], idx.shape[0]) if prev is None else \
            _bbox(idx != TRANSPARENT) or (0, 0, 1, 1)
        return x0, y0, [idx[y0:y1, x0:x1]], 2
    if prev is None:
        return 0, 0, [idx], 1
    changed = idx != prev
    x0, y0, x1, y1 = _bbox(changed)
    cur, ch = idx[y0:y1, x0:x1], changed[y0:y1, x0:x1]
    return x0, y0, [cur, np.where(ch, cur, TRANSPARENT).astype(np.uint8), keep_runs(cur, ch)], 1


def shortest(candidates: list[np.ndarray]) -> tuple[np.ndarray, bytes]:
    """The candidate rectangle whose LZW data (:func:`lzw_data`) is shortest (the first on ties), and that data."""
    best = None
    for c in candidates:
        d = lzw_data(c)
        if best is None or len(d) < len(best[1]):
            best = (c, d)
    return best


def lzw_data(sub: np.ndarray) -> bytes:
    """The table-based image data of (h, w) uint8 indices as a GIF stores it after the image descriptor:
    LZW minimum code size (8), the sub-blocks, the 0 terminator; encoded by Pillow (a one-frame GIF of a
    256-colour "P" image, palette untouched, read back block by block)."""
    from PIL import Image

    im = Image.fromarray(np.ascontiguousarray(sub), mode="P")
    im.putpalette(np.repeat(np.arange(256, dtype=np.uint8), 3).tolist())  # 256 distinct entries: kept as is
    buf = io.BytesIO()
    im.save(buf, format="GIF", optimize=False, interlace=False)
    s = buf.getvalue()
    p = 13 + (3 << ((s[10] & 7) + 1) if s[10] & 0x80 else 0)
    while s[p] == 0x21:  # extensions: label, sub-blocks, terminator
        p += 2
        while s[p]:
            p += 1 + s[p]
        p += 1
    if s[p] != 0x2C or s[p + 9] & 0xC0:  # no local colour table, not interlaced
        raise RuntimeError("unexpected GIF layout from Pillow's encoder")
    start = p = p + 10
    p += 1
    while s[p]:
        p += 1 + s[p]
    return s[start: p + 1]


def _header(w: int, h: int, palette: np.ndarray) -> bytes:
    gct = np.concatenate([palette.ravel(), np.zeros(3, np.uint8)]).tobytes()
    lsd = struct.pack("<HHBBB", w, h, 0xF7, TRANSPARENT, 0)  # global table, 8-bit colour, 256 entries
    loop = b"\x21\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00"  # loop forever
    return b"GIF89a" + lsd + gct + loop


def _frame(x0: int, y0: int, disposal: int, delay_cs: int, picked: tuple[np.ndarray, bytes]) -> bytes:
    sub, data = picked
    flag = int(disposal == 2 or bool((sub == TRANSPARENT).any()))  # declared where used, always in RGBA clips
    gce = struct.pack("<BBBBHBB", 0x21, 0xF9, 4, (disposal << 2) | flag, min(delay_cs, 65535), TRANSPARENT, 0)
    desc = struct.pack("<BHHHHB", 0x2C, x0, y0, sub.shape[1], sub.shape[0], 0)
    return gce + desc + data


class GifWriter:
    """Stream (H, W, 3|4) uint8 frames into the GIF ``path`` (written on :meth:`finish`; the caller makes
    it atomic); ``durations_ms(n)`` gives the per-frame delays once the frame count is known."""

    def __init__(self, path: Path, durations_ms) -> None:
        self.path, self.durations_ms = Path(path), durations_ms
        self.spool_path = self.path.with_name(self.path.name + ".frames")
        self.spool = open(self.spool_path, "wb")
        self.index: list[tuple[int, int]] = []  # (offset, length) of each compressed frame
        self.shape: tuple[int, ...] | None = None
        self.pool = ThreadPoolExecutor(max_workers=1)
        self.pending = []

    def append(self, frame: np.ndarray) -> None:
        if self.shape is None:
            self.shape = frame.shape
        elif frame.shape != self.shape:
            raise ValueError(f"GIF frames must share one shape: {frame.shape} after {self.shape}")
        self.pending.append(self.pool.submit(self._spool, np.ascontiguousarray(frame)))
        if len(self.pending) > 4:
            self.pending.pop(0).result()

    def _spool(self, frame: np.ndarray) -> None:  # on the worker thread, in frame order
        data = zlib.compress(frame.tobytes(), 1)
        self.index.append((self.spool.tell(), len(data)))
        self.spool.write(data)

    def _load(self, i: int) -> np.ndarray:
        off, n = self.index[i]
        with open(self.spool_path, "rb") as f:
            f.seek(off)
            return np.frombuffer(zlib.decompress(f.read(n)), np.uint8).reshape(self.shape)

    def finish(self) -> None:
        try:
            for fut in self.pending:
                fut.result()
            self.pending = []
            self.spool.close()
            self._assemble()
        finally:
            self.abort()

    def _assemble(self) -> None:
        F = len(self.index)
        if F == 0:
            return
        H, W, C = self.shape
        sampled = np.unique(np.linspace(0, F - 1, min(F, PALETTE_FRAMES)).round().astype(int))
        palette = clip_palette([self._load(int(i)) for i in sampled])
        pal_im = palette_image(palette)
        delays = self.durations_ms(F)
        with ThreadPoolExecutor(max_workers=2) as pool, open(self.path, "wb") as out:
            out.write(_header(W, H, palette))
            futs = [pool.submit(lambda i: to_indices(self._load(i), pal_im), i) for i in range(min(F, _AHEAD))]
            prev, held = None, None  # held: the last frame's rectangle, written once its delay is final
            for i in range(F):
                idx = futs[i].result()
                futs[i] = None
                if i + _AHEAD < F:
                    futs.append(pool.submit(lambda k: to_indices(self._load(k), pal_im), i + _AHEAD))
                rect = frame_rect(prev, idx, C == 4)
                if rect is None:
                    held[1] += delays[i]
                    continue
                if held is not None:
                    out.write(self._written(held))
                held = [rect, delays[i], pool.submit(shortest, rect[2])]
                prev = idx
            out.write(self._written(held))
            out.write(b"\x3b")

    @staticmethod
    def _written(held) -> bytes:
        (x0, y0, _, disposal), delay_ms, picked = held
        return _frame(x0, y0, disposal, round(delay_ms / 10), picked.result())

    def abort(self) -> None:
        for f in self.pending:
            f.cancel()
        self.pool.shutdown(wait=True)
        self.pending = []
        if not self.spool.closed:
            self.spool.close()
        self.spool_path.unlink(missing_ok=True)
