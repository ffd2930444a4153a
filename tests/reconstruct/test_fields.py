import numpy as np

from rig2wave.reconstruct.fields import ball_union_half_thickness, grid_around, row_span, signed_distance


def test_signed_distance_boundary_on_pixel_edges():
    m = np.zeros((9, 9), bool)
    m[2:7, 2:7] = True
    sd = signed_distance(m)
    assert sd[4, 2] == -0.5 and sd[4, 1] == 0.5  # the boundary is between columns 1 and 2
    assert sd[4, 4] == -2.5
    assert np.all((sd < 0) == m)


def test_ball_union_of_a_disc_is_a_hemisphere():
    step, R = 1.0, 30.0
    y, x = np.mgrid[-40:41, -40:41].astype(float)
    r = np.hypot(x, y)
    D = np.maximum(R - r, 0.0)
    t = ball_union_half_thickness(D, step)
    inside = r < R - 1
    assert abs(t.max() - R) < 1e-6
    assert np.allclose(t[inside], np.sqrt(R ** 2 - r[inside] ** 2), atol=1e-6)


def test_ball_union_of_a_strip_is_round_not_poisson():
    a, step = 10.0, 0.5
    x = (np.arange(-30, 31) * step)
    D = np.maximum(a - np.abs(x), 0.0)[None, :].repeat(40, axis=0)
    t = ball_union_half_thickness(D, step)
    mid = t[20]
    # Circular cross-section of radius a (Poisson inflation would give sqrt(2) a).
    assert abs(mid.max() - a) < 1e-6
    assert np.allclose(mid[np.abs(x) < a], np.sqrt(a ** 2 - x[np.abs(x) < a] ** 2), atol=1e-6)


def test_ball_union_matches_brute_force():
    rng = np.random.default_rng(0)
    D = np.maximum(rng.uniform(-3, 6, (12, 15)), 0)
    step = 0.7
    t = ball_union_half_thickness(D, step)
    yy, xx = np.mgrid[0:12, 0:15] * step
    ref = np.zeros_like(D)
    for i in range(12):
        for j in range(15):
            v = D ** 2 - (yy - yy[i, j]) ** 2 - (xx - xx[i, j]) ** 2
            ref[i, j] = np.sqrt(max(v.max(), 0))
    assert np.allclose(t, ref, atol=1e-5)


def test_row_span():
    m = np.zeros((3, 6), bool)
    m[0, [1, 4]] = True
    m[2, 3] = True
    out = row_span(m)
    assert out[0].tolist() == [False, True, True, True, True, False]
    assert not out[1].any() and out[2].sum() == 1


def test_grid_covers_mask_with_z0_on_a_plane():
    m = np.zeros((50, 40), bool)
    m[10:40, 5:25] = True
    g = grid_around(m, 30, 12.0)
    assert g.xs[0] < 4.5 and g.xs[-1] > 24.5 and g.ys[0] < 9.5 and g.ys[-1] > 39.5
    assert np.isclose(g.step, 1.0)
    assert np.min(np.abs(g.zs)) == 0.0 and g.zs[-1] >= 12.0
