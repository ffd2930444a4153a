"""Video files from frame sequences, written atomically: frames stream into a temporary sibling
that is renamed into place on :meth:`VideoWriter.close`; :meth:`VideoWriter.abort` (or an exception
inside ``with``) removes it, so a failure leaves no partial video and keeps an earlier file intact.

The format follows the suffix of ``path`` (dispatch table :data:`FORMATS`):

* ``.mp4``: H.264 (libx264, yuv420p, BT.709 limited range, tagged, :data:`MP4_X264`) through imageio-ffmpeg, streamed;
  odd sizes are padded to even by repeating the last row/column (yuv420p needs even sizes); RGBA is
  composited on white.
* ``.gif``: rig2wave.io.gif: one 255-colour palette for the clip (from evenly sampled frames), frame
  differencing (only the changed rectangle, unchanged pixels transparent), frames spooled to disk
  compressed until the palette is known (memory flat in clip length); RGBA frames keep their transparency
  (alpha < 128 -> the transparent palette index 255); identical consecutive frames stored once.
* no suffix: a folder of ``0000.png`` ... (RGB or RGBA), low compression.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Iterable

import numpy as np

from rig2wave.errors import InputError
from rig2wave.io.files import StagedWriter, commit_beside, temp_dir_beside
from rig2wave.io.png import PngPool, as_rgb


#: RGB -> Y'CbCr with the BT.709 matrix in limited ("tv", 16-235) range, and the stream tagged so (matrix,
#: primaries, transfer, range), so players convert back with the same matrix (untagged H.264 is read as
#: BT.601 by some players and BT.709 by others: shifted colours)
BT709 = ["-vf", "scale=out_color_matrix=bt709:out_range=tv,"
         "setparams=range=tv:color_primaries=bt709:color_trc=bt709:colorspace=bt709"]


#: libx264 settings: the ultrafast preset at CRF 22 on one thread costs about half the CPU of veryfast at CRF 18
#: (char1, 500x500: 4.4 vs 7.8 CPU-ms per frame) for the same look (PSNR to the frames 40.7 vs 39.5 dB,
#: worst frame 39.3 vs 38.6; the 4:2:0 chroma of the coloured lines bounds both) in 2.4x the bytes.
MP4_X264 = ["-crf", "22", "-preset", "ultrafast", "-threads", "1"]


class _Mp4:
    def __init__(self, tmp: Path, fps: float) -> None:
        self.tmp, self.fps, self.gen = tmp, fps, None

    def append(self, frame: np.ndarray) -> None:
        import imageio_ffmpeg

        rgb = as_rgb(frame)
        h, w = rgb.shape[:2]
        if h % 2 or w % 2:
            rgb = np.pad(rgb, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        if self.gen is None:
            self.gen = imageio_ffmpeg.write_frames(
                str(self.tmp), (rgb.shape[1], rgb.shape[0]), fps=self.fps, codec="libx264",
                pix_fmt_out="yuv420p", quality=None, macro_block_size=1, ffmpeg_log_level="error",
                output_params=[*MP4_X264, "-movflags", "+faststart", *BT709])
            self.gen.send(None)
        self.gen.send(np.ascontiguousarray(rgb))

    def finish(self) -> None:
        if self.gen is not None:
            self.gen.close()

    abort = finish


def gif_durations(n: int, fps: float) -> list[int]:
    """Per-frame GIF delays in ms. GIF stores delays in 10 ms units, so a constant delay cannot play
    30 fps (30 ms is 11% fast); the delays alternate so that frame i starts at round(i / fps, 10 ms).
    Viewers clamp delays under 20 ms, so faster clips play at 50 fps at most."""
    starts = np.round(np.arange(n + 1) * 100.0 / fps) * 10  # centisecond grid, in ms
    return [max(20, int(d)) for d in np.diff(starts)]


class _Gif:
    """rig2wave.io.gif.GifWriter: one palette per clip, frame differencing, frames spooled to disk."""

    def __init__(self, tmp: Path, fps: float) -> None:
        from rig2wave.io.gif import GifWriter

        self.writer = GifWriter(tmp, lambda n: gif_durations(n, fps))

    def append(self, frame: np.ndarray) -> None:
        self.writer.append(frame)

    def finish(self) -> None:
        self.writer.finish()

    def abort(self) -> None:
        self.writer.abort()


class _PngFolder:
    def __init__(self, tmp: Path, fps: float) -> None:
        tmp.mkdir()
        self.tmp, self.pool, self.n = tmp, PngPool(), 0

    def append(self, frame: np.ndarray) -> None:
        self.pool.submit(self.tmp / f"{self.n:04d}.png", frame)
        self.n += 1

    def finish(self) -> None:
        self.pool.close()

    def abort(self) -> None:
        self.pool.close(raise_errors=False)


FORMATS = {".mp4": _Mp4, ".gif": _Gif, "": _PngFolder}


class VideoWriter(StagedWriter):
    """Stream (H, W, 3|4) uint8 frames into ``path`` (.mp4, .gif or a folder), atomically."""

    def __init__(self, path: str | os.PathLike, fps: float) -> None:
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in FORMATS:
            raise InputError(f"video '{self.path}': unknown format {suffix!r}; use .mp4, .gif or a folder name")
        if not fps > 0:
            raise InputError(f"video '{self.path}': fps must be positive, got {fps}")
        tmpdir = temp_dir_beside(self.path)  # .NAME.tmp.HOST.PID.*: removed by the next run if this one is killed
        self._tmpdir = tmpdir
        self._tmp = tmpdir / f"video{suffix}"
        self._sink = FORMATS[suffix](self._tmp, fps)
        self.num_frames = 0

    def append(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3|4) uint8 frame; it is encoded asynchronously, so do not modify it afterwards."""
        self._sink.append(np.asarray(frame, np.uint8))
        self.num_frames += 1

    def close(self) -> Path:
        """Finish the file and rename it onto ``path``; an empty sequence is an InputError."""
        try:
            if self.num_frames == 0:
                raise InputError(f"video '{self.path}': no frames to write")
            self._sink.finish()
            commit_beside(self._tmp, self.path, self._tmpdir)
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
        return self.path

    def abort(self) -> None:
        try:
            self._sink.abort()
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)


def write_video(frames: Iterable[np.ndarray], path: str | os.PathLike, fps: float) -> Path:
    """Write (H, W, 3|4) uint8 frames to ``path`` (.mp4 H.264, .gif, or a folder of PNGs), atomically."""
    with VideoWriter(path, fps) as w:
        for f in frames:
            w.append(f)
    return Path(path)
