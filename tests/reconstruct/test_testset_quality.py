"""Floors on the quality figures of characters of the generated test set (issue 11), rendered
like benchmarks/bench_quality.py does, on drawings the reconstruction was not tuned on."""

import dataclasses

import numpy as np
import pytest
from scipy import ndimage

from rig2wave.assets.testset import SPECS, write_character
from rig2wave.evaluation import quality as Q

SPEC = {s.name: s for s in SPECS}


def _build(tmp_path, name):
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig

    files = write_character(SPEC[name], tmp_path / name, seed=0)
    dc = DrawingConfig(image=str(files["drawing"]), mask=str(files["mask"]), joints=str(files["joints"]),
                       **{k: str(files[k]) for k in ("hair_front", "sdi_front", "sdi_back") if k in files})
    return build_character(BuildConfig(drawing=dc))


def _joint(ch, name):
    return ch.skeleton.rest_positions[ch.skeleton.names.index(name)].astype(np.float64)


def _views(ch, size=256):
    from rig2wave.render.camera import Camera
    from rig2wave.render.raster import Rasterizer
    from rig2wave.style.stylize import STYLE_BUFFERS, StyleConfig, stylize

    cam = Camera.fit(size, size, ch.mesh.vertices)
    cam = dataclasses.replace(cam, azimuth_deg=np.array([0.0, 90.0, 180.0], np.float32))
    with Rasterizer(size, size) as r:
        r.set_character(ch)
        out = []
        for f in range(3):
            b = r.render(ch.mesh.vertices, cam, f, STYLE_BUFFERS)
            out.append((stylize(b, ch, StyleConfig(), px_per_m=cam.height / cam.view_height), b["alpha"]))
    return cam, out


@pytest.mark.parametrize("name", ["long_cape_hidden", "pigtails_dress_crossed", "ponytail_skirt"])
def test_back_of_the_head_is_hair(tmp_path, name):
    from rig2wave.reconstruct.texture import head_region

    ch = _build(tmp_path, name)
    d = ch.drawing
    cam, views = _views(ch)
    hair = Q.median_colour(d.image_nc, d.hair_front, 3)
    skin = Q.median_colour(d.image_nc, head_region(d.mask, d.joints2d) & ~d.hair_front, 2)
    (p0, p1), _ = cam.project(np.stack([_joint(ch, "head"), _joint(ch, "head_top")]), 2)
    b = 0.5 * float(np.linalg.norm(p1 - p0))
    back_img, back_alpha = views[2]
    region = Q.ellipse_mask(back_alpha.shape, 0.5 * (p0 + p1), (0.8 * b, b)) & back_alpha
    assert Q.colour_coverage(back_img, region, hair, [skin]) >= 0.8
    # and no untextured white anywhere inside the character, in any view
    for img, alpha in views:
        assert Q.near_white_fraction(img, alpha) < 0.01


def _torso_depth_width(ch):
    """depth / width of the body layer at chest height, width between the shoulders (as the bench)."""
    v = ch.mesh.vertices[ch.mesh.part == 0]
    chest, hips = _joint(ch, "chest"), _joint(ch, "hips")
    half = 0.5 * abs(_joint(ch, "left_arm")[0] - _joint(ch, "right_arm")[0])
    return Q.depth_width(v, hips, chest, frac=1.0, half_len=0.02, radius=1.02 * half)


@pytest.mark.parametrize("name", ["long_dress", "bob_dress_thick"])
def test_torso_is_round_from_the_side(tmp_path, name):
    assert _torso_depth_width(_build(tmp_path, name)) >= 0.5


@pytest.mark.parametrize("name", ["char1", "char3"])
def test_shared_character_torso_is_round_from_the_side(name):
    """char3 was 0.44 with the old thickness cap (0.1 of the height), char1 0.54."""
    from shared_paths import AD_EXAMPLES

    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig

    d = AD_EXAMPLES / "characters" / name
    if not d.is_dir():
        pytest.skip("needs ../shared")
    ch = build_character(BuildConfig(drawing=DrawingConfig(image=str(d / "texture.png"), mask=str(d / "mask.png"),
                                                           joints=str(d / "char_cfg.yaml"))))
    assert _torso_depth_width(ch) >= 0.5


@pytest.mark.parametrize("name", ["long_dress_hidden"])
def test_the_body_under_the_hair_carries_its_own_colours(tmp_path, name):
    """The body layer alone (hair lifted off), seen from the front and the back: below the neck (the
    back of the head keeps the hair colour, HLM) no pixel of it is hair-coloured or untextured white,
    beyond what the drawing's visible body itself holds; the arm under the strands carries skin, the
    hidden torso the dress (issue 11, hidden surfaces)."""
    from rig2wave.reconstruct.texture import head_region
    from rig2wave.render.camera import Camera
    from rig2wave.render.raster import Rasterizer

    ch = _build(tmp_path, name)
    d, m = ch.drawing, ch.mesh
    assert ch.texture_body_front is not None and ch.texture_body_back is not None
    hair = Q.median_colour(d.image_nc, d.hair_front, 3)
    skin = Q.median_colour(d.image_nc, head_region(d.mask, d.joints2d) & ~d.hair_front, 2)
    visible = d.mask & ~d.hair_front
    own = Q.colour_coverage(d.image_nc, visible, hair, [skin])  # hair-like colours of the body itself
    body_faces = m.faces[(m.part[m.faces] == 0).all(axis=1)]
    cam = Camera.fit(160, 160, m.vertices)
    cam = dataclasses.replace(cam, azimuth_deg=np.array([0.0, 180.0], np.float32))
    with Rasterizer(160, 160) as r:
        r.set_mesh(body_faces, m.vertices, m.vertex_normals(), m.part)
        r.set_textures(ch.texture_front, ch.texture_back, ch.framing, ch.texture_body_front, ch.texture_body_back)
        for f in (0, 1):
            b = r.render(m.vertices, cam, f, ("color", "alpha"))
            (neck,), _ = cam.project(_joint(ch, "neck")[None], f)
            inside = ndimage.binary_erosion(b["alpha"], iterations=1)
            inside[: int(np.ceil(neck[1]))] = False
            assert Q.colour_coverage(b["color"], inside, hair, [skin]) <= own + 0.02, f
            assert Q.near_white_fraction(b["color"], inside) <= 0.005, f
