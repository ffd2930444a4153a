"""prepare_drawing end to end, its config, and its input errors (no traceback, file and fix named)."""

from __future__ import annotations

import struct
import sys
import zlib

import numpy as np
import pytest

from rig2wave.assets import example_paths
from rig2wave.assets import make_example as mk
from rig2wave.config import from_dict
from rig2wave.domain import CANONICAL_JOINTS, Drawing
from rig2wave.drawing import DrawingConfig, prepare_drawing
from rig2wave.errors import ConfigError, InputError
from rig2wave.io.files import write_image


def _cfg(**kw) -> DrawingConfig:
    p = example_paths()
    base = dict(image=str(p["drawing"]), joints=str(p["joints"]), hair_front=str(p["hair_front"]),
                sdi_front=str(p["sdi_front"]), sdi_back=str(p["sdi_back"]))
    base.update(kw)
    return DrawingConfig(**base)


def test_prepare_example():
    d = prepare_drawing(_cfg())
    ex = mk.render_example()
    assert isinstance(d, Drawing) and d.size == (512, 512)
    assert d.image.dtype == np.uint8 and d.image.shape == (512, 512, 3)
    assert np.array_equal(d.mask, ex.mask) and d.meta["mask_source"] == "alpha"
    assert np.array_equal(d.hair_front, ex.hair_front) and np.array_equal(d.sdi_front, ex.sdi_front)
    assert np.array_equal(d.sdi_back, ex.sdi_back & ex.mask) and d.hair_right is None
    for m in (d.mask, d.contour_mask, d.hair_front, d.sdi_front, d.sdi_back):
        assert m.dtype == np.bool_ and m.shape == (512, 512)
    assert list(d.joints2d) == [n for n, _ in CANONICAL_JOINTS]
    assert all(v.dtype == np.float32 and v.shape == (2,) for v in d.joints2d.values())
    assert np.abs(d.line_color.astype(int) - mk.LINE_COLOR).max() <= 5
    assert abs(d.line_width_px - mk.LINE_WIDTH_PX) < 0.7
    assert np.all(d.image_nc[~d.mask] == 255)


def test_prepare_paper_drawing_auto_everything(tmp_path):
    ex = mk.render_example()
    img = ex.image.copy()
    img[~ex.mask] = (236, 230, 214)  # cream paper, no alpha
    write_image(tmp_path / "d.png", img)
    d = prepare_drawing(DrawingConfig(image=str(tmp_path / "d.png"), seg_grow_px=0))
    assert d.meta == {"mask_source": "segmentation", "joints_source": "auto", "hair_source": "none",
                      "image_size": [512, 512]}
    assert (d.mask & ex.mask).sum() / (d.mask | ex.mask).sum() > 0.99
    assert np.all(d.image[~d.mask] == 255)


def test_prepare_is_deterministic():
    a, b = prepare_drawing(_cfg(joints=None)), prepare_drawing(_cfg(joints=None))
    assert np.array_equal(a.image_nc, b.image_nc) and np.array_equal(a.contour_mask, b.contour_mask)
    assert all(np.array_equal(a.joints2d[n], b.joints2d[n]) for n in a.joints2d)


def _png_header_only(path, w, h):
    """A PNG whose header claims w x h pixels, with a tiny (invalid) body: opening it must not allocate."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 16))
                     + chunk(b"IEND", b""))
    return path


def test_bad_inputs(tmp_path):
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(b"\x89PNG\r\n\x1a\nthis is not an image")
    with pytest.raises(InputError, match=r"corrupt\.png' cannot be read as an image.*PNG or JPEG"):
        prepare_drawing(DrawingConfig(image=str(corrupt)))
    huge = _png_header_only(tmp_path / "huge.png", 20000, 20000)
    with pytest.raises(InputError, match=r"huge\.png' is 20000x20000 pixels.*resize"):
        prepare_drawing(DrawingConfig(image=str(huge)))
    with pytest.raises(InputError, match="does not exist"):
        prepare_drawing(DrawingConfig(image=str(tmp_path / "missing.png")))
    with pytest.raises(InputError, match="no drawing given"):
        prepare_drawing(DrawingConfig())
    small = tmp_path / "small.png"
    write_image(small, np.zeros((256, 300), np.uint8))
    with pytest.raises(InputError, match=r"small\.png' is 300x256 pixels but the drawing.* is 512x512"):
        prepare_drawing(_cfg(mask=str(small)))
    empty = tmp_path / "empty.png"
    write_image(empty, np.zeros((512, 512), np.uint8))
    with pytest.raises(InputError, match=r"empty\.png' is empty"):
        prepare_drawing(_cfg(mask=str(empty)))
    full = tmp_path / "full.png"
    write_image(full, np.full((512, 512), 255, np.uint8))
    with pytest.raises(InputError, match=r"full\.png' selects 100.0%.*inverted"):
        prepare_drawing(_cfg(mask=str(full)))
    inverted = tmp_path / "inv_sdi.png"
    write_image(inverted, ~mk.render_example().sdi_front)
    with pytest.raises(InputError, match=r"inv_sdi\.png' has .*% of its pixels outside"):
        prepare_drawing(_cfg(sdi_front=str(inverted)))
    blank = tmp_path / "blank.png"
    write_image(blank, np.full((128, 128, 3), 255, np.uint8))
    with pytest.raises(InputError, match=r"automatic foreground of drawing .*blank\.png' is empty.*--mask"):
        prepare_drawing(DrawingConfig(image=str(blank)))


def test_config():
    cfg = from_dict(DrawingConfig, {"image": "a.png", "seg_grow_px": 1, "line_color_tol": None})
    assert cfg.seg_grow_px == 1 and cfg.line_color_tol is None
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(DrawingConfig, {"imgae": "a.png"})
    with pytest.raises(ConfigError, match="inpaint_radius_px"):
        from_dict(DrawingConfig, {"inpaint_radius_px": 0})
    with pytest.raises(ConfigError, match="extra_joints"):
        from_dict(DrawingConfig, {"extra_joints": "maybe"})


def test_imports_without_torch():
    import subprocess

    code = "import sys, rig2wave.drawing, rig2wave.assets; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_prepare_every_shared_character(shared_data):
    for char in ("char1", "char2", "char3"):
        d = shared_data / "characters" / char
        drawing = prepare_drawing(DrawingConfig(image=str(d / "texture.png"), joints=str(d / "char_cfg.yaml")))
        assert drawing.meta["mask_source"] == "segmentation" and drawing.meta["joints_source"] == "char_cfg"
        for n, (x, y) in drawing.joints2d.items():
            assert drawing.mask[int(round(y)), int(round(x))], (char, n)
        assert drawing.contour_mask.any() and 1.0 <= drawing.line_width_px <= 25.0


def test_a_character_cut_by_the_page_border_is_named(tmp_path, capsys):
    from rig2wave.assets.testset import EXTRA_SPECS, write_character

    spec = next(s for s in EXTRA_SPECS if s.name == "touching_border")
    files = write_character(spec, tmp_path / "c", seed=0)
    prepare_drawing(DrawingConfig(image=str(files["drawing"])))
    err = capsys.readouterr()
    lines = [l for l in (err.out + err.err).splitlines() if "page's" in l]
    assert len(lines) == 1 and "touches the page's top and bottom border" in lines[0] and "--mask" in lines[0]
    prepare_drawing(DrawingConfig(image=str(files["drawing"]), mask=str(files["mask"])))  # a given mask: no word
    err = capsys.readouterr()
    assert "page's" not in err.out + err.err


def test_an_opaque_page_with_an_alpha_channel_is_segmented(tmp_path, capsys):
    """A drawing saved with an alpha channel that is opaque over the whole page (but a margin or a corner) is
    segmented from its page, with a note; before, the alpha was the mask: '100 % of the image' (an error) or
    the white page itself ('no head'). A cut-out (transparent around the character) still uses its alpha."""
    from rig2wave.assets.testset import SPECS, draw
    from rig2wave.io.files import write_image

    d = draw(SPECS[0], seed=0)
    for name, clear in (("corner", np.s_[:2, :2]), ("margin", np.s_[:, :40])):
        alpha = np.full(d.mask.shape, 255, np.uint8)
        alpha[clear] = 0
        path = write_image(tmp_path / f"{name}.png", np.dstack([d.image, alpha]))
        got = prepare_drawing(DrawingConfig(image=str(path)))
        assert got.meta["mask_source"] == "segmentation", name
        assert (got.mask & d.mask).sum() / (got.mask | d.mask).sum() >= 0.9
        assert "a page, not a cut-out" in capsys.readouterr().err
    cut = write_image(tmp_path / "cut.png", np.dstack([d.image, d.mask.astype(np.uint8) * 255]))
    got = prepare_drawing(DrawingConfig(image=str(cut)))
    assert got.meta["mask_source"] == "alpha" and np.array_equal(got.mask, d.mask)


def test_plain_drawing_gets_the_hair_found_by_colour(tmp_path, capsys):
    """Without a hair mask, hair_source "colour" layers the character with the hair its automatic joints found
    by colour (said in a message and in the meta); the default "given" keeps the plain drawing without a hair
    layer (a note names the hair found); a drawing whose head shows no hair colour (a stick figure, AnimatedDrawings' char1) or too little
    of it (HAIR_LAYER_MIN_SHARE) gets none."""
    from pathlib import Path

    from rig2wave.assets.testset import SPECS, draw

    spec = {s.name: s for s in SPECS}
    d = draw(spec["bob_skirt_raised"], seed=0)
    write_image(tmp_path / "bob.png", d.image)
    got = prepare_drawing(DrawingConfig(image=str(tmp_path / "bob.png"), hair_source="colour"))
    assert got.meta["hair_source"] == "colour" and got.hair_front is not None
    assert not (got.hair_front & ~got.mask).any()
    assert (got.hair_front & d.hair_front).sum() >= 0.7 * d.hair_front.sum()
    assert "found by its colour" in capsys.readouterr().err
    plain = prepare_drawing(DrawingConfig(image=str(tmp_path / "bob.png")))
    assert plain.hair_front is None and plain.meta["hair_source"] == "none"
    assert "drawing.hair_source: colour" in capsys.readouterr().err
    assert np.array_equal(plain.joints2d["head"], got.joints2d["head"])
    write_image(tmp_path / "hair.png", d.hair_front.astype(np.uint8) * 255)
    given = prepare_drawing(DrawingConfig(image=str(tmp_path / "bob.png"), hair_front=str(tmp_path / "hair.png")))
    assert given.meta["hair_source"] == "mask file"
    p = draw(spec["ponytail_skirt"], seed=0)  # only a fringe's 1.3 % is found: no layer
    write_image(tmp_path / "pony.png", p.image)
    pony = prepare_drawing(DrawingConfig(image=str(tmp_path / "pony.png"), hair_source="colour"))
    assert pony.meta["hair_source"] == "none"
    s = draw(spec["stick_arm_up"], seed=0)
    write_image(tmp_path / "stick.png", s.image)
    stick = prepare_drawing(DrawingConfig(image=str(tmp_path / "stick.png"), hair_source="colour"))
    assert stick.hair_front is None and stick.meta["hair_source"] == "none"
    with pytest.raises(ConfigError, match="hair_source"):
        DrawingConfig(image="x.png", hair_source="colour!").validate()
    char1 = Path(__file__).parents[2] / ".." / "shared" / "data" / "animated_drawings" / "examples" / "characters"
    if (char1 / "char1" / "texture.png").is_file():
        c = prepare_drawing(DrawingConfig(image=str(char1 / "char1" / "texture.png"), hair_source="colour"))
        assert c.hair_front is None and c.meta["hair_source"] == "none"
