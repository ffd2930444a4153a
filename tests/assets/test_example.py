"""The bundled example: files present, small, reproducible, and consistent with what was drawn."""

from __future__ import annotations

import numpy as np
import yaml

from rig2wave.assets import example_paths
from rig2wave.assets import make_example as mk
from rig2wave.io.files import read_image, read_mask


def test_paths_exist_and_small():
    paths = example_paths()
    assert set(paths) == {"drawing", "hair_front", "sdi_front", "sdi_back", "joints"}
    assert sum(p.stat().st_size for p in paths.values()) < 200_000


def test_committed_files_match_generator(tmp_path):
    fresh = mk.write_example(tmp_path)
    shipped = example_paths()
    for key, path in fresh.items():
        if path.suffix == ".png":
            assert np.array_equal(read_image(path), read_image(shipped[key])), key
        else:
            assert path.read_text() == shipped[key].read_text()


def test_drawing_content():
    paths = example_paths()
    rgba = read_image(paths["drawing"])
    assert rgba.shape == (512, 512, 4)
    fg = rgba[..., 3] > 0
    assert np.all(rgba[~fg, :3] == 255)  # white paper around the character
    ex = mk.render_example()
    assert np.array_equal(fg, ex.mask)
    # outlines are in the line colour; the fill-only rendering differs only on them
    assert np.all(rgba[ex.line_mask, :3] == mk.LINE_COLOR)
    fills = mk.render_example(outlines=False).image
    assert np.array_equal(fills[~ex.line_mask], rgba[..., :3][~ex.line_mask])
    for key in ("hair_front", "sdi_front", "sdi_back"):
        m = read_mask(paths[key])
        assert m.any()
    assert not (read_mask(paths["hair_front"]) & ~fg).any()
    assert not (read_mask(paths["sdi_front"]) & ~fg).any()
    # hair falls below the shoulders, to mid-back
    hair_rows = np.nonzero(read_mask(paths["hair_front"]).any(axis=1))[0]
    assert hair_rows.max() > mk.JOINTS["right_shoulder"][1] + 60


def test_arm_torso_gap_open():
    fg = mk.render_example().mask
    for side in ("right", "left"):
        ex, ey = mk.JOINTS[f"{side}_elbow"]
        hx, hy = mk.JOINTS[f"{side}_hand"]
        # a row below the elbow, between the arm and the body, is background
        y = (ey + hy) // 2
        x_arm = (ex + hx) // 2
        x_body = mk.CX
        lo, hi = sorted((x_arm, x_body))
        assert (~fg[y, lo:hi]).sum() > 10, side


def test_char_cfg_format(shared_data):
    ours = yaml.safe_load(example_paths()["joints"].read_text())
    ad = yaml.safe_load((shared_data / "characters" / "char1" / "char_cfg.yaml").read_text())
    assert set(ours) == set(ad) == {"width", "height", "skeleton"}
    assert [j["name"] for j in ours["skeleton"]] == [j["name"] for j in ad["skeleton"]]
    assert [j["parent"] for j in ours["skeleton"]] == [j["parent"] for j in ad["skeleton"]]
    fg = mk.render_example().mask
    for j in ours["skeleton"]:
        x, y = j["loc"]
        assert fg[y, x], j["name"]
