"""Spring model: exact droop, lag and settling after a sudden stop, stability."""

import numpy as np
import pytest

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


def strand_after_stop(prm, L=0.4, D=5, fps=120.0, dt=1 / 120, speed=1.0, t_stop=0.5, seconds=4.0):
    """A hanging strand of D segments (total length L) with the resolved region parameters ``prm``
    (springs from simulate.spring_constants, shape held); its root moves at ``speed`` m/s along +x and
    stops at ``t_stop``. Returns the times (n,) s and the x deviation (n, D) of particles 1..D from
    their rigid positions (metres), one sample per step."""
    from rig2wave.dynamics.simulate import spring_constants

    g = np.asarray(prm.gravity, float)
    rest = np.zeros((1, D + 1, 3))
    rest[0, :, 1] = 1.0 - np.linspace(0.0, L, D + 1)
    reach = np.linalg.norm(rest[:, 1:] - rest[:, :1], axis=-1)
    p = ChainParams(spring_constants(reach, prm.stiffness, prm.taper), g[None], (-g if prm.hold_shape else 0 * g)[None],
                    np.array([prm.drag]), np.full((1, D), L / D), np.zeros((1, 0)))
    X = rest.copy()
    Xp = X.copy()
    t, dev = [], []
    for n in range(1, int(seconds / dt) + 1):
        xhat = rest + np.array([speed * min(n * dt, t_stop), 0.0, 0.0])
        X, Xp = step(X, Xp, xhat, np.eye(3)[None], None, None, p, dt, 15.0), X
        t.append(n * dt)
        dev.append(X[0, 1:, 0] - xhat[0, 1:, 0])
    return np.array(t), np.array(dev)


@pytest.mark.parametrize("model, seconds", [("springs", 4.0), ("hang", 9.0)])
def test_soft_hair_strand_follows_through_overshoots_and_settles(model, seconds):
    """The soft hair preset: after the head stops, the strand keeps swinging forward, its tip later than its
    first joint (the motion runs down the strand), swings back past its rest position (damping below
    critical), and settles (the springs' within 3.5 s, the softer "hang" hair, drag 0.8/s, within 8.5 s)."""
    from rig2wave.dynamics.config import DynamicsConfig

    prm = DynamicsConfig(hair_model=model).params("hair")
    t, dev = strand_after_stop(prm, seconds=seconds)
    after = t > 0.5
    ta, da = t[after], dev[after]
    peak = np.argmax(da, axis=0)  # forward swing of each particle after the stop (dev > 0: ahead)
    assert da[peak[-1], -1] > 0.02  # the tip swings 2 cm+ past the stopped head
    assert ta[peak[-1]] > ta[peak[0]]  # follow-through: the tip peaks after the first joint
    assert ta[peak[-1]] - 0.5 > 0.1  # and a visible time after the stop
    back = da[peak[-1]:, -1].min()
    assert back < -0.1 * da[peak[-1], -1]  # overshoot: it swings back beyond the rest position
    assert np.abs(da[ta > ta[-1] - 0.5, -1]).max() < 0.05 * da[peak[-1], -1]  # settled by the end


def test_taper_softens_the_tip_and_raises_its_lag():
    """A strand whose restoring acceleration falls towards the tip (taper < 1) lags more at the tip than a
    uniform one of the same root stiffness, and its held rest shape is unchanged (hold_shape)."""
    from rig2wave.dynamics.config import ResolvedParams
    from rig2wave.dynamics.simulate import spring_constants

    K = spring_constants(np.array([[0.1, 0.2, 0.4]]), 12.0, 0.5)
    np.testing.assert_allclose(K, [[12.0 * 0.875 / 0.1, 12.0 * 0.75 / 0.2, 12.0 * 0.5 / 0.4]])
    lag = {}
    for taper in (1.0, 0.5):
        prm = ResolvedParams(12.0, 3.0, (0.0, -9.81, 0.0), 0.015, True, taper)
        t, dev = strand_after_stop(prm, seconds=2.0)
        after = t > 0.5
        lag[taper] = t[after][np.argmax(dev[after, -1])] - 0.5
        _, still = strand_after_stop(prm, speed=0.0, seconds=0.5)
        assert np.abs(still).max() < 1e-12  # held still, the drawn shape is the equilibrium
    assert lag[0.5] > lag[1.0] + 0.02, lag


def test_strand_pushed_towards_its_root_bends_whole_instead_of_folding():
    """A held-shape strand whose root accelerates downwards at 2 g (the head landing a jump pushes the hair
    towards it: the shape-holding springs carry no tension) folds into a zigzag when free; with the hair
    kind's bend_min and reach_min it keeps every other joint and every joint's root distance."""
    from rig2wave.dynamics.config import BEND_MIN, REACH_MIN

    g = np.array([0.0, -9.81, 0.0])
    D, L = 5, 0.08
    rest = np.zeros((1, D + 1, 3))
    rest[0, :, 1] = -np.arange(D + 1) * L
    rest[0, :, 0] = 0.002 * np.arange(D + 1) ** 2  # a slight curve, so the compression buckles it
    reach = np.linalg.norm(rest[:, 1:] - rest[:, :1], axis=-1)
    skip = np.linalg.norm(rest[:, 2:] - rest[:, :-2], axis=-1)
    out = {}
    for name, bend, tether in (("free", np.zeros((0, 0)), np.zeros((0, 0))),
                               ("hair", BEND_MIN["hair"] * skip, REACH_MIN["hair"] * reach)):
        p = ChainParams(np.full((1, D), 12.0) / reach, g[None], -g[None], np.array([2.0]), np.full((1, D), L),
                        np.zeros((1, 0)), bend_min=bend, reach_min=tether)
        X = rest.copy()
        Xp = X.copy()
        dt = 1 / 120
        worst_reach, worst_skip = np.inf, np.inf
        for n in range(1, 60):
            y = -0.5 * 19.62 * (n * dt) ** 2
            xhat = rest + np.array([0.0, y, 0.0])
            X, Xp = step(X, Xp, xhat, np.eye(3)[None], None, None, p, dt, 15.0), X
            worst_reach = min(worst_reach, (np.linalg.norm(X[:, 1:] - X[:, :1], axis=-1) / reach).min())
            worst_skip = min(worst_skip, (np.linalg.norm(X[:, 2:] - X[:, :-2], axis=-1) / skip).min())
        out[name] = (worst_reach, worst_skip)
    assert out["free"][0] < 0.6 and out["free"][1] < 0.6, out  # free: the strand crumples
    assert out["hair"][0] >= REACH_MIN["hair"] - 0.02 and out["hair"][1] >= BEND_MIN["hair"] - 0.02, out
