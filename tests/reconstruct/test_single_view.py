import numpy as np
import pytest
import trimesh

from rig2wave.domain import CHARACTER_HEIGHT_M
from rig2wave.errors import ConfigError, InputError
from rig2wave.io.files import read_image, read_mask
from rig2wave.reconstruct import ReconstructConfig, reconstruct
from rig2wave.reconstruct.fields import signed_distance
from rig2wave.reconstruct.surface import edge_manifold_report, face_components, signed_volume

from helpers import front_silhouette, iou, make_drawing


def disc(R=40, size=128):
    y, x = np.mgrid[0:size, 0:size]
    return (x - 63.5) ** 2 + (y - 63.5) ** 2 < R ** 2


def assert_closed_components(mesh):
    rep = edge_manifold_report(mesh.faces)
    assert rep == {"boundary_edges": 0, "nonmanifold_edges": 0, "same_direction_edges": 0}
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent
    n, label = face_components(mesh.faces, mesh.num_vertices)
    for c in range(n):
        f = mesh.faces[label[mesh.faces[:, 0]] == c]
        if len(f):
            assert signed_volume(mesh.vertices, f) > 0  # outward (CCW) winding
    return n


def test_disc_inflates_to_a_sphere():
    """With round cross-sections and no cap a disc of radius R becomes a sphere of radius R:
    the character height 2R maps to CHARACTER_HEIGHT_M, so R = 0.85 m. Its half-thickness is
    the inscribed radius of the digital disc (the EDT to the pixel-edge boundary), which the
    jagged rim makes ~3% smaller than R."""
    cfg = ReconstructConfig(depth_scale=1.0, thickness_cap=0.0, smooth_sigma_vox=0.0, grid_resolution=96)
    mask = disc()
    rec = reconstruct(make_drawing(mask), cfg)
    m = rec.mesh
    R = CHARACTER_HEIGHT_M / 2
    R_inscribed = -float(signed_distance(mask).min()) * rec.framing.metres_per_px
    assert abs(R_inscribed - R) / R < 0.04
    assert assert_closed_components(m) == 1
    assert abs(m.vertices[:, 2].max() - R_inscribed) / R < 0.005
    assert abs(m.vertices[:, 2].min() + R_inscribed) / R < 0.005
    expected_volume = 4 / 3 * np.pi * R * R * R_inscribed
    assert abs(signed_volume(m.vertices, m.faces) - expected_volume) / expected_volume < 0.04
    x, y, z = m.vertices.T
    ellipsoid = np.sqrt((x ** 2 + (y - R) ** 2) / R ** 2 + z ** 2 / R_inscribed ** 2)
    assert np.abs(ellipsoid - 1).max() < 0.04
    assert np.all(m.part == 0) and np.all(rec.sdi_weight == 0)


def test_default_thickness_is_scaled_and_capped():
    cfg = ReconstructConfig()
    rec = reconstruct(make_drawing(disc()), cfg)
    R = CHARACTER_HEIGHT_M / 2
    cap = cfg.thickness_cap * CHARACTER_HEIGHT_M
    expected = cap * np.tanh(cfg.depth_scale * R / cap)
    assert abs(rec.mesh.vertices[:, 2].max() - expected) / expected < 0.04


def test_framing_feet_on_ground_and_centred():
    m = np.zeros((100, 80), bool)
    m[20:90, 10:40] = True
    rec = reconstruct(make_drawing(m))
    v = rec.mesh.vertices
    assert rec.framing.metres_per_px == pytest.approx(CHARACTER_HEIGHT_M / 70)
    assert rec.framing.origin_px == (24.5, 89.5)
    assert abs(v[:, 1].min()) < 1e-3 and abs(v[:, 1].max() - CHARACTER_HEIGHT_M) < 1e-3
    assert abs(v[:, 0].min() + v[:, 0].max()) < 1e-3


@pytest.mark.parametrize("name", ["char1", "char2", "char3"])
def test_shared_characters_closed_and_silhouette_matches(shared_data, name):
    d = shared_data / "characters" / name
    mask = read_mask(d / "mask.png")
    image = read_image(d / "texture.png", "RGB")
    rec = reconstruct(make_drawing(mask, image))
    assert assert_closed_components(rec.mesh) >= 1
    assert iou(front_silhouette(rec.mesh, rec.framing), mask) >= 0.97
    assert rec.texture_front.shape == image.shape and rec.texture_front.dtype == np.uint8
    paper = (image >= 200).all(axis=-1)  # paper inside the mask's rim is completed (texture.complete_rim)
    assert np.array_equal(rec.texture_front[mask & ~paper], image[mask & ~paper])


def test_limb_cross_section_is_round():
    """A vertical bar of half-width a (well below the cap) gets depth ~ depth_scale * a."""
    m = np.zeros((200, 120), bool)
    m[10:190, 50:70] = True  # half-width 10 px
    cfg = ReconstructConfig(smooth_sigma_vox=0.0, thickness_cap=0.0)
    rec = reconstruct(make_drawing(m), cfg)
    mpp = rec.framing.metres_per_px
    z = rec.mesh.vertices[:, 2] / mpp
    assert abs(z.max() - cfg.depth_scale * 10) < 0.6


def test_errors_are_clear():
    with pytest.raises(InputError, match="empty"):
        reconstruct(make_drawing(np.zeros((64, 64), bool)))
    with pytest.raises(InputError, match="whole image"):
        reconstruct(make_drawing(np.ones((64, 64), bool)))
    thin = np.zeros((64, 64), bool)
    thin[5:60, 30] = True
    with pytest.raises(InputError, match="too thin"):
        reconstruct(make_drawing(thin))
    m = disc(size=128)
    hair = np.zeros_like(m)
    hair[:10] = True  # entirely outside the disc
    with pytest.raises(InputError, match="outside"):
        reconstruct(make_drawing(m, hair_front=hair))
    with pytest.raises(InputError, match="mask is"):
        reconstruct(make_drawing(m, sdi_front=np.zeros((10, 10), bool)))
    with pytest.raises(ConfigError):
        reconstruct(make_drawing(m), ReconstructConfig(grid_resolution=4))
