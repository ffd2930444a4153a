"""Visual hull from Wonder3D's six orthographic views of a known shape."""

import numpy as np
import pytest

from rig2wave.errors import InputError
from rig2wave.reconstruct import ReconstructConfig
from rig2wave.reconstruct.multiview import WONDER3D_AZIMUTHS_DEG, View, reconstruct_multiview, view_axes
from rig2wave.reconstruct.surface import edge_manifold_report, signed_volume

from helpers import voxelize

S = 96


def shape_inside(p):
    """Ellipsoid (radii 18, 30, 11 at y = 8) union a box (|x| < 30, -26 < y < -6, |z| < 7),
    in view-pixel units, offset off-centre in x and z so that a wrong handedness shows."""
    x, y, z = p[..., 0] - 4.0, p[..., 1], p[..., 2] + 3.0
    ell = (x / 18) ** 2 + ((y - 8) / 30) ** 2 + (z / 11) ** 2 < 1
    box = (np.abs(x) < 30) & (y > -26) & (y < -6) & (np.abs(z) < 7)
    return ell | box


def render_mask(azimuth):
    """Our own orthographic renderer: march every pixel's ray through the analytic shape."""
    d, r = view_axes(azimuth)
    c = (S - 1) / 2
    row, col = np.mgrid[0:S, 0:S].astype(float)
    u, v = col - c, c - row
    s = np.linspace(-S, S, 193)
    p = (u[..., None, None] * r + v[..., None, None] * np.array([0, 1.0, 0])
         + s[None, None, :, None] * d)
    return shape_inside(p).any(axis=2)


@pytest.fixture(scope="module")
def views():
    return {name: View(render_mask(a)) for name, a in WONDER3D_AZIMUTHS_DEG.items()}


def test_axes_follow_wonder3d_layout():
    d, r = view_axes(90)  # Wonder3D's "right" camera sits on +X, its image right is -Z
    assert np.allclose(d, [1, 0, 0]) and np.allclose(r, [0, 0, -1])
    d, r = view_axes(180)
    assert np.allclose(d, [0, 0, -1]) and np.allclose(r, [-1, 0, 0])


def test_visual_hull_of_a_known_shape(views):
    rec = reconstruct_multiview(views, ReconstructConfig(multiview_resolution=64))
    m = rec.mesh
    assert edge_manifold_report(m.faces) == {"boundary_edges": 0, "nonmanifold_edges": 0, "same_direction_edges": 0}
    assert signed_volume(m.vertices, m.faces) > 0
    # Back to view-pixel units: world = (px - origin) * mpp, y flipped, z = z_px * mpp.
    mpp, (ox, oy) = rec.framing.metres_per_px, rec.framing.origin_px
    c = (S - 1) / 2
    vp = np.stack([m.vertices[:, 0] / mpp + ox - c, c - (oy - m.vertices[:, 1] / mpp), m.vertices[:, 2] / mpp], 1)
    # Sample columns off the grid lines and off its diagonals (shared edges would count twice).
    gx, gy, gz = (np.arange(-40, 40, 1.0) + o for o in (0.313, 0.171, 0.5))
    occ = voxelize(vp, m.faces, gx, gy, gz)  # [y, x, z]
    Y, X, Z = np.meshgrid(gy, gx, gz, indexing="ij")
    truth = shape_inside(np.stack([X, Y, Z], -1))
    iou = (occ & truth).sum() / (occ | truth).sum()
    # The ideal visual hull of these six views has IoU 0.923 with this shape (the hull
    # cannot see the concave corners between the views); measured 0.927 at 64 voxels.
    assert iou >= 0.9, iou
    # The hull contains the shape (up to discretisation at the rim).
    assert (truth & ~occ).sum() <= 0.03 * truth.sum()


def test_textures_from_front_and_mirrored_back(views):
    img = np.zeros((S, S, 3), np.uint8)
    img[:, :10] = 255
    vs = dict(views)
    vs["front"] = View(views["front"].mask, img)
    vs["back"] = View(views["back"].mask, img)
    rec = reconstruct_multiview(vs, ReconstructConfig(multiview_resolution=32))
    assert np.array_equal(rec.texture_front, img)
    assert np.array_equal(rec.texture_back, img[:, ::-1])


def test_bad_views():
    m = np.zeros((32, 32), bool)
    m[8:24, 8:24] = True
    with pytest.raises(InputError, match="front"):
        reconstruct_multiview({"right": m})
    with pytest.raises(InputError, match="unknown view"):
        reconstruct_multiview({"front": m, "top": m})
    with pytest.raises(InputError, match="square masks"):
        reconstruct_multiview({"front": m, "right": np.ones((32, 16), bool)})
    with pytest.raises(InputError, match="empty"):
        reconstruct_multiview({"front": m, "right": np.zeros((32, 32), bool)})
