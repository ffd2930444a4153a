"""The drawing's interior lines: picked from the contour mask, carried by the surface (the
rasterizer's ``line`` buffer) and composited by stylize."""

import numpy as np
import pytest

from rig2wave.domain import Character, Drawing, Framing, Mesh, Skeleton
from rig2wave.style import StyleConfig, interior_lines, stylize


def square_drawing(line_width_px=2.0):
    """40 x 40 drawing: a square mask [5:35, 5:35] with its outline ring and one line across it."""
    mask = np.zeros((40, 40), bool)
    mask[5:35, 5:35] = True
    contour = mask & ~np.pad(np.ones((26, 26), bool), 7)  # outline ring, 2 px wide
    contour[20, 8:32] = True
    img = np.full((40, 40, 3), 255, np.uint8)
    return Drawing(img, mask, img, contour, {}, line_color=np.array([10, 20, 30], np.uint8),
                   line_width_px=line_width_px)


def test_interior_lines_drop_the_outline():
    d = square_drawing()
    L = interior_lines(d)
    assert L.shape == (40, 40) and L.dtype == np.float32
    assert set(np.unique(L)) == {0.0, 1.0}
    assert not L[~d.contour_mask].any()  # only contour pixels
    ring = d.contour_mask.copy()
    ring[20, 8:32] = False
    assert not L[ring].any()  # the outline lies within 1.5 line widths of the silhouette
    # the line across: kept farther than 3 px (1.5 * 2) from the silhouette, dropped nearer
    np.testing.assert_array_equal(np.nonzero(L[20])[0], np.arange(8, 32))
    wide = interior_lines(square_drawing(line_width_px=4.0))  # band 6 px: cols 5..10 and 29..34 go
    np.testing.assert_array_equal(np.nonzero(wide[20])[0], np.arange(11, 29))


def test_stylize_composites_the_line_buffer():
    from test_stylize import discs

    buf = discs()
    cfg = StyleConfig(line_color=(10, 20, 30), line_width_px=2.0, scale_width=False)
    plain = stylize(buf, None, cfg)
    line = np.zeros(buf["alpha"].shape, np.float32)
    line[32, 25:35] = 1.0  # inside disc A, away from every geometric line
    line[30, 25:35] = 0.5
    out = stylize({**buf, "line": line}, None, cfg)
    assert (out[32, 25:35] == (10, 20, 30)).all()
    half = np.rint(0.5 * np.array([200, 180, 160]) + 0.5 * np.array([10, 20, 30])).astype(np.uint8)
    assert (out[30, 25:35] == half).all()  # coverage 0.5: half line colour
    rest = np.ones(line.shape, bool)
    rest[[30, 32], 25:35] = False
    np.testing.assert_array_equal(out[rest], plain[rest])  # nothing else changes
    off = stylize({**buf, "line": line}, None, StyleConfig(line_color=(10, 20, 30), line_width_px=2.0,
                                                           scale_width=False, interior=False))
    np.testing.assert_array_equal(off, plain)


def quad_character(normal_z: float) -> Character:
    """One square facing +z covering a 16 x 16 drawing (0.1 m / px) whose contours are one vertical
    line; rest normals (0, sqrt(1 - z^2), z)."""
    n = 16
    framing = Framing((n, n), (0.0, 15.0), 0.1)
    lo, hi = -0.05, 1.55  # pixel edges -0.5 and 15.5
    v = np.array([[lo, lo, 0], [hi, lo, 0], [hi, hi, 0], [lo, hi, 0]], np.float32)
    mesh = Mesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.zeros(4, np.uint8))
    nrm = np.array([0.0, np.sqrt(1 - normal_z ** 2), normal_z], np.float32)
    mesh.vertex_normals = lambda: np.tile(nrm, (4, 1))  # the rest normals the test asks for
    img = np.full((n, n, 3), 200, np.uint8)
    contour = np.zeros((n, n), bool)
    contour[:, 8] = True
    d = Drawing(img, np.ones((n, n), bool), img, contour, {}, line_width_px=1.0)
    sk = Skeleton(["hips"], [-1], [[0, 1, 0]])
    return Character(mesh, sk, np.zeros((4, 4), np.int32), np.tile([1.0, 0, 0, 0], (4, 1)).astype(np.float32),
                     img, img, framing, None, d)


def test_rasterizer_carries_the_lines_on_the_front_surface():
    pytest.importorskip("moderngl")
    from rig2wave.render.raster import Rasterizer
    from rig2wave.style.fidelity import drawing_camera

    out = {}
    for z in (1.0, 0.2, -1.0):
        ch = quad_character(z)
        cam = drawing_camera(ch)
        with Rasterizer(cam.width, cam.height) as r:
            r.set_character(ch)
            out[z] = r.render(ch.mesh.vertices, cam, 0, ("color", "alpha", "line"))
    L = interior_lines(ch.drawing)
    assert L[1:15, 8].all() and not L[[0, 15], 8].any()  # 1.5 px from the image border dropped
    assert out[1.0]["alpha"].all()
    np.testing.assert_allclose(out[1.0]["line"], L, atol=1.0 / 255)  # drawing framing: texel for pixel
    assert 0.0 < out[0.2]["line"].max() < 0.9  # faded towards grazing rest normals
    assert not out[-1.0]["line"].any()  # the back texture's side carries no drawn lines
    with Rasterizer(16, 16) as r:  # no line texture set: the buffer is 0
        r.set_mesh(ch.mesh.faces, ch.mesh.vertices, np.tile([0, 0, 1.0], (4, 1)))
        r.set_textures(ch.texture_front, ch.texture_back, ch.framing)
        assert not r.render(ch.mesh.vertices, drawing_camera(ch), 0, ("line",))["line"].any()
