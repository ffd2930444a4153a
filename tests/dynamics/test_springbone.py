"""Spring model: exact droop, lag and settling after a sudden stop, stability."""

import numpy as np

from rig2wave.dynamics.springbone import ChainParams, relax, step


def one_segment(stiffness, drag=6.0, hold=False, L=0.1):
    g = np.array([0.0, -9.81, 0.0])
    return ChainParams(K=np.array([[stiffness / L]]), gravity=g[None], hold=(-g if hold else 0 * g)[None],
                       drag=np.array([drag]), length=np.array([[L]]), collide_radius=np.zeros((1, 0)))


def run_static(p, steps=1200, dt=1 / 120):
    L = p.length[0, 0]
    xhat = np.array([[[0, 1, 0], [L, 1, 0]]], float)  # horizontal rest direction +x
    R = np.eye(3)[None]
    X = xhat.copy()
    Xp = X.copy()
    for _ in range(steps):
        X, Xp = step(X, Xp, xhat, R, None, None, p, dt, 15.0), X
    return X


def test_horizontal_chain_droops_by_atan_g_over_stiffness():
    # equilibrium of a segment: tangential balance (stiffness/L) * L sin(theta) = |g| cos(theta)
    for s in (9.81, 20.0, 40.0):
        X = run_static(one_segment(s))
        d = X[0, 1] - X[0, 0]
        droop = np.degrees(np.arctan2(-d[1], d[0]))
        assert abs(droop - np.degrees(np.arctan(9.81 / s))) < 1.0, (s, droop)
        # the quasi-static solver finds the same equilibrium
        L = 0.1
        xhat = np.array([[[0, 1, 0], [L, 1, 0]]], float)
        Y = relax(xhat, xhat, np.eye(3)[None], one_segment(s), None, None)
        np.testing.assert_allclose(Y[0, 1], X[0, 1], atol=2e-4)


def test_hold_shape_keeps_rest_direction():
    X = run_static(one_segment(20.0, hold=True))
    np.testing.assert_allclose(X[0, 1], [0.1, 1.0, 0.0], atol=1e-9)


def pendulum_after_stop(drag, stiffness=20.0, L=0.2, fps=30.0, dt=1 / 120):
    """A hanging segment whose root moves at 1 m/s along +x and stops at t = 0.5 s: tip angle per frame."""
    g = np.array([0.0, -9.81, 0.0])
    p = ChainParams(np.array([[stiffness / L]]), g[None], -g[None], np.array([drag]), np.array([[L]]),
                    np.zeros((1, 0)))
    n_frames = int(4 * fps)
    steps_per_frame = int(round(1 / (fps * dt)))
    X = np.array([[[0, 1, 0], [0, 1 - L, 0]]], float)
    Xp = X.copy()
    angle = []
    n = 0
    for f in range(n_frames):
        for _ in range(steps_per_frame if f else 0):
            n += 1
            x = min(n * dt, 0.5)
            xhat = np.array([[[x, 1, 0], [x, 1 - L, 0]]])
            X, Xp = step(X, Xp, xhat, np.eye(3)[None], None, None, p, dt, 15.0), X
        d = X[0, 1] - X[0, 0]
        angle.append(np.degrees(np.arctan2(d[0], -d[1])))
    return np.array(angle)


def test_sudden_stop_tip_lags_and_settles():
    fps, drag = 30.0, 3.0
    a = pendulum_after_stop(drag, fps=fps)
    stop = int(0.5 * fps)
    after = np.abs(a[stop:])
    peak_at = int(np.argmax(after))
    assert peak_at > 0  # the tip keeps swinging forward after the body stopped: lag > 0 frames
    assert after[peak_at] > 5.0  # degrees
    # envelope exp(-drag t / 2): 5 % of the peak after 2 ln(20) / drag seconds (+ one half period)
    predicted = (2 * np.log(20) / drag + 0.5 * 2 * np.pi / np.sqrt(20.0 / 0.2)) * fps
    band = 0.05 * after[peak_at]
    settled = peak_at + int(np.argmax(np.all(np.lib.stride_tricks.sliding_window_view(
        after[peak_at:], 10) < band, axis=1)))
    assert after[peak_at:][settled - peak_at:].max() < band
    assert (settled - peak_at) <= 1.3 * predicted, (settled - peak_at, predicted)


def test_frequency_matches_pendulum_in_stiffness_field():
    # small oscillations of a held-shape segment: omega = sqrt(stiffness / L)
    fps = 120.0
    a = pendulum_after_stop(0.0, stiffness=20.0, L=0.2, fps=fps)
    after = a[int(0.5 * fps) + 5:]
    crossings = np.nonzero(np.diff(np.sign(after)) != 0)[0]
    period = 2 * np.mean(np.diff(crossings)) / fps
    assert abs(period - 2 * np.pi / np.sqrt(20.0 / 0.2)) / period < 0.1


def test_large_steps_and_teleports_stay_finite():
    rng = np.random.default_rng(0)
    g = np.array([0.0, -9.81, 0.0])
    C, D, L = 8, 5, 0.05
    p = ChainParams(np.full((C, D), 12.0 / 0.15), np.tile(g, (C, 1)), np.tile(-g, (C, 1)), np.full(C, 3.0),
                    np.full((C, D), L), np.zeros((C, 0)))
    rest = np.zeros((C, D + 1, 3))
    rest[:, :, 1] = -np.arange(D + 1) * L
    X = rest.copy()
    Xp = X.copy()
    for n in range(300):
        xhat = rest + rng.uniform(-2, 2, (C, 1, 3))  # the root teleports every step
        X, Xp = step(X, Xp, xhat, np.eye(3)[None].repeat(C, 0), None, None, p, 1 / 30, 15.0), X
        assert np.isfinite(X).all()
        seg = np.linalg.norm(np.diff(X, axis=1), axis=-1)
        assert np.all(np.abs(seg / L - 1) <= 0.1 + 1e-9)
