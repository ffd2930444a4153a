"""``evaluate`` with the learned metrics (tiny random networks): against the reference image (the paper's
protocol) and a reference video, per clip and per dataset, and the multi-method table (Markdown, CSV, PNG,
strict JSON)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

pytest.importorskip("torch")

from rig2wave.cli import main  # noqa: E402
from rig2wave.evaluation import EvaluateConfig, evaluate  # noqa: E402
from rig2wave.evaluation.deep import DeepConfig, DeepMetrics  # noqa: E402
from rig2wave.evaluation.fid import feature_stats  # noqa: E402
from rig2wave.evaluation.report import read_video  # noqa: E402
from rig2wave.evaluation.models import tiny_metric_nets  # noqa: E402
from rig2wave.evaluation.table import PALETTE, bar_chart, table_rows, to_markdown  # noqa: E402
from rig2wave.io.files import read_image, write_image  # noqa: E402

H, W, F = 48, 40, 4


@pytest.fixture(scope="module")
def deep():
    return DeepMetrics(tiny_metric_nets(seed=0), DeepConfig(batch_size=3))


def _character(seed=0):
    import cv2

    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.integers(0, 256, (H, W, 3)).astype(np.uint8), (0, 0), 1.2)
    sil = np.zeros((H, W), bool)
    sil[8:42, 12:30] = True
    img = np.where(sil[..., None], tex, np.uint8(255))
    return img, sil


def _animation(folder, noise=0.0, seed=0, still=False):
    """A fake animation folder: frames/ (the character shifted 1 px per frame, plus noise), guidance/ with
    silhouettes, SDI masks and ref/image.png + ref/mask.png (the rest pose)."""
    img, sil = _character(seed)
    rng = np.random.default_rng(100 + seed)
    for f in range(F):
        s = 0 if still else f
        frame = np.roll(img, s, axis=1)
        m = np.roll(sil, s, axis=1)
        if noise:
            frame = np.clip(frame + rng.normal(0, noise, frame.shape), 0, 255).astype(np.uint8)
        write_image(folder / "frames" / f"{f:04d}.png", frame)
        write_image(folder / "guidance" / "silhouette" / f"{f:04d}.png", m)
        sdi = np.zeros_like(m)
        sdi[8:16] = m[8:16]
        write_image(folder / "guidance" / "mask" / f"{f:04d}.png", sdi)
    write_image(folder / "guidance" / "ref" / "image.png", img)
    write_image(folder / "guidance" / "ref" / "mask.png", sil)
    return folder


def test_against_the_reference_image_identical_frames_give_exact_values(tmp_path, deep):
    anim = _animation(tmp_path / "anim", still=True)  # every frame is the reference drawing
    rep = evaluate(EvaluateConfig(pred=str(anim)), deep)
    m = rep["metrics"]
    assert rep["against"] == "image" and rep["reference"].endswith("ref/image.png")
    assert rep["reference_mask"].endswith("ref/mask.png")
    assert m["lpips"] == 0.0 and m["lpips_masked"] == 0.0
    assert m["clip_similarity"] == pytest.approx(1.0, abs=1e-6) and m["clip_similarity_masked"] == pytest.approx(1.0, abs=1e-6)
    # 4 identical frames vs the image: no spread, no offset, up to float32 round-off of batch 3 vs batch 1 (~4e-9)
    assert m["fid"] == pytest.approx(0.0, abs=1e-6)
    assert "psnr" not in m and "psnr" in rep["not_computed"] and m["flicker_pred"] == 0.0
    moving = evaluate(EvaluateConfig(pred=str(_animation(tmp_path / "moving"))), deep)["metrics"]
    noisy = evaluate(EvaluateConfig(pred=str(_animation(tmp_path / "noisy", noise=30))), deep)["metrics"]
    assert 0 < moving["lpips"] < noisy["lpips"] and 1 > moving["clip_similarity"] > noisy["clip_similarity"]
    assert 0 < moving["fid"] < noisy["fid"]


def test_against_a_reference_video_and_strict_json(tmp_path, deep):
    ref = _animation(tmp_path / "ref")
    rep = evaluate(EvaluateConfig(pred=str(ref), reference=str(ref)), deep)
    m = rep["metrics"]
    assert rep["against"] == "video" and m["lpips"] == 0.0 and m["clip_similarity"] == pytest.approx(1.0, abs=1e-6)
    frames = read_video(ref)[0]
    tr = np.trace(feature_stats(deep.inception(frames))[1])
    assert abs(m["fid"]) <= 1e-5 * 2 * tr  # stated tolerance (sqrtm of a rank-3 covariance product)
    assert m["ssim"] == pytest.approx(1.0)
    assert m["psnr"] is None and rep["null_values"]["metrics.psnr"] == "inf"  # identical frames
    assert rep["per_frame"]["psnr"] == [None] * F and "4 of 4" in rep["null_values"]["per_frame.psnr"]
    json.dumps(rep, allow_nan=False)
    noisy = evaluate(EvaluateConfig(pred=str(_animation(tmp_path / "noisy", noise=20)), reference=str(ref)),
                     deep)["metrics"]
    assert noisy["lpips"] > 0 and noisy["fid"] > 0 and noisy["clip_similarity"] < 1 and 20 < noisy["psnr"] < 30


def test_a_dataset_of_clips_pools_fid_and_weights_frames(tmp_path, deep):
    ds = tmp_path / "ds"
    _animation(ds / "a", seed=0)
    _animation(ds / "b", seed=1, noise=10)
    rep = evaluate(EvaluateConfig(pred=str(ds)), deep)
    assert rep["num_clips"] == 2 and rep["num_frames"] == 2 * F and [c["pred"][-1] for c in rep["clips"]] == ["a", "b"]
    per = [c["metrics"]["lpips"] for c in rep["clips"]]
    assert rep["metrics"]["lpips"] == pytest.approx(np.mean(per))  # equal frame counts: the clips' mean
    # dataset FID: all 8 frames against the 2 distinct reference images, not a mean of per-clip FIDs
    assert rep["metrics"]["fid"] > 0 and rep["metrics"]["fid"] != pytest.approx(np.mean([c["metrics"]["fid"] for c in rep["clips"]]))
    json.dumps(rep, allow_nan=False)


def test_without_networks_the_learned_metrics_say_why(tmp_path):
    rep = evaluate(EvaluateConfig(pred=str(_animation(tmp_path / "anim"))))
    assert "lpips" not in rep["metrics"] and "--metric-weights" in rep["not_computed"]["fid"]


def test_cli_table_one_row_per_method(tmp_path, deep, monkeypatch, capsys):
    import rig2wave.commands.evaluate as cmd

    monkeypatch.setattr(cmd, "load_deep", lambda *a, **k: deep)
    runs = [_animation(tmp_path / n, noise=s) for n, s in (("clean", 0), ("noisy", 15), ("noisier", 45))]
    table, out = tmp_path / "t" / "table.md", tmp_path / "t" / "report.json"
    argv = ["evaluate", *map(str, runs), "--reference", str(runs[0] / "guidance" / "ref" / "image.png"),
            "--label", "coarse render", "--label", "refine w/o SDI", "--label", "refine with SDI",
            "--metric-weights", str(tmp_path), "--table", str(table), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    md = table.read_text()
    lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    assert lines[0].startswith("| method | LPIPS ↓ | FID ↓ | CLIP ↑ |") and len(lines) == 2 + 3
    assert "PSNR" not in lines[0]  # against an image: no PSNR column
    assert md in capsys.readouterr().out
    rows = list(csv.DictReader((tmp_path / "t" / "table.csv").open()))
    assert [r["method"] for r in rows] == ["coarse render", "refine w/o SDI", "refine with SDI"]
    lp = [float(r["lpips"]) for r in rows]
    assert lp[0] < lp[1] < lp[2] and rows[0]["psnr"] == ""
    png = read_image(tmp_path / "t" / "table.png")
    assert png.ndim == 3 and all((png == np.array(c, np.uint8)).all(-1).any() for c in PALETTE[:3])
    rep = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert [r["label"] for r in rep["runs"]] == ["coarse render", "refine w/o SDI", "refine with SDI"]
    assert rep["table"][2]["lpips"] == pytest.approx(lp[2])
    before = table.read_text()
    assert main(argv) == 2  # the table exists: refused, nothing replaced
    assert "exists; pass --overwrite" in capsys.readouterr().err and table.read_text() == before
    assert main(argv + ["--overwrite"]) == 0


def test_markdown_and_chart_mark_missing_values():
    reports = [{"metrics": {"lpips": 0.1, "fid": None}}, {"metrics": {"lpips": 0.3, "fid": 12.5}}]
    rows = table_rows(reports, ["a", "b|c"])
    md = to_markdown(rows)
    assert "| a | 0.1000 | – | – |" in md and "| b\\|c | 0.3000 | 12.50 | – |" in md  # the paper's 3 columns always
    assert "PSNR" not in md
    img = bar_chart(rows)
    assert img.shape[1] == 3 * 300 and img.dtype == np.uint8  # LPIPS, FID, CLIP panels (CLIP all n/a)


def test_reference_resolution_and_one_line_errors(tmp_path, deep, capsys):
    anim = _animation(tmp_path / "anim")
    big = tmp_path / "big.png"  # a reference image of another size: resampled for LPIPS only
    write_image(big, np.repeat(np.repeat(_character()[0], 2, axis=0), 2, axis=1))
    rep = evaluate(EvaluateConfig(pred=str(anim), reference=str(big)), deep)
    assert rep["reference_resized_for_lpips"] and rep["reference_mask"] is None and rep["metrics"]["lpips"] > 0
    refs = tmp_path / "refs"  # a dataset's references named after its clips
    write_image(refs / "a.png", _character(0)[0])
    ds = tmp_path / "ds"
    _animation(ds / "a")
    assert evaluate(EvaluateConfig(pred=str(ds), reference=str(refs)), deep)["clips"][0]["reference"].endswith("a.png")
    bare = tmp_path / "bare"
    write_image(bare / "0000.png", _character()[0])
    for argv, msg in ((["evaluate", str(bare)], "no guidance/ref/image.png"),
                      (["evaluate", str(ds), "--reference", str(anim)], "one reference video"),
                      (["evaluate", str(anim), str(bare), "--label", "x"], "1 --label value(s) for 2 run(s)"),
                      (["evaluate", str(anim), "--metrics", "lpips,psnr"], "unknown ['psnr']"),
                      (["evaluate", str(anim), "--metric-weights", str(tmp_path / "none")], "is not a folder")):
        assert main(argv + ["--quiet"]) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err


def test_reading_a_clip_in_chunks_gives_the_same_figures(tmp_path, deep):
    """Long videos are read chunk_frames at a time; pairs across chunk borders count once, as in one piece."""
    ref = _animation(tmp_path / "ref")
    pred = _animation(tmp_path / "pred", noise=12)
    whole = evaluate(EvaluateConfig(pred=str(pred), reference=str(ref)), deep)["metrics"]
    chunked = evaluate(EvaluateConfig(pred=str(pred), reference=str(ref), chunk_frames=3), deep)["metrics"]
    assert whole.keys() == chunked.keys() and "secondary_relative_px_reference" in whole and "fid" in whole
    for k in whole:
        assert chunked[k] == pytest.approx(whole[k], rel=1e-5, abs=1e-9), k
