"""Contour lines on hand-made buffers: two overlapping discs at different depths."""

import numpy as np
import pytest

from rig2wave.errors import ConfigError, InputError
from rig2wave.config import from_dict
from rig2wave.style import StyleConfig, edge_map, stylize


def discs(H=64, W=96, part_b=0, depth_b=1.0):
    """Disc A (centre (32, 32), r 20, depth 2) behind disc B (centre (60, 32), r 16, depth depth_b)."""
    yy, xx = np.mgrid[0:H, 0:W]
    a = (xx - 32) ** 2 + (yy - 32) ** 2 < 20 ** 2
    b = (xx - 60) ** 2 + (yy - 32) ** 2 < 16 ** 2
    alpha = a | b
    depth = np.full((H, W), np.inf, np.float32)
    depth[a] = 2.0
    depth[b] = depth_b
    normal = np.zeros((H, W, 3), np.float32)
    normal[alpha] = (0, 0, 1)
    part = np.full((H, W), -1, np.int16)
    part[a] = 0
    part[b] = part_b
    color = np.full((H, W, 3), 255, np.uint8)
    color[alpha] = (200, 180, 160)
    return {"color": color, "alpha": alpha, "depth": depth, "normal": normal, "part": part,
            "face_id": np.where(alpha, 0, -1).astype(np.int32)}


def test_silhouette_and_occlusion_edges():
    buf = discs()
    inner, sil_in, sil_out = edge_map(buf, StyleConfig())
    fg = buf["alpha"]
    # silhouette pixels: foreground with a background 4-neighbour
    bg_nb = np.zeros_like(fg)
    bg_nb[:, :-1] |= ~fg[:, 1:]
    bg_nb[:, 1:] |= ~fg[:, :-1]
    bg_nb[:-1] |= ~fg[1:]
    bg_nb[1:] |= ~fg[:-1]
    assert np.array_equal(sil_in, fg & bg_nb)
    # the occlusion contour lies on the front disc B (depth 1), where it meets disc A
    assert inner.any()
    assert np.all(buf["depth"][inner] == 1.0)
    # no inner line when both discs are at the same depth, same part, same normal
    same = discs(depth_b=2.0)
    inner2, _, _ = edge_map(same, StyleConfig())
    assert not inner2.any()


def test_part_boundary_and_creases():
    buf = discs(part_b=1, depth_b=2.0)  # hair over body at the same depth: still a line
    inner, _, _ = edge_map(buf, StyleConfig())
    assert inner.any()
    buf = discs(depth_b=2.0)
    buf["normal"][:, 60:] = (1, 0, 0)  # a 90 degree crease at column 60
    inner, _, _ = edge_map(buf, StyleConfig(crease_deg=60.0))
    cols = np.nonzero(inner.any(0))[0]
    assert set(cols) <= {59, 60}
    inner, _, _ = edge_map(buf, StyleConfig(crease_deg=95.0))
    assert not inner.any()


def test_lines_drawn_in_colour_and_width_antialiased():
    buf = discs()
    cfg = StyleConfig(line_color=(10, 20, 30), line_width_px=3.5, scale_width=False)
    out = stylize(buf, None, cfg)
    assert out.shape == buf["color"].shape and out.dtype == np.uint8
    # far from any edge: untouched; on the silhouette: the line colour
    assert np.array_equal(out[32, 32], buf["color"][32, 32])
    assert np.array_equal(out[32, 13], [10, 20, 30])
    # the line across the left silhouette (row 32, boundary between columns 12 and 13): 3.5 px,
    # inside the silhouette like a drawn outline, the last half pixel antialiased
    row = out[32, 5:20, 0].astype(int)
    dark = np.nonzero(row <= 11)[0] + 5
    partial = np.nonzero((row > 11) & (row < 200))[0] + 5
    assert list(dark) == [13, 14, 15] and list(partial) == [16]
    centred = stylize(buf, None, StyleConfig(line_color=(10, 20, 30), line_width_px=3.0, scale_width=False,
                                             silhouette_inside=False))
    row = centred[32, 5:20, 0].astype(int)
    assert set(np.nonzero(row <= 11)[0] + 5) == {12, 13}  # straddles the boundary
    thicker = stylize(buf, None, StyleConfig(line_color=(10, 20, 30), line_width_px=6.0, scale_width=False))
    assert np.sum(thicker[..., 0] < 100) > 1.6 * np.sum(out[..., 0] < 100)
    # background stays white far away from the character
    assert np.array_equal(out[0, 0], [255, 255, 255])


def test_width_scales_with_resolution():
    from synth_style import tiny_character

    ch = tiny_character(line_width_px=2.0, metres_per_px=0.01)
    buf = discs()
    a = stylize(buf, ch, StyleConfig(), px_per_m=100.0)  # same resolution as the drawing: 2 px
    b = stylize(buf, ch, StyleConfig(), px_per_m=200.0)  # twice the drawing's: 4 px
    assert np.sum(b[..., 0] < 128) > 1.6 * np.sum(a[..., 0] < 128)
    assert np.array_equal(a[buf["alpha"] & (a[..., 0] < 50)][0], ch.drawing.line_color)


def test_inputs_and_config_checked():
    buf = discs()
    del buf["normal"]
    with pytest.raises(InputError, match="normal"):
        stylize(buf, None)
    with pytest.raises(ConfigError):
        from_dict(StyleConfig, {"crease_deg": 0.0})


def test_specks_are_dropped():
    buf = discs(depth_b=2.0)
    buf["depth"][32, 25] = 1.0  # one noisy pixel in front
    inner, _, _ = edge_map(buf, StyleConfig())
    assert inner[32, 25]
    out = stylize(buf, None, StyleConfig(line_color=(0, 0, 0), scale_width=False))
    assert np.array_equal(out[32, 25], buf["color"][32, 25])
    kept = stylize(buf, None, StyleConfig(line_color=(0, 0, 0), scale_width=False, min_line_px=0))
    assert kept[32, 25, 0] == 0


def test_bounding_box_crop_is_exact():
    small = discs()
    big = {}
    for k, v in small.items():
        fill = {"color": 255, "alpha": False, "depth": np.inf, "normal": 0, "part": -1, "face_id": -1}[k]
        arr = np.full((128, 160) + v.shape[2:], fill, v.dtype)
        arr[30:94, 40:136] = v
        big[k] = arr
    cfg = StyleConfig(line_color=(10, 20, 30), line_width_px=3.5, scale_width=False)
    a = stylize(small, None, cfg)
    b = stylize(big, None, cfg)
    assert np.array_equal(b[30:94, 40:136], a)
    outside = np.ones((128, 160), bool)
    outside[30:94, 40:136] = False
    assert np.all(b[outside] == 255)


def test_drop_short_keeps_exactly_the_long_8_connected_pieces():
    """drop_short's pixel-list components are the image labelling's (cv2, 8-connectivity), on random sparse
    and dense edge images touching every border, for several minimum lengths."""
    import cv2

    from rig2wave.style.stylize import drop_short

    rng = np.random.default_rng(3)
    for shape, density in (((37, 53), 0.05), ((40, 31), 0.2), ((64, 64), 0.45), ((1, 30), 0.5), ((30, 1), 0.5)):
        edges = rng.random(shape) < density
        edges[0, :3] = edges[-1, -3:] = edges[:3, -1] = True  # pieces on the borders (no wrap across rows)
        _, label, stats, _ = cv2.connectedComponentsWithStats(edges.astype(np.uint8), connectivity=8)
        for min_px in (2, 3, 8, 40):
            keep = stats[:, cv2.CC_STAT_AREA] >= min_px
            keep[0] = False
            np.testing.assert_array_equal(drop_short(edges, min_px), keep[label], err_msg=f"{shape} {min_px}")
    assert not drop_short(np.eye(5, dtype=bool)[::-1] & False, 8).any()
    diagonal = np.eye(9, dtype=bool)[::-1]  # one 8-connected piece of 9 pixels (anti-diagonal)
    np.testing.assert_array_equal(drop_short(diagonal, 9), diagonal)
    assert not drop_short(diagonal, 10).any()
