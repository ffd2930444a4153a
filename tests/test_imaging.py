import cv2
import numpy as np

from rig2wave.imaging import precise_distance


def test_precise_distance_is_exact_and_leaves_the_thread_setting_alone():
    m = np.ones((7, 9), np.uint8)
    m[3, 4] = 0
    n = cv2.getNumThreads()
    d = precise_distance(m)
    yy, xx = np.mgrid[:7, :9]
    assert d.dtype == np.float32 and np.allclose(d, np.hypot(yy - 3, xx - 4), atol=1e-5)
    assert cv2.getNumThreads() == n


def test_precise_distance_does_not_depend_on_opencv_threads():
    rng = np.random.default_rng(0)
    m = (rng.random((400, 300)) > 0.002).astype(np.uint8)
    n = cv2.getNumThreads()
    try:
        cv2.setNumThreads(4)
        many = precise_distance(m)
        cv2.setNumThreads(1)
        one = precise_distance(m)
    finally:
        cv2.setNumThreads(n)
    assert np.array_equal(many, one)
