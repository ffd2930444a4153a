"""Texture fidelity of the stylised rest pose against the bundled example drawing (measured:
SSIM 0.736, PSNR 17.5 dB stylised vs 14.4 dB without lines, 512 px)."""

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
                                                              creases=False, parts=False))
    assert styled["ssim"] >= 0.70
    assert styled["psnr_db"] >= 16.0
    assert styled["psnr_db"] > plain["psnr_db"] + 1.0  # the re-drawn contours bring it closer
