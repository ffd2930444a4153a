"""Hair model "hang" (opt-in, DynamicsConfig.hair_model): spring chains whose drawn shape is held against gravity only by the share
their springs can carry (springbone.hang_share), with the softer HANG_PRESETS."""

import numpy as np
import pytest

from rig2wave.dynamics.springbone import ChainParams, hang_share, step

G = np.array([0.0, -9.81, 0.0])
DT = 1 / 120


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_hang_share_is_what_the_spring_cannot_hold():
    K = np.array([[0.5, 2.0, 9.81, 20.0]])  # 1/s^2 at 1 m: restoring accelerations s_j = K_j R_j
    w = hang_share(K, np.ones((1, 4)), G[None])
    np.testing.assert_allclose(w, [[1 - 0.5 / 9.81, 1 - 2.0 / 9.81, 0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(hang_share(K / 2, 2 * np.ones((1, 4)), G[None]), w, atol=1e-12)  # s = K R


def tilted(hang: bool, stiffness: float = 2.0, taper: float = 0.4, seconds: float = 6.0):
    """A 5-segment strand drawn hanging straight down, its anchor turned 60 degrees about z (towards +x) over
    0.5 s and held; returns the last two steps' particles (2, 6, 3) and the rest strand."""
    D, L = 5, 0.3
    rest = np.zeros((1, D + 1, 3))
    rest[0, :, 1] = 1.5 - np.linspace(0, L, D + 1)
    reach = np.linalg.norm(rest[:, 1:] - rest[:, :1], axis=-1)
    K = stiffness * (1.0 - (1.0 - taper) * reach / reach.max()) / reach
    q = ChainParams(K, G[None], -G[None], np.array([2.0]), np.full((1, D), L / D), np.zeros((1, 0)),
                    hang=hang_share(K, reach, G[None]) if hang else np.zeros((0, 0)))
    Y, Yp = rest.copy(), rest.copy()
    for n in range(1, int(seconds / DT) + 1):
        R = rot_z(np.pi / 3 * min(n * DT / 0.5, 1.0))
        xhat = (rest[0] - rest[0, 0]) @ R.T + rest[0, 0]
        Y, Yp = step(Y, Yp, xhat[None], R[None], None, None, q, DT, 15.0), Y
    return np.stack([Yp[0], Y[0]]), rest[0]


def test_tilted_head_swings_soft_hair_back_towards_vertical_not_past_it():
    """Soft hair (2 m/s^2) under a 60 degree head tilt: with "hang" the strand comes to rest hanging straight
    down again (exactly: x_j = x_root + R_j g / |g| is the equilibrium of the spring to x^_j and the uncancelled
    (s_j / |g|)(g - R g)), not past it; the springs' anchor-frame cancelling of gravity (-R g) pushes the same
    strand far past vertical."""
    X, _ = tilted(True)
    ang = np.degrees(np.arctan2(X[-1, 1:, 0] - X[-1, 0, 0], -(X[-1, 1:, 1] - X[-1, 0, 1])))  # from vertical, +x
    assert np.all(np.abs(ang) < 0.5), ang
    assert np.abs(X[1] - X[0]).max() < 1e-6  # at rest there
    old, _ = tilted(False)
    ang_old = np.degrees(np.arctan2(old[-1, -1, 0] - old[-1, 0, 0], -(old[-1, -1, 1] - old[-1, 0, 1])))
    assert ang_old < -20.0, ang_old


def test_stiff_hair_is_the_springs_anchor_frame_holding_exactly():
    """Where the spring can carry all of gravity (s_j >= |g|) the hang share is 0 and the step is the springs'."""
    a, _ = tilted(True, stiffness=12.0, taper=1.0, seconds=1.0)
    b, _ = tilted(False, stiffness=12.0, taper=1.0, seconds=1.0)
    np.testing.assert_array_equal(a, b)


def test_hang_takes_its_own_hair_presets_and_the_springs_stay_the_default():
    from rig2wave.dynamics.config import HANG_PRESETS, PRESETS, DynamicsConfig

    assert DynamicsConfig().hair_model == "springs"
    assert DynamicsConfig().params("hair") == PRESETS["soft"]["hair"]
    assert DynamicsConfig(hair_model="hang").params("hair") == HANG_PRESETS["soft"]
    assert DynamicsConfig(hair_model="hang").params("skirt") == PRESETS["soft"]["skirt"]  # cloth unchanged


@pytest.fixture(scope="module")
def bob_jumping_jacks(shared_data, tmp_path_factory):
    """bob_dress_thick (the generated test set: a bob, not tuned on) and its skinned jumping jacks, 72 frames."""
    from rig2wave.animate import AnimateConfig, load_motion
    from rig2wave.assets.testset import SPECS, write_character
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.domain import forward_kinematics, skinning_transforms
    from rig2wave.drawing import DrawingConfig
    from rig2wave.motion.config import MotionConfig
    from rig2wave.render.skinning import lbs

    spec = next(s for s in SPECS if s.name == "bob_dress_thick")
    files = write_character(spec, tmp_path_factory.mktemp("bob"), 0)
    ch = build_character(BuildConfig(drawing=DrawingConfig(
        image=str(files["drawing"]), mask=str(files["mask"]), joints=str(files["joints"]),
        **{k: str(files[k]) for k in ("hair_front", "sdi_front", "sdi_back") if k in files})))
    m = load_motion(str(shared_data / "bvh" / "cmu1" / "jumping_jacks.bvh"), ch,
                    AnimateConfig(motion=MotionConfig(end=72, fps=30.0)))
    world = forward_kinematics(ch.skeleton, m)
    kin = lbs(ch.mesh.vertices, ch.skin_joints, ch.skin_weights, skinning_transforms(ch.skeleton, world))
    return ch, world, kin, m.fps


def hair_figures(ch, world, kin, fps, model):
    """bench_quality's hair_amp (px at 384), tip_lag (s) and hair_fold (jumping jacks) for one hair model."""
    from rig2wave.dynamics import DynamicsConfig, simulate_detailed
    from rig2wave.evaluation import quality as Q
    from rig2wave.render.camera import Camera

    res = simulate_detailed(ch, world, kin, fps, DynamicsConfig(hair_model=model))
    cam = Camera.fit(384, 384, ch.mesh.vertices, kin[::4].reshape(-1, 3), num_frames=len(kin))
    amp = Q.amplitude_lag(res.vertices, kin, np.where(ch.mesh.part == 1, res.weight, 0.0), fps,
                          cam.height / cam.view_height)["amplitude_px"]
    hair = np.array([res.rig.regions[int(r)].kind == "hair" for r in res.rig.chains.region], bool)
    lag = Q.strand_lag(res.joints[:, hair, -1], res.kin_joints[:, hair, -1], fps)["lag_s"]
    return amp, lag, Q.strand_fold(res.joints[:, hair], res.kin_joints[:, hair])


def test_hair_bounces_and_lags_more_than_the_springs_and_stays_whole(bob_jumping_jacks):
    """Floors from bench_quality (jumping jacks, 384 px): "hang" hair moves more and trails its root
    longer than the springs did (hair_amp 11.4 px, tip_lag 0.054 s; 11.7 / 0.043 when issue 11 was filed),
    without folding (the zigzags of then took hair_fold to 0.05-0.46)."""
    amp, lag, fold = hair_figures(*bob_jumping_jacks, "hang")
    old_amp, old_lag, _ = hair_figures(*bob_jumping_jacks, "springs")
    assert amp >= 14.0 and amp > 1.25 * old_amp, (amp, old_amp)
    assert lag >= 0.09 and lag > 1.5 * old_lag, (lag, old_lag)
    assert fold >= 0.7, fold
