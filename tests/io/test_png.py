"""The fast PNG encoder decodes (with Pillow) to exactly the input, for every supported kind."""

import io

import numpy as np
import pytest
from PIL import Image

from rig2wave.io.png import encode_png, write_png


@pytest.mark.parametrize("shape,dtype", [((7, 5), np.uint8), ((7, 5), np.uint16), ((7, 5, 3), np.uint8),
                                         ((7, 5, 4), np.uint8), ((9, 1, 3), np.uint8), ((9, 1), np.uint8), ((1, 4, 3), np.uint8)])
@pytest.mark.parametrize("deflater", ["isal", "zlib"])
def test_round_trip_exact(shape, dtype, deflater, monkeypatch):
    """Both deflaters (ISA-L where installed, zlib without it) write PNGs that decode to the input, the same
    bytes for the same image."""
    import rig2wave.io.png as png

    if deflater == "zlib":
        monkeypatch.setattr(png, "_isal", None)
    elif png._isal is None:
        pytest.skip("isal is not installed")
    rng = np.random.default_rng(0)
    img = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    img[2:4] = img[1:2]  # repeated rows (the Up filter's zeros) and wrap-around differences
    data = encode_png(img)
    dec = np.asarray(Image.open(io.BytesIO(data)))
    assert dec.shape == img.shape and np.array_equal(dec.astype(dtype), img)
    assert encode_png(img.copy()) == data  # deterministic


def test_write_png_file(tmp_path):
    img = np.zeros((4, 6, 3), np.uint8)
    img[1, 2] = (10, 200, 30)
    write_png(tmp_path / "a.png", img)
    assert np.array_equal(np.asarray(Image.open(tmp_path / "a.png").convert("RGB")), img)


def test_refuses_unsupported():
    with pytest.raises(ValueError, match="unsupported"):
        encode_png(np.zeros((3, 3, 2), np.uint8))
    with pytest.raises(ValueError, match="unsupported"):
        encode_png(np.zeros((3, 3), np.float32))
