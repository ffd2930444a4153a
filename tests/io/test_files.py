import numpy as np
import pytest

from rig2wave.errors import InputError
from rig2wave.io.files import atomic_dir, atomic_path, read_image, read_mask, write_image


def test_atomic_path_failure_keeps_old(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("new")
            raise RuntimeError("boom")
    assert p.read_text() == "old"
    assert [x.name for x in tmp_path.iterdir()] == ["a.txt"]


def test_atomic_dir_replaces_only_on_success(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    (d / "keep.txt").write_text("1")
    (d / "run.json").write_text('{"format_version": 1, "rig2wave": "0", "command": "x"}')  # an earlier output
    with pytest.raises(ValueError):
        with atomic_dir(d) as tmp:
            (tmp / "new.txt").write_text("2")
            raise ValueError
    assert (d / "keep.txt").exists() and not (d / "new.txt").exists()
    with atomic_dir(d) as tmp:
        (tmp / "new.txt").write_text("2")
    assert (d / "new.txt").exists() and not (d / "keep.txt").exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out"]


def test_read_image_errors(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(InputError, match="bad.png"):
        read_image(bad)
    with pytest.raises(InputError, match="does not exist"):
        read_image(tmp_path / "nope.png")
    with pytest.raises(InputError, match="is a folder"):
        read_image(tmp_path)


def test_read_mask_roundtrip(tmp_path):
    m = np.zeros((32, 40), np.uint8)
    m[5:10, 7:20] = 255
    write_image(tmp_path / "m.png", m)
    got = read_mask(tmp_path / "m.png")
    assert got.shape == (32, 40) and got.sum() == 5 * 13


def test_atomic_outputs_have_usual_permissions(tmp_path):
    import os
    import stat

    from rig2wave.io.files import write_text

    p = write_text(tmp_path / "x.txt", "hi")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask


def test_atomic_dir_has_usual_permissions(tmp_path):
    import os
    import stat

    umask = os.umask(0)
    os.umask(umask)
    with atomic_dir(tmp_path / "d") as tmp:
        (tmp / "a").write_text("1")
    assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o777 & ~umask
