"""rig2wave.io.sheet: PNG atlas pages + TexturePacker/Aseprite JSON-hash frame tables."""

import json

import numpy as np
import pytest
from PIL import Image

from rig2wave.errors import ConfigError, InputError
from rig2wave.io.sheet import MAX_PAGES, SHEET_FORMAT, SheetWriter, frame_durations_ms, sheet_layout


def _frames(n, h=20, w=30, c=4):
    out = []
    for i in range(n):
        f = np.zeros((h, w, c), np.uint8)
        f[..., 0] = i * 9
        f[2:6, 1 + i % 20, 1] = 255
        if c == 4:
            f[..., 3] = 255
        out.append(f)
    return out


def _write(tmp_path, frames, fps=30.0, max_size=4096, hint=True):
    with SheetWriter(tmp_path / "sheet", fps, max_size, num_frames=len(frames) if hint else None, tag="dance") as s:
        for f in frames:
            s.append(f)
    return tmp_path / "sheet"


def _read_back(folder):
    """Every frame cut out of its page by the JSON table, by clip index, and the tables."""
    got, tables = {}, sorted(folder.glob("*.json"))
    metas = []
    for j in tables:
        t = json.loads(j.read_text())
        page = np.asarray(Image.open(folder / t["meta"]["image"]))
        assert list(page.shape[1::-1]) == [t["meta"]["size"]["w"], t["meta"]["size"]["h"]]
        for v in t["frames"].values():
            r = v["frame"]
            got[v["index"]] = (page[r["y"]:r["y"] + r["h"], r["x"]:r["x"] + r["w"]], v["duration"])
        metas.append(t["meta"])
    return got, metas


def test_one_page_round_trip_exact(tmp_path):
    fr = _frames(7)
    folder = _write(tmp_path, fr)
    assert sorted(p.name for p in folder.iterdir()) == ["sheet.json", "sheet.png"]
    got, (meta,) = _read_back(folder)
    assert sorted(got) == list(range(7))
    for i, f in enumerate(fr):
        np.testing.assert_array_equal(got[i][0], f)
    assert [got[i][1] for i in range(7)] == [33, 34, 33, 33, 34, 33, 33]  # frame i at round(1000 i / 30) ms
    assert meta["format"] == "RGBA8888" and meta["sheet_format"] == SHEET_FORMAT and meta["pages"] == 1
    assert meta["frameTags"] == [{"name": "dance", "from": 0, "to": 6, "direction": "forward"}]
    t = json.loads((folder / "sheet.json").read_text())
    assert t["frames"]["frame_0003"]["sourceSize"] == {"w": 30, "h": 20} and not t["frames"]["frame_0003"]["rotated"]
    assert meta["size"] == {"w": 3 * 30, "h": 3 * 20}  # about square: 3 x 3 grid of 30x20 for 7 frames


def test_pages_split_at_max_size_and_deterministic(tmp_path):
    fr = _frames(11, c=3)
    a = _write(tmp_path / "a", fr, max_size=64)  # 2 x 3 frames of 30x20 per 64x64 page -> 2 pages
    names = sorted(p.name for p in a.iterdir())
    assert names == ["sheet-0.json", "sheet-0.png", "sheet-1.json", "sheet-1.png"]
    got, metas = _read_back(a)
    for i, f in enumerate(fr):
        np.testing.assert_array_equal(got[i][0], f)
    assert all(m["size"]["w"] <= 64 and m["size"]["h"] <= 64 for m in metas)
    assert metas[0]["related_multi_packs"] == ["sheet-1.json"] and metas[1]["first_frame"] == 6
    assert metas[0]["format"] == "RGB888"
    b = _write(tmp_path / "b", fr, max_size=64)
    for n in names:
        assert (a / n).read_bytes() == (b / n).read_bytes()
    c = _write(tmp_path / "c", fr, max_size=64, hint=False)  # the length unknown: same pages
    assert sorted(p.name for p in c.iterdir()) == names


def test_refusals_name_the_value_and_the_fix(tmp_path):
    with pytest.raises(ConfigError, match=r"sheet_max_size = 256 is smaller than a 512x300 frame; raise --sheet-max-size"):
        sheet_layout(10, 512, 300, 256)
    per_page = (4096 // 512) ** 2
    with pytest.raises(ConfigError, match=f"needs {MAX_PAGES + 1} pages of 4096x4096.*trim the clip"):
        sheet_layout(per_page * MAX_PAGES + 1, 512, 512, 4096)
    assert sheet_layout(per_page * MAX_PAGES, 512, 512, 4096) == (8, 8, MAX_PAGES)
    with pytest.raises(InputError, match="no frames"):
        SheetWriter(tmp_path / "s", 30).close()


def test_failure_leaves_nothing_and_keeps_the_old_sheet(tmp_path):
    old = _write(tmp_path, _frames(2))
    before = (old / "sheet.png").read_bytes()
    with pytest.raises(RuntimeError):
        with SheetWriter(tmp_path / "sheet", 30, num_frames=3) as s:
            s.append(_frames(1)[0])
            raise RuntimeError("render failed")
    assert (old / "sheet.png").read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["sheet"]


def test_durations_do_not_drift():
    d = frame_durations_ms(300, 30.0)
    assert sum(d) == 10_000 and set(d) == {33, 34}
    assert frame_durations_ms(4, 25.0) == [40, 40, 40, 40]
