"""Texture fidelity of the stylised rest pose against the input drawing, inside its mask.

Measured (rest pose, the drawing's own framing), with the drawing's interior lines carried by the
surface (StyleConfig.interior) and without them / plain: bundled example SSIM 0.928 / PSNR 22.3 dB
(0.837 / 18.7 without the interior lines; plain 0.735 / 14.4); AnimatedDrawings char1 0.772 / 20.0
(0.723 / 17.7; plain 0.704 / 15.0), char2 0.623 / 13.5 (0.459 / 12.6; plain 0.508 / 14.3), char3
0.855 / 19.2 (0.788 / 18.6; plain 0.867 / 23.0): their hand-made masks run a few pixels outside the
drawn outline, and our outline follows the mask's silhouette."""

import numpy as np
import pytest

from rig2wave.style import StyleConfig
from rig2wave.style.fidelity import rest_pose_fidelity, texture_fidelity


def test_texture_fidelity_metric():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (32, 32, 3)).astype(np.uint8)
    m = np.zeros((32, 32), bool)
    m[8:24, 8:24] = True
    same = texture_fidelity(a, a, m)
    assert same["ssim"] == pytest.approx(1.0) and same["psnr_db"] == float("inf")
    b = a.copy()
    b[~m] = 0  # changes outside the mask barely matter for PSNR (exactly none)
    assert texture_fidelity(b, a, m)["psnr_db"] == float("inf")
    c = np.clip(a.astype(int) + 10, 0, 255).astype(np.uint8)
    assert texture_fidelity(c, a, m)["psnr_db"] < 30


@pytest.fixture(scope="module")
def example_character():
    from rig2wave.assets import example_paths
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.drawing import DrawingConfig

    p = example_paths()
    cfg = BuildConfig(drawing=DrawingConfig(image=str(p["drawing"]), hair_front=str(p["hair_front"]),
                                            sdi_front=str(p["sdi_front"]), sdi_back=str(p["sdi_back"]),
                                            joints=str(p["joints"]) if "joints" in p else None))
    return build_character(cfg)


def test_rest_pose_reproduces_the_drawing(example_character):
    styled = rest_pose_fidelity(example_character)
    plain = rest_pose_fidelity(example_character, StyleConfig(silhouette=False, occlusion=False,
                                                              creases=False, parts=False, interior=False))
    outline_only = rest_pose_fidelity(example_character, StyleConfig(interior=False))
    assert styled["ssim"] >= 0.91
    assert styled["psnr_db"] >= 21.5
    # the drawing's interior lines (face, waistband) bring it closer still
    assert styled["ssim"] > outline_only["ssim"] + 0.05
    assert styled["psnr_db"] > outline_only["psnr_db"] + 2.0
    # the re-drawn contours bring it closer to the drawing
    assert styled["ssim"] > plain["ssim"] + 0.05
    assert styled["psnr_db"] > plain["psnr_db"] + 3.0


#: measured (SSIM, PSNR dB) minus a small margin
SHARED_FLOORS = {"char1": (0.76, 19.5), "char2": (0.60, 13.2), "char3": (0.84, 18.8)}


@pytest.mark.parametrize("name", sorted(SHARED_FLOORS))
def test_rest_pose_fidelity_on_shared_characters(shared_data, name):
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.config import from_dict

    c = shared_data / "characters" / name
    ch = build_character(from_dict(BuildConfig, {"drawing": {
        "image": str(c / "texture.png"), "mask": str(c / "mask.png"), "joints": str(c / "char_cfg.yaml")}}))
    f = rest_pose_fidelity(ch)
    ssim, psnr = SHARED_FLOORS[name]
    assert f["ssim"] >= ssim and f["psnr_db"] >= psnr, f
