"""Hair strands (dynamics.hair_model = "strands"): full gravity with tension along the strand, bending springs
in the parent segment's frame, follow-the-leader inextensibility (springbone.strand_step)."""

import numpy as np

from rig2wave.dynamics.springbone import StrandParams, rest_bias, rest_correction, strand_relax, strand_step
from rig2wave.evaluation.quality import strand_lag

G = np.array([0.0, -9.81, 0.0])
DT = 1 / 120


def strand(rest: np.ndarray, stiffness: float, taper: float = 1.0, drag: float = 2.0, ftl_damp: float = 0.9):
    """StrandParams of one strand rest (D+1, 3), kappa as simulate._strand_params builds it."""
    rest = rest[None].astype(np.float64)
    d = np.diff(rest, axis=1)
    L = np.linalg.norm(d, axis=-1)
    arc = np.concatenate([[0.0], np.cumsum(L[0])[:-1]])[None] / L.sum()
    kappa = stiffness * (1.0 - (1.0 - taper) * arc) / L
    bias, tension = rest_bias(rest, G[None], ftl_damp)
    return rest, StrandParams(d / L[..., None], kappa, bias, G[None], np.array([drag]), L, np.zeros((1, 0)), ftl_damp,
                              tension)


def run(rest, p, root_at, R_at=None, seconds=3.0):
    """Particles (n, D+1, 3) per step with the root at root_at(t) (3,) and the anchor rotated by R_at(t)."""
    X = rest.copy()
    Xp = X.copy()
    corr = rest_correction(p, np.eye(3)[None], DT)
    out = []
    for n in range(1, int(round(seconds / DT)) + 1):
        t = n * DT
        R = np.eye(3) if R_at is None else R_at(t)
        Y, corr = strand_step(X, Xp, corr, (rest[0, 0] + root_at(t))[None], R[None], None, None, p, DT, 15.0)
        X, Xp = Y, X
        out.append(X[0].copy())
    return np.array(out)


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def curved(D=5, L=0.4):
    """A strand leaving the root sideways and curving down (the drawn shape must be the equilibrium)."""
    a = np.linspace(0.2, 1.4, D)  # angle of each segment below the horizontal
    seg = np.stack([np.cos(a), -np.sin(a), 0 * a], 1) * (L / D)
    return np.concatenate([[[0.0, 1.5, 0.0]], 1.5 * np.array([[0, 1, 0]]) * 0 + [0.0, 1.5, 0.0] + np.cumsum(seg, 0)])


def test_drawn_shape_is_the_equilibrium_under_gravity():
    rest, p = strand(curved(), stiffness=12.0, taper=0.5)
    still = run(rest, p, lambda t: np.zeros(3), seconds=2.0)
    assert np.abs(still - rest[0]).max() < 1e-12
    np.testing.assert_allclose(strand_relax(rest, rest[:, 0], np.eye(3)[None], p, None, None), rest, atol=1e-12)
    # the shape is held by the bias, the tension carries gravity's share along the strand: the bias is
    # perpendicular to each segment, and a strand hanging straight down needs none
    u = np.diff(rest[0], axis=0)
    assert np.abs(np.sum(rest_bias(rest, G[None], 0.0)[0][0] * u, -1)).max() < 1e-12
    straight = np.zeros((1, 4, 3))
    straight[0, :, 1] = -np.arange(4) * 0.1
    assert np.abs(rest_bias(straight, G[None], 0.9)[0]).max() < 1e-12


def test_tension_makes_a_pendulum_without_any_stiffness():
    """One segment, no bending stiffness: it swings like a pendulum, period 2 pi sqrt(L / g) (within 3 %), the
    restoring force being gravity through the segment's tension (a held-shape spring without stiffness has
    none)."""
    L = 0.3
    rest, p = strand(np.array([[0.0, 1.0, 0.0], [0.0, 1.0 - L, 0.0]]), stiffness=0.0, drag=0.0)
    X = np.array([[[0.0, 1.0, 0.0], [L * np.sin(0.1), 1.0 - L * np.cos(0.1), 0.0]]])
    Xp = X.copy()
    corr = np.zeros_like(X)
    x = []
    for _ in range(600):
        Y, corr = strand_step(X, Xp, corr, rest[:, 0], np.eye(3)[None], None, None, p, DT, 15.0)
        X, Xp = Y, X
        x.append(X[0, 1, 0])
    crossings = np.nonzero(np.diff(np.sign(x)) != 0)[0]
    period = 2 * np.mean(np.diff(crossings)) * DT
    assert abs(period / (2 * np.pi * np.sqrt(L / 9.81)) - 1) < 0.03, period
    assert np.all(np.abs(np.linalg.norm(np.diff(X, axis=1), axis=-1) - L) < 1e-12)  # inextensible


def test_head_stop_tip_follows_through_after_its_root():
    """The head moves sideways at 1 m/s and stops: the strand trails during the move, swings on past its rest
    position after the stop, its tip later than its first joint (the motion runs down the strand), the tip's
    delay behind its rigid motion is above 2 frames at 30 fps, and it settles."""
    D, L = 5, 0.4
    hang = np.zeros((D + 1, 3))
    hang[:, 1] = 1.5 - np.linspace(0, L, D + 1)
    rest, p = strand(hang, stiffness=12.0, taper=0.5, drag=2.0)
    move = lambda t: np.array([min(t, 0.5), 0.0, 0.0])  # noqa: E731
    X = run(rest, p, move, seconds=4.0)
    t = np.arange(1, len(X) + 1) * DT
    rigid = rest[0][None] + np.array([[[min(s, 0.5), 0, 0]] for s in t])[:, 0][:, None]
    dev = X[:, 1:, 0] - rigid[:, 1:, 0]  # (n, D) ahead of the rigid strand (> 0)
    after = t > 0.5
    peak = np.argmax(dev[after], axis=0)
    assert dev[after][peak[-1], -1] > 0.05  # the tip swings 5 cm+ past the stopped head
    assert peak[-1] > peak[0]  # follow-through: tip after the first joint
    lag = strand_lag(X[::4, None, -1], rigid[::4, None, -1], 30.0)["lag_s"]
    assert lag > 2 / 30.0, lag
    assert np.abs(dev[t > 3.5]).max() < 0.1 * dev[after][peak[-1], -1]  # settled


def test_tilted_head_swings_a_hanging_strand_back_towards_vertical_not_past_it():
    """A strand drawn hanging down, its head tilted 60 degrees and held: gravity (tension) swings it back
    towards vertical against its bending stiffness; it rests between its tilted direction and vertical.
    The spring model's held shape (gravity cancelled in the anchor's frame: -R g) pushes a soft strand on
    past vertical in the same pose."""
    from rig2wave.dynamics.springbone import ChainParams, step

    D, L = 5, 0.3
    hang = np.zeros((D + 1, 3))
    hang[:, 1] = 1.5 - np.linspace(0, L, D + 1)
    tilt = lambda t: rot_z(np.pi / 3 * min(t / 0.5, 1.0))  # noqa: E731  (turns the strand towards +x)
    rest, p = strand(hang, stiffness=6.0, taper=0.5)
    X = run(rest, p, lambda t: np.zeros(3), tilt, seconds=4.0)
    ang = np.degrees(np.arctan2(X[-1, 1:, 0] - X[-1, 0, 0], -(X[-1, 1:, 1] - X[-1, 0, 1])))  # from vertical, +x
    assert np.all(ang > 1.0) and np.all(ang < 60.0), ang
    assert np.abs(X[-1] - X[-2]).max() < 1e-6  # at rest there (m per step)
    reach = np.linalg.norm(rest[:, 1:] - rest[:, :1], axis=-1)
    q = ChainParams(6.0 / reach, G[None], -G[None], np.array([2.0]), p.length, np.zeros((1, 0)))
    Y, Yp = rest.copy(), rest.copy()
    for n in range(1, 481):
        R = tilt(n * DT)
        xhat = (rest[0] - rest[0, 0]) @ R.T + rest[0, 0]
        Y, Yp = step(Y, Yp, xhat[None], R[None], None, None, q, DT, 15.0), Y
    spring = np.degrees(np.arctan2(Y[0, -1, 0] - Y[0, 0, 0], -(Y[0, -1, 1] - Y[0, 0, 1])))
    assert spring < -1.0, spring  # past vertical, to the other side


def test_synthetic_character_with_strands_holds_still_and_moves():
    """simulate_detailed with hair_model="strands": the rest pose is the drawn shape, a held tilted pose does not
    creep after the pre-roll, and a sway moves the hair."""
    import synth
    from rig2wave.dynamics import DynamicsConfig, simulate_detailed

    ch = synth.character()
    cfg = DynamicsConfig(hair_model="strands")
    m = synth.motion(ch.skeleton, "rest", 1.0, 30)
    world, skinned = synth.pose(ch, m)
    r = simulate_detailed(ch, world, skinned, 30, cfg)
    assert r.rig.strand.any() and not r.rig.strand.all()  # hair strands, skirt springs
    np.testing.assert_allclose(r.vertices, skinned, atol=1e-9)
    m.rotations[:, ch.skeleton.index("head")] = synth._rot("z", np.array(0.4))
    m.rotations[:, ch.skeleton.index("spine")] = synth._rot("x", np.array(-0.3))
    world, skinned = synth.pose(ch, m)
    r = simulate_detailed(ch, world, skinned, 30, cfg)
    assert np.abs(r.vertices - r.vertices[:1]).max() < 1e-4
    m = synth.motion(ch.skeleton, "sway", 1.0, 30)
    world, skinned = synth.pose(ch, m)
    r = simulate_detailed(ch, world, skinned, 30, cfg)
    hair = r.rig.strand
    assert np.linalg.norm(r.joints[:, hair, -1] - r.kin_joints[:, hair, -1], axis=-1).max() > 0.02
