"""FrameSpool: frames appended in order come back by index and slice, from a file that has no name."""

from __future__ import annotations

import os

import numpy as np
import pytest

from rig2wave.io.spool import FrameSpool


def test_frames_come_back_by_index_and_slice_and_leave_no_file(tmp_path):
    x = np.random.default_rng(0).normal(size=(23, 4, 3))
    sp = FrameSpool((4, 3), np.float64, dir=tmp_path)
    for a in range(0, 23, 5):
        sp.append(x[a:a + 5])
    assert sp.shape == (23, 4, 3) and len(sp) == 23 and sp.ndim == 3
    assert os.listdir(tmp_path) == []  # the file has no name: nothing to leave behind
    assert np.array_equal(np.asarray(sp), x)
    for key in (0, 22, -1, -23, slice(3, 9), slice(20, 40), slice(5, 5), slice(None, None, 4), slice(19, 2, -3),
                (slice(2, 7), 1), (4, slice(None), 2)):
        assert np.array_equal(sp[key], x[key]), key
    got = sp[2:4]
    got[:] = 0.0  # a fresh, writable copy
    assert np.array_equal(sp[2:4], x[2:4])
    with pytest.raises(IndexError):
        sp[23]
    with pytest.raises(ValueError):
        sp.append(np.zeros((1, 3, 4)))
    sp.close()
