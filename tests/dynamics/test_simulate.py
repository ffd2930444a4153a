"""simulate() on a synthetic character: exactness outside regions, static poses, frame-rate
independence, collisions, regions and their suggestion, stability."""

import numpy as np
import pytest

from rig2wave.config import from_dict
from rig2wave.dynamics import DynamicsConfig, simulate, simulate_detailed
from rig2wave.dynamics.config import HANG_PRESETS
from rig2wave.dynamics.chains import point_segment_distance
from rig2wave.dynamics.metrics import secondary_motion
from rig2wave.errors import ConfigError, InputError

import synth


@pytest.fixture(scope="module")
def ch():
    return synth.character()


def run(ch, kind, seconds=1.0, fps=30.0, **cfg):
    m = synth.motion(ch.skeleton, kind, seconds, fps)
    world, skinned = synth.pose(ch, m)
    return skinned, simulate_detailed(ch, world, skinned, fps, DynamicsConfig(**cfg))


def test_off_returns_input_exactly(ch):
    m = synth.motion(ch.skeleton, "sway", 0.3, 30)
    world, skinned = synth.pose(ch, m)
    out = simulate(ch, world, skinned, 30, DynamicsConfig(mode="off"))
    assert out is skinned


def test_outside_regions_bit_for_bit_and_motion_inside(ch):
    skinned, r = run(ch, "sway")
    rigid = r.weight == 0
    assert rigid.any() and (~rigid).any()
    assert np.array_equal(r.vertices[:, rigid], skinned[:, rigid])
    sm = secondary_motion(r.vertices, skinned, r.weight, px_per_m=300.0)
    assert sm["leak_max_m"] == 0.0
    assert sm["mean_px"] > 2.0  # the hair and skirt really move


def test_static_rest_pose_has_no_motion(ch):
    skinned, r = run(ch, "rest", 2.0)
    np.testing.assert_allclose(r.vertices, skinned, atol=1e-9)


def test_static_held_pose_has_no_motion_after_preroll(ch):
    m = synth.motion(ch.skeleton, "rest", 2.0, 30)
    m.rotations[:, ch.skeleton.index("head")] = synth._rot("z", np.array(0.4))
    m.rotations[:, ch.skeleton.index("spine")] = synth._rot("x", np.array(-0.3))  # no body contact
    world, skinned = synth.pose(ch, m)
    r = simulate_detailed(ch, world, skinned, 30, DynamicsConfig())
    moved = np.abs(r.vertices - r.vertices[:1]).max()
    assert moved < 1e-4, moved  # metres, over 2 s
    # the pose does deform the hair (gravity acts on the tilted head), only it does not move
    assert np.abs(r.vertices[0] - skinned[0]).max() > 1e-3


def test_30_and_60_fps_agree(ch):
    seconds = 1.5
    out = {}
    for fps in (30.0, 60.0):
        skinned, r = run(ch, "sway", seconds, fps)
        out[fps] = (r.vertices - skinned)[:, r.weight > 0]
    a, b = out[30.0], out[60.0][::2]
    rel = np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(a ** 2))
    assert rel < 0.05, rel


def test_sdi_regions_replace_suggestions():
    ch = synth.character(sdi=True)
    skinned, r = run(ch, "sway", 0.5)
    assert [x["name"] for x in r.report["regions"]] == ["sdi_hair_0"]
    assert r.report["suggested"] is False
    # only SDI-painted hair (and its feathered border) moves; the skirt stays rigid
    assert np.all(r.weight[ch.mesh.part == 0] == 0)
    assert np.all(r.weight[ch.sdi_weight == 0] <= 1.0)
    assert np.array_equal(r.vertices[:, r.weight == 0], skinned[:, r.weight == 0])


def test_suggestions_reported(ch):
    _, r = run(ch, "rest", 0.2)
    assert r.report["suggested"] is True
    assert {x["name"] for x in r.report["regions"]} == {"hair", "skirt"}
    assert any("suggested" in n for n in r.report["notes"])
    plain = synth.character(skirt=False)
    _, r2 = run(plain, "rest", 0.2)
    assert [x["name"] for x in r2.report["regions"]] == ["hair"]  # two legs are not a skirt


def test_mode_on_without_region_is_a_clear_error():
    bare = synth.character(skirt=False, hair=False)
    m = synth.motion(bare.skeleton, "rest", 0.2, 30)
    world, skinned = synth.pose(bare, m)
    with pytest.raises(ConfigError, match="no dynamic region"):
        simulate(bare, world, skinned, 30, DynamicsConfig(mode="on"))
    out = simulate(bare, world, skinned, 30, DynamicsConfig(mode="auto"))
    assert np.array_equal(out, skinned)


def hair_penetration(ch, r, verts, only=None, per_vertex=False):
    """Largest depth (m) of a hair vertex (among ``only``) inside the hair's body capsules, all frames
    (per_vertex: (n,) the largest depth of each)."""
    from rig2wave.dynamics.simulate import build_rig

    rig = build_rig(ch, DynamicsConfig())
    i = [k for k, reg in enumerate(rig.regions) if reg.kind == "hair"][0]
    rad = rig.vertex_radius[i]
    hair = (ch.mesh.part == 1) & (True if only is None else only)
    world_pos = r  # (F, J, 3)
    A, B = rig.capsules.endpoints(world_pos)
    d, _ = point_segment_distance(verts[:, hair, None, :].astype(np.float64), A[:, None], B[:, None])
    depth = (rad[None, None] - d).max(axis=(0, 2))
    return depth if per_vertex else float(depth.max())


@pytest.mark.parametrize("kind", ["bow", "spin", "violent"])
def test_no_hair_vertex_inside_the_body(ch, kind):
    m = synth.motion(ch.skeleton, kind, 1.0, 30)
    world, skinned = synth.pose(ch, m)
    r = simulate_detailed(ch, world, skinned, 30, DynamicsConfig(preset="soft"))
    if kind != "violent":
        assert hair_penetration(ch, world[..., :3, 3], r.vertices) <= 1e-3
    else:  # random per-frame head/spine rotations make plain skinning penetrate: never deeper than it
        dyn = hair_penetration(ch, world[..., :3, 3], r.vertices, r.weight > 0, per_vertex=True)
        kin = hair_penetration(ch, world[..., :3, 3], skinned, r.weight > 0, per_vertex=True)
        assert np.all(dyn <= np.maximum(kin, 0.0) + 1e-3)


def test_violent_motion_and_coarse_frames_stay_finite(ch):
    for fps in (4.0, 30.0):
        skinned, r = run(ch, "violent", 2.0, fps, time_step=1 / 30)
        assert np.isfinite(r.vertices).all()
        # a region vertex never leaves its chain's reach: displacement below the chains' length
        reach = np.linalg.norm(r.kin_joints[0, :, -1] - r.kin_joints[0, :, 0], axis=-1).max() * 2.2
        assert np.linalg.norm(r.vertices - skinned, axis=-1).max() < reach


def test_config_validation():
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(DynamicsConfig, {"stifness": 3})
    with pytest.raises(ConfigError, match="preset"):
        from_dict(DynamicsConfig, {"preset": "floppy"})
    cfg = from_dict(DynamicsConfig, {"preset": "bouncy", "hair": {"stiffness": 33.0}})
    assert cfg.params("hair").stiffness == 33.0 and cfg.params("hair").drag == 1.2
    cfg = from_dict(DynamicsConfig, {"preset": "bouncy", "hair_model": "hang", "hair": {"stiffness": 33.0}})
    assert cfg.params("hair").stiffness == 33.0 and cfg.params("hair").drag == HANG_PRESETS["bouncy"].drag
    assert cfg.params("skirt").stiffness == 25.0


def test_bad_inputs(ch):
    m = synth.motion(ch.skeleton, "rest", 0.2, 30)
    world, skinned = synth.pose(ch, m)
    with pytest.raises(InputError, match="skinned"):
        simulate(ch, world, skinned[:, :10], 30, DynamicsConfig())
    bad = world.copy()
    bad[1, 0, 0, 3] = np.nan
    with pytest.raises(InputError, match="NaN"):
        simulate(ch, bad, skinned, 30, DynamicsConfig())


def test_sdi_pieces_hang_from_trunk_anchors():
    from rig2wave.dynamics.regions import find_regions

    ch = synth.character()
    sk = ch.skeleton
    dom = ch.skin_joints[:, 0]
    sdi = np.zeros(ch.mesh.num_vertices, np.float32)
    sdi[dom == sk.index("hips")] = 1.0  # the skirt
    sdi[dom == sk.index("left_forearm")] = 1.0  # a sleeve piece, skinned to the forearm
    ch.sdi_weight = sdi
    regions, notes = find_regions(ch, "auto", 0.05)
    anchors = sorted(sk.names[r.anchor] for r in regions)
    assert anchors == ["chest", "hips"]  # the forearm piece climbs to the first trunk joint
    assert all(r.source == "sdi" for r in regions)


def test_character_stops_hair_lags_then_settles(ch):
    fps = 30.0
    drag = DynamicsConfig().params("hair").drag  # 1/s, the soft preset's
    settle_s = 2 * np.log(20) / drag  # the envelope exp(-drag t / 2) reaches 5 %
    skinned, r = run(ch, "stop", 0.6 + 1.5 * settle_s + 0.5, fps)
    from rig2wave.dynamics.simulate import build_rig

    rig = build_rig(ch, DynamicsConfig())
    hair = [i for i, reg in enumerate(rig.regions) if reg.kind == "hair"][0]
    chains = np.nonzero(rig.chains.region == hair)[0]
    dev = np.linalg.norm(r.joints[:, chains, -1] - r.kin_joints[:, chains, -1], axis=-1).mean(1)  # (F,) m
    stop = int(0.6 * fps)
    after = dev[stop:]
    peak = int(np.argmax(after))
    assert peak > 0 and after[peak] > 0.01  # the hair tips keep going after the body stopped
    band = 0.05 * after[peak]
    # the swing decays like its envelope: within 5 % after settle_s (allow 1.3x)
    quiet = np.nonzero(np.convolve(after > band, np.ones(10), "valid") == 0)[0]
    assert len(quiet) and quiet[0] <= peak + 1.3 * settle_s * fps, (peak, quiet[:1])


def test_simulate_is_the_module_and_calling_it_simulates(ch):
    import importlib
    import types

    import rig2wave.dynamics
    import rig2wave.dynamics.simulate as module

    assert isinstance(module, types.ModuleType) and module is importlib.import_module("rig2wave.dynamics.simulate")
    assert rig2wave.dynamics.simulate is module and simulate is module and callable(module.build_rig)
    m = synth.motion(ch.skeleton, "sway", 0.3, 30)
    world, skinned = synth.pose(ch, m)
    report: dict = {}
    got = simulate(ch, world, skinned, 30, DynamicsConfig(), report)  # the public function, as before
    assert np.array_equal(got, simulate_detailed(ch, world, skinned, 30, DynamicsConfig()).vertices)
    assert report["chains"] > 0
