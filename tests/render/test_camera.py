import numpy as np
import pytest

from rig2wave.errors import ConfigError
from rig2wave.render.camera import Camera, CameraConfig, extreme_points


def _box(h=1.7):
    return np.array([[x, y, z] for x in (-0.3, 0.3) for y in (0.0, h) for z in (-0.1, 0.1)], np.float32)


def test_paper_framing_rest_character_fills_one_over_1_35():
    cam = Camera.fit(512, 512, _box())
    px, depth = cam.project(_box())
    # pixel-centre convention: the frame's full height (512 px) spans 1.35 x the character's height
    assert np.ptp(px[:, 1]) == pytest.approx(512 / 1.35, abs=1e-3)
    assert px[:, 0].mean() == pytest.approx(255.5, abs=1e-4)  # centred
    assert px[:, 1].mean() == pytest.approx(255.5, abs=1e-4)
    front = _box()[:, 2] > 0
    assert (depth[front] < depth[~front]).all()  # nearer = smaller camera distance


def test_framing_grows_so_motion_never_leaves_frame():
    rest = _box()
    clip = np.stack([rest, rest + [0, 1.5, 0], rest + [2.0, 0, 0]])  # a jump and a side step
    cam = Camera.fit(256, 128, rest, clip, CameraConfig(), 3)
    for f in range(3):
        px, _ = cam.project(clip[f], f)
        assert (px >= -0.5).all() and (px[:, 0] <= 255.5).all() and (px[:, 1] <= 127.5).all()


def test_orbit_rotates_about_vertical_axis():
    rest = _box()
    cam = Camera.fit(64, 64, rest, cfg=CameraConfig(orbit_deg=360.0), num_frames=4)
    assert cam.azimuth(1) == pytest.approx(90.0)
    p = np.array([[0.0, 0.85, 0.1]])  # in front of the centre
    _, d0 = cam.project(p, 0)
    _, d2 = cam.project(p, 2)  # camera behind the character: the point is farther
    assert d2[0] - d0[0] == pytest.approx(0.2, abs=1e-5)


def test_perspective_projects_centre_to_image_centre():
    cam = Camera.fit(64, 48, _box(), cfg=CameraConfig(projection="perspective"))
    px, _ = cam.project(np.asarray(cam.center)[None])
    np.testing.assert_allclose(px[0], [31.5, 23.5], atol=1e-4)


def test_bad_projection_is_config_error():
    with pytest.raises(ConfigError, match="projection"):
        CameraConfig(projection="fisheye").validate()


@pytest.mark.parametrize("cfg", [CameraConfig(), CameraConfig(orbit_deg=90.0), CameraConfig(projection="perspective")])
def test_fit_on_extreme_points_equals_fit_on_the_whole_clip(cfg):
    rng = np.random.default_rng(3)
    rest = _box()
    clip = (rest[None] + rng.normal(0, 0.3, (150, len(rest), 3))).astype(np.float32)
    full = Camera.fit(64, 48, rest, clip, cfg, num_frames=150)
    pts = extreme_points(lambda sl: clip[sl], 150, chunk=16)
    assert len(pts) <= 10 * 10
    assert Camera.fit(64, 48, rest, pts, cfg, num_frames=150).to_dict() == full.to_dict()
