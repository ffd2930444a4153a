"""Long videos: overlapping windows of frames, processed one after the other (paper, Implementation
Details; the released code's "long" entrance).

Windows hold ``context`` frames and advance by ``context - overlap``; the last window is shifted back so
that it ends exactly at the last frame (its overlap with the previous one may then be larger). Each window
runs the whole SDI sampler. The final clean latents of frames covered by several windows are averaged
(sum / count). :class:`OverlapAverager` does this while streaming: a frame is handed out as soon as no later
window can cover it, so memory holds at most one window's latents whatever the video length.
"""

from __future__ import annotations

from rig2wave.errors import ConfigError


def plan_windows(num_frames: int, context: int, overlap: int) -> list[tuple[int, int]]:
    """[(start, stop), ...] half-open frame ranges covering ``range(num_frames)``.

    >>> plan_windows(10, 4, 1)
    [(0, 4), (3, 7), (6, 10)]
    >>> plan_windows(11, 4, 1)
    [(0, 4), (3, 7), (6, 10), (7, 11)]
    """
    if num_frames < 1:
        raise ConfigError(f"the animation has {num_frames} frames; nothing to refine")
    if context < 1:
        raise ConfigError(f"refine.context = {context} must be at least 1 frame")
    if not 0 <= overlap < context:
        raise ConfigError(f"refine.overlap = {overlap} must be in [0, context - 1 = {context - 1}]")
    if num_frames <= context:
        return [(0, num_frames)]
    stride = context - overlap
    windows = []
    start = 0
    while start + context < num_frames:
        windows.append((start, start + context))
        start += stride
    windows.append((num_frames - context, num_frames))
    return windows


def select_frames(num_frames: int, frame_interval: int = 1, max_frames: int | None = None) -> list[int]:
    """The guidance frames that are refined, in order: every ``frame_interval``-th frame from frame 0.

    With ``max_frames`` the released loader's rule applies: take ``max_frames`` frames
    ``0, s, 2s, ...`` with ``s = frame_interval``; when the animation is shorter than that span
    (``num_frames < s (max_frames - 1) + 1``) the stride becomes ``max((num_frames - 1) // (max_frames - 1), 1)``
    and only frames that exist are taken (the released code zero-pads the rest; we do not).

    >>> select_frames(10, 2)
    [0, 2, 4, 6, 8]
    >>> select_frames(100, 2, 4)
    [0, 2, 4, 6]
    >>> select_frames(5, 2, 4)
    [0, 1, 2, 3]
    """
    if num_frames < 1:
        raise ConfigError(f"the animation has {num_frames} frames; nothing to refine")
    if frame_interval < 1:
        raise ConfigError(f"refine.frame_interval = {frame_interval} must be at least 1")
    if max_frames is None:
        return list(range(0, num_frames, frame_interval))
    if max_frames < 1:
        raise ConfigError(f"refine.max_frames = {max_frames} must be at least 1")
    if max_frames == 1:
        return [0]
    stride = frame_interval
    if num_frames < stride * (max_frames - 1) + 1:
        stride = max((num_frames - 1) // (max_frames - 1), 1)
    return [i for i in range(0, stride * max_frames, stride) if i < num_frames][:max_frames]


class OverlapAverager:
    """Average per-frame items (latents) over overlapping windows and release finished frames in order.

    ``add(start, items, next_start)`` takes the window's items for frames ``start, start+1, ...`` and the
    start of the next window (None for the last); it returns ``(frame, mean_item)`` for every frame before
    ``next_start``. Items must support ``+`` and ``/ int`` (torch tensors, numpy arrays).
    """

    def __init__(self) -> None:
        self._sum: dict[int, object] = {}
        self._count: dict[int, int] = {}
        self._next = 0

    def add(self, start: int, items, next_start: int | None) -> list[tuple[int, object]]:
        if start > self._next:
            raise ValueError(f"window starting at {start} leaves frames {self._next}..{start - 1} uncovered")
        for k, item in enumerate(items):
            f = start + k
            if f < self._next:
                raise ValueError(f"frame {f} was already released")
            if f in self._sum:
                self._sum[f] = self._sum[f] + item
                self._count[f] += 1
            else:
                self._sum[f] = item
                self._count[f] = 1
        stop = start + len(items) if next_start is None else next_start
        done = [(f, self._sum.pop(f) / self._count.pop(f)) for f in range(self._next, stop)]
        self._next = stop
        return done

    @property
    def pending(self) -> int:
        """Frames held back for averaging with a later window."""
        return len(self._sum)
