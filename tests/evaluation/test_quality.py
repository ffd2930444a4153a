"""rig2wave.evaluation.quality on cases with exact answers."""

import numpy as np

from rig2wave.evaluation import quality as Q


def test_colour_coverage_counts_the_nearest_colour():
    img = np.zeros((4, 4, 3), np.uint8)
    img[:, :2] = (100, 60, 40)     # hair
    img[:, 2:] = (240, 200, 170)   # skin
    img[0, 0] = (200, 170, 150)    # nearer skin than hair
    region = np.ones((4, 4), bool)
    assert Q.colour_coverage(img, region, (100, 60, 40), [(240, 200, 170)], max_dist=200) == 7 / 16
    assert Q.colour_coverage(img, np.zeros((4, 4), bool), (0, 0, 0)) == 0.0


def test_section_extent_of_a_box():
    g = np.stack(np.meshgrid(np.linspace(-0.1, 0.1, 11), np.linspace(0, 1, 51), np.linspace(-0.05, 0.05, 5),
                             indexing="ij"), -1).reshape(-1, 3)[:, [0, 1, 2]]
    w, d = Q.section_extent(g, (0, 0, 0), (0, 1, 0), 0.5, 0.02, 0.5)
    assert np.isclose(w, 0.2) and np.isclose(d, 0.1)
    assert np.isclose(Q.depth_width(g, (0, 0, 0), (0, 1, 0), half_len=0.02, radius=0.5), 0.5)
    assert Q.section_extent(g, (0, 0, 0), (0, 1, 0), 0.5, 0.02, radius=0.05)[0] <= 0.1 + 1e-9


def _square():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return v, f


def test_edge_stretch():
    v, f = _square()
    frames = np.stack([v, v * [2.0, 1.0, 1.0]])
    assert np.isclose(Q.edge_stretch(v, frames, f, min_rest=0), 2.0)
    assert np.isclose(Q.edge_stretch(v, frames, f, weight=np.array([1, 0, 0, 1.0]), min_rest=0), 1.0)  # edge 0-3 only
    assert np.isclose(Q.edge_stretch(v, v[None], f), 1.0)


def test_penetration_counts_what_the_motion_adds():
    cloth = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, -0.3]])
    limb = np.array([[[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]]])
    r = np.array([0.15])  # the first vertex is 0.05 inside at rest
    moved = limb + [0.0, 0.0, 0.08]  # the leg moves 8 cm forward: the first vertex is now 0.13 inside
    assert np.isclose(Q.penetration(cloth, cloth[None], limb, moved[None], r), 0.08)
    assert Q.penetration(cloth, cloth[None], limb, limb[None], r) == 0.0


def test_line_fragments_and_white():
    img = np.full((20, 20, 3), 255, np.uint8)
    img[2, 2:10] = 0
    img[10:15, 15] = 0
    img[18, 18] = 0  # a one-pixel speck is not a fragment
    assert Q.line_fragments(img, (0, 0, 0)) == 2
    assert Q.near_white_fraction(img, np.ones((20, 20), bool)) == 1 - 14 / 400


def test_amplitude_lag_of_a_delayed_copy():
    fps = 30.0
    t = np.arange(60) / fps
    x = np.sin(2 * np.pi * 1.5 * t)
    kin = np.zeros((60, 2, 3))
    kin[:, :, 0] = x[:, None]
    dyn = np.zeros_like(kin)
    dyn[:, :, 0] = np.roll(x, 3)[:, None]  # three frames late
    out = Q.amplitude_lag(dyn, kin, np.ones(2), fps, px_per_m=10.0)
    assert np.isclose(out["lag_s"], 3 / fps) and out["amplitude_px"] > 1.0
    rigid = Q.amplitude_lag(kin, kin, np.ones(2), fps, px_per_m=10.0)
    assert rigid["lag_s"] == 0.0 and rigid["amplitude_px"] == 0.0


def test_strand_lag_finds_a_sub_frame_delay_per_strand():
    fps = 30.0
    t = np.arange(90) / fps
    kin = np.zeros((90, 3, 3))
    kin[:, :, 0] = np.sin(2 * np.pi * 1.2 * t)[:, None]
    kin[:, :, 1] = 0.5 * np.cos(2 * np.pi * 1.2 * t)[:, None]
    dyn = kin.copy()
    late = 0.1  # s: 3 frames; strand 1 half a frame more, strand 2 still (no weight)
    dyn[:, 0, 0] = np.sin(2 * np.pi * 1.2 * (t - late))
    dyn[:, 0, 1] = 0.5 * np.cos(2 * np.pi * 1.2 * (t - late))
    dyn[:, 1, 0] = np.sin(2 * np.pi * 1.2 * (t - late - 0.5 / fps))
    dyn[:, 1, 1] = 0.5 * np.cos(2 * np.pi * 1.2 * (t - late - 0.5 / fps))
    kin[:, 2] = dyn[:, 2] = 0.0
    out = Q.strand_lag(dyn, kin, fps)
    assert abs(out["per_strand_s"][0] - late) < 0.1 / fps
    assert abs(out["per_strand_s"][1] - late - 0.5 / fps) < 0.1 / fps  # sub-frame
    assert late - 0.01 < out["lag_s"] < late + 0.5 / fps + 0.01 and out["corr"] > 0.99
    assert Q.strand_lag(kin, kin, fps)["lag_s"] == 0.0  # rigid: no lag
    # only the sideways swing trails: the full velocity sees less delay than its x component alone
    kin[:, :, 1] *= 4.0  # a bounce larger than the swing, in phase
    mixed = kin.copy()
    mixed[:, :2, 0] = dyn[:, :2, 0]
    assert Q.strand_lag(mixed, kin, fps, axes=(0,))["lag_s"] > Q.strand_lag(mixed, kin, fps)["lag_s"] + 0.02
    assert Q.strand_lag(np.zeros((90, 2, 3)), np.zeros((90, 2, 3)), fps)["lag_s"] == 0.0


def test_strand_fold_is_one_for_a_rigid_chain_and_falls_for_a_zigzag():
    rest = np.zeros((2, 4, 3))
    rest[:, :, 1] = -np.arange(4) * 0.1
    moving = np.repeat(rest[None], 5, axis=0) + np.arange(5)[:, None, None, None] * 0.01  # translation only
    assert Q.strand_fold(moving, moving) == 1.0
    assert np.isclose(Q.strand_fold(moving, rest), 1.0)
    zig = moving.copy()
    zig[3, 1, 2] = zig[3, 1, 0] + [0.0, -0.01, 0.0]  # joint 2 folded back next to joint 0
    assert np.isclose(Q.strand_fold(zig, rest), 0.05)
