"""Window index math and streaming overlap averaging."""

from __future__ import annotations

import numpy as np
import pytest

from rig2wave.diffusion.windows import OverlapAverager, plan_windows
from rig2wave.errors import ConfigError


def test_plan_windows():
    assert plan_windows(5, 16, 4) == [(0, 5)]
    assert plan_windows(16, 16, 4) == [(0, 16)]
    assert plan_windows(28, 16, 4) == [(0, 16), (12, 28)]
    assert plan_windows(30, 16, 4) == [(0, 16), (12, 28), (14, 30)]  # last shifted back to end at 30
    assert plan_windows(10, 4, 0) == [(0, 4), (4, 8), (6, 10)]
    for n in range(1, 60):
        for ctx, ov in ((4, 1), (8, 3), (16, 4), (5, 4)):
            w = plan_windows(n, ctx, ov)
            assert w[0][0] == 0 and w[-1][1] == n
            assert all(b - a == min(ctx, n) for a, b in w)
            assert all(w[k + 1][0] - w[k][0] >= 1 for k in range(len(w) - 1))
            assert all(w[k + 1][0] <= w[k][1] - min(ov, ctx) for k in range(len(w) - 1) if w[k + 1][1] < n)
            assert set().union(*[set(range(a, b)) for a, b in w]) == set(range(n))
    for bad in ((10, 4, 4), (10, 0, 0), (10, 4, -1), (0, 4, 1)):
        with pytest.raises(ConfigError):
            plan_windows(*bad)


def test_overlap_averager_means_and_streams():
    n, ctx, ov = 11, 4, 1
    windows = plan_windows(n, ctx, ov)
    values = {}  # frame -> list of contributions
    avg = OverlapAverager()
    released = []
    for k, (a, b) in enumerate(windows):
        items = [np.full(2, 10.0 * k + f) for f in range(a, b)]
        for f, it in zip(range(a, b), items):
            values.setdefault(f, []).append(it)
        nxt = windows[k + 1][0] if k + 1 < len(windows) else None
        released += avg.add(a, items, nxt)
        assert avg.pending <= ctx  # memory bounded by one window
    assert [f for f, _ in released] == list(range(n))
    for f, mean in released:
        assert np.allclose(mean, np.mean(values[f], axis=0))
    assert np.allclose(dict(released)[7], (10 * 2 + 7 + 10 * 3 + 7) / 2)  # frames 7..9 in windows 2 and 3
    assert avg.pending == 0


def test_select_frames_released_rule():
    from rig2wave.diffusion.windows import select_frames

    assert select_frames(10) == list(range(10))
    assert select_frames(10, 3) == [0, 3, 6, 9]
    # released loader: 32 frames every 2nd when the animation covers 2*31+1 = 63 frames ...
    assert select_frames(100, 2, 32) == list(range(0, 63, 2))
    assert select_frames(63, 2, 32) == list(range(0, 63, 2))
    # ... else the stride shrinks to fit (and frames past the end are not padded)
    assert select_frames(62, 2, 32) == list(range(32))
    assert select_frames(20, 2, 32) == list(range(20))
    assert select_frames(94, 4, 32) == list(range(0, 94, 3))[:32]
    assert select_frames(5, 1, 1) == [0]
    with pytest.raises(ConfigError):
        select_frames(5, 0)
    with pytest.raises(ConfigError):
        select_frames(0, 1)
