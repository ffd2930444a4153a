"""rig2wave edit: a recoloured dress shows in every frame and nothing else changes; M = SDI ∪ edit covers
every pixel that shows the edit; shape edits outside the silhouette are listed; bad inputs are one line."""

import json

import numpy as np
import pytest
from PIL import Image

from rig2wave.animate import AnimateConfig, animate
from rig2wave.assets import example_paths
from rig2wave.build import BuildConfig, build_character
from rig2wave.cli import main
from rig2wave.config import from_dict
from rig2wave.edit import EditConfig, difference_mask, edit_animation
from rig2wave.errors import InputError

DRESS = (214, 64, 98)  # rig2wave.assets.make_example COLORS["dress"]
GREEN = (60, 150, 90)
F = 6


def _png(p):
    return np.asarray(Image.open(p)).astype(np.int16)


@pytest.fixture(scope="module")
def anim(tmp_path_factory):
    ex = example_paths()
    cfg = from_dict(BuildConfig, {"drawing": {"image": str(ex["drawing"]), "joints": str(ex["joints"]),
                                              "hair_front": str(ex["hair_front"]), "sdi_front": str(ex["sdi_front"]),
                                              "sdi_back": str(ex["sdi_back"])},
                                  "reconstruct": {"grid_resolution": 96}})
    ch = build_character(cfg)
    acfg = from_dict(AnimateConfig, {"size": "96x96", "formats": ["png"], "glb": False, "motion": {"end": F}})
    return animate(ch, "dance", acfg, tmp_path_factory.mktemp("anim") / "anim")


@pytest.fixture(scope="module")
def recoloured(anim, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("edit")
    img = np.asarray(Image.open(anim / "character" / "image.png").convert("RGB")).copy()
    dress = np.abs(img.astype(int) - DRESS).max(axis=2) < 30
    img[dress] = GREEN
    Image.fromarray(img).save(tmp / "edited.png")
    out, report = edit_animation(anim, tmp / "edited.png", tmp / "out")
    return out, report, int(dress.sum())


def test_recoloured_dress_in_every_frame_and_nothing_else(anim, recoloured):
    out, report, n_dress = recoloured
    assert report["edited_px"] == n_dress and report["outside_silhouette_px"] == 0 and report["needs_refine"] == []
    for f in range(F):
        n = f"{f:04d}.png"
        c0, c1 = _png(anim / "guidance/coarse" / n), _png(out / "guidance/coarse" / n)
        m0, m1 = _png(anim / "guidance/mask" / n) > 0, _png(out / "guidance/mask" / n) > 0
        f0, f1 = _png(anim / "frames" / n), _png(out / "frames" / n)
        assert np.array_equal(_png(anim / "guidance/silhouette" / n), _png(out / "guidance/silhouette" / n))
        assert np.array_equal(_png(anim / "guidance/depth" / n), _png(out / "guidance/depth" / n))  # same geometry
        dress = np.abs(c0 - DRESS).max(axis=2) < 20
        assert dress.sum() > 100
        # inside the edit: the dress is green in this frame
        green = np.abs(c1 - GREEN).max(axis=2) < 20
        assert (dress & green).sum() >= 0.98 * dress.sum(), f
        # outside the edit mask M: coarse render and final frame bit-identical
        outside = ~m1
        assert np.array_equal(c0[outside], c1[outside]) and np.array_equal(f0[outside], f1[outside]), f
        # M = SDI ∪ edit: the SDI part is kept, and every pixel that shows the dress is in M
        assert not (m0 & ~m1).any() and not (dress & ~m1).any(), f
        changed = np.abs(c1 - c0).max(axis=2) > 0
        assert changed.sum() > 0.9 * dress.sum() and not (changed & ~m1).any(), f
        cm = _png(out / "guidance/coarse_masked" / n)
        assert (cm[m1] == 0).all()


def test_reference_and_edit_files(anim, recoloured):
    out, report, _ = recoloured
    ref = _png(out / "guidance/ref/image.png")
    assert (np.abs(ref - DRESS).max(axis=2) < 20).sum() == 0 and (np.abs(ref - GREEN).max(axis=2) < 20).sum() > 200
    char = _png(out / "character" / "image.png")
    assert (np.abs(char - GREEN).max(axis=2) < 20).sum() > 0.9 * report["edited_px"]
    e = json.loads((out / "edit" / "edit.json").read_text())
    assert e["edited_px"] == report["edited_px"]
    assert np.load(out / "edit" / "edit_weight.npy").max() == pytest.approx(1.0)
    run = json.loads((out / "run.json").read_text())
    assert run["edit"]["edited_px"] == report["edited_px"] and run["config"]["size"] == "96x96"
    # the source animation is untouched
    assert not (anim / "edit").exists()


def test_shape_edit_outside_silhouette_is_listed(anim, tmp_path):
    img = np.asarray(Image.open(anim / "character" / "image.png").convert("RGB")).copy()
    img[5:25, 10:40] = (0, 0, 255)  # a blob on the paper, far from the character
    Image.fromarray(img).save(tmp_path / "shape.png")
    assert main(["edit", str(anim), "--drawing", str(tmp_path / "shape.png"), "--out", str(tmp_path / "o"),
                 "--quiet"]) == 0
    e = json.loads((tmp_path / "o" / "edit" / "edit.json").read_text())
    assert e["outside_silhouette_px"] == 600 and e["inside_silhouette_px"] == 0
    assert e["needs_refine"][0]["bbox"] == [10, 5, 39, 24]
    assert _png(tmp_path / "o" / "edit" / "outside_silhouette.png").sum() == 600 * 255
    # the reference shows the shape edit where the front camera sees it (for refine), the frames cannot
    assert e["reference_shows_shape_edit"] is True
    blue = lambda img: np.abs(img[..., :3] - (0, 0, 255)).max(axis=2) < 60  # noqa: E731
    ref = _png(tmp_path / "o" / "guidance/ref/image.png")
    assert blue(ref).sum() >= 4 and not blue(_png(anim / "guidance/ref/image.png")).any()
    assert not blue(_png(tmp_path / "o" / "guidance/coarse/0000.png")).any()


def test_bad_inputs_are_one_line(anim, tmp_path, capsys):
    same = anim / "character" / "image.png"
    with pytest.raises(InputError, match="does not differ"):
        edit_animation(anim, same, tmp_path / "o1")
    Image.new("RGB", (40, 30), "white").save(tmp_path / "small.png")
    assert main(["edit", str(anim), "--drawing", str(tmp_path / "small.png"), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rig2wave: error:") and "40x30" in err and "character/image.png" in err
    (tmp_path / "notimg.png").write_text("hello")
    assert main(["edit", str(anim), "--drawing", str(tmp_path / "notimg.png"), "--out", str(tmp_path / "o3")]) == 2
    assert main(["edit", str(tmp_path), "--drawing", str(same), "--out", str(tmp_path / "o4")]) == 2
    assert main(["edit", str(anim), "--drawing", str(same), "--out", str(anim)]) == 2  # never over the input
    assert not any((tmp_path / f"o{i}").exists() for i in range(1, 5))


def test_difference_mask_exact():
    a = np.full((6, 8, 3), 200, np.uint8)
    b = a.copy()
    b[1:3, 1:4] = (200, 230, 200)  # 6 px changed by 30
    b[5, 7] = (0, 0, 0)  # one speck
    b[4, 0] = (210, 210, 210)  # below tolerance
    d = difference_mask(a, b, tolerance=24, min_area_px=2)
    assert d.sum() == 6 and d[1:3, 1:4].all()
    assert difference_mask(a, b, 24, 1).sum() == 7
    with pytest.raises(Exception):
        from rig2wave.config import validate
        validate(EditConfig(tolerance=300))
