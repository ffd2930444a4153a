import json

import cv2
import numpy as np
import pytest

from rig2wave.cli import main
from rig2wave.errors import InputError
from rig2wave.evaluation import flicker, psnr, secondary_motion, ssim
from rig2wave.io.files import write_image


def test_psnr_exact_and_masked():
    a = np.full((8, 8, 3), 100, np.uint8)
    b = a + 10
    assert psnr(a, b) == pytest.approx(10 * np.log10(255**2 / 100))
    b[:, 4:] = a[:, 4:]
    m = np.zeros((8, 8), bool)
    m[:, 4:] = True
    assert psnr(a, b, m) == float("inf")  # differences only outside the mask
    assert psnr(a, b, ~m) == pytest.approx(10 * np.log10(255**2 / 100))
    with pytest.raises(InputError, match="empty"):
        psnr(a, b, np.zeros((8, 8), bool))
    with pytest.raises(InputError, match="shape"):
        psnr(a, b[:4])


def test_ssim_identity_and_masked_region(rng):
    a = cv2.GaussianBlur(rng.integers(0, 255, (48, 48, 3)).astype(np.uint8), (5, 5), 1.5)
    assert ssim(a, a) == pytest.approx(1.0)
    b = a.copy()
    b[:, :16] = 255 - b[:, :16]  # damage the left third only
    m = np.zeros((48, 48), bool)
    m[:, 32:] = True
    assert ssim(a, b) < 0.8
    assert ssim(a, b, m) == pytest.approx(1.0)  # the window never reaches the damage from the right third


def test_flicker_counts_only_pixels_inside_both_masks():
    v = np.zeros((3, 4, 4, 3), np.uint8)
    v[1, :2] = 30  # the top half changes 0 -> 30 -> 0
    assert flicker(v) == pytest.approx(30 * 0.5)
    m = np.ones((3, 4, 4), bool)
    m[:, 2:] = False
    assert flicker(v, m) == pytest.approx(30.0)
    m2 = m.copy()
    m2[:, :2] = False
    m2[:, 2:] = True
    assert flicker(v, m2) == 0.0
    with pytest.raises(InputError, match="at least 2"):
        flicker(v[:1])


def _moving_scene(body_px: float, extra_px: float, n: int = 4, size: int = 96):
    """A textured body square translating right by body_px per frame and a textured 'hair' patch
    above it moving by body_px + extra_px; returns video, sdi masks, silhouettes."""
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.integers(0, 255, (size, size, 3)).astype(np.uint8), (0, 0), 1.2)
    frames, sdi, sil = [], [], []
    for f in range(n):
        img = np.full((size, size, 3), 255, np.uint8)
        bx = int(round(20 + f * body_px))
        hx = int(round(20 + f * (body_px + extra_px)))
        img[50:80, bx:bx + 30] = tex[50:80, 20:50]
        img[20:45, hx:hx + 30] = tex[20:45, 20:50]
        s = np.zeros((size, size), bool)
        s[20:45, hx:hx + 30] = True
        b = s.copy()
        b[50:80, bx:bx + 30] = True
        frames.append(img)
        sdi.append(s)
        sil.append(b)
    return np.stack(frames), np.stack(sdi), np.stack(sil)


def test_secondary_motion_from_optical_flow():
    v, sdi, sil = _moving_scene(2.0, 4.0)
    sm = secondary_motion(v, sdi, sil)
    assert sm["flow_px"] == pytest.approx(6.0, abs=0.5)  # measured 5.93
    assert sm["relative_px"] == pytest.approx(4.0, abs=0.5)  # 3.88
    assert sm["body_flow_px"] == pytest.approx(2.0, abs=0.3)  # 2.05
    rigid = secondary_motion(*_moving_scene(2.0, 0.0))
    assert rigid["relative_px"] < 0.2 and rigid["flow_px"] == pytest.approx(2.0, abs=0.3)
    with pytest.raises(InputError, match="SDI masks are empty"):
        secondary_motion(v, np.zeros_like(sdi))


def _write_video(folder, frames):
    for i, f in enumerate(frames):
        write_image(folder / f"{i:04d}.png", f)


def test_evaluate_cli_report_and_table(tmp_path, capsys):
    v, sdi, sil = _moving_scene(2.0, 3.0)
    noisy = np.clip(v.astype(int) + np.random.default_rng(1).integers(-8, 9, v.shape), 0, 255).astype(np.uint8)
    ref = tmp_path / "ref"
    _write_video(ref / "frames", v)
    _write_video(ref / "guidance" / "silhouette", sil.astype(np.uint8) * 255)
    _write_video(ref / "guidance" / "mask", sdi.astype(np.uint8) * 255)
    _write_video(tmp_path / "pred", noisy)
    out = tmp_path / "report.json"
    assert main(["evaluate", str(tmp_path / "pred"), "--reference", str(ref), "--out", str(out), "--quiet"]) == 0
    table = capsys.readouterr().out
    rep = json.loads(out.read_text())
    m = rep["metrics"]
    assert rep["mask"].endswith("silhouette") and rep["sdi_mask"].endswith("guidance/mask")  # found in guidance/
    assert 25 < m["psnr"] < 40 and m["ssim"] < 1 and len(rep["per_frame"]["psnr"]) == 4
    assert m["flicker_pred"] > m["flicker_reference"]  # noise flickers
    assert m["secondary_relative_px_reference"] == pytest.approx(3.0, abs=1.2)
    assert "lpips" in rep["not_computed"]
    assert "psnr_masked" in table and "secondary_relative_px" in table
    (tmp_path / "pred" / "0003.png").unlink()
    assert main(["evaluate", str(tmp_path / "pred"), "--reference", str(ref), "--quiet"]) == 2
    assert "same frames" in capsys.readouterr().err
