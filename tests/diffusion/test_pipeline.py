"""refine(): guidance folder -> refined frames/video/C_inpainted/run.json, with fake models on the CPU."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from fakes import FakeModels, write_guidance  # noqa: E402

from rig2wave.diffusion.pipeline import Guidance, RefineConfig, model_mask, refine, replace  # noqa: E402
from rig2wave.diffusion.sdi import SDIConfig, StagePlan  # noqa: E402
from rig2wave.errors import ConfigError, InputError  # noqa: E402
from rig2wave.io.files import read_image  # noqa: E402

SMALL = dict(model_size=(64, 128), steps=10, alpha=0.9, beta=0.5)


def cfg_of(**kw):
    return replace(RefineConfig(), **{**SMALL, **kw})


def frames(out):
    return [read_image(p) for p in sorted((out / "frames").glob("*.png"))]


def test_model_mask_convention():
    sdi = np.array([[[True, False, False]]])
    sil = np.array([[[True, True, False]]])
    assert model_mask(sdi, sil, True).tolist() == [[[True, False, True]]]  # SDI ∪ background
    assert model_mask(sdi, sil, False).tolist() == [[[True, False, False]]]  # SDI only


def test_refine_outputs_and_determinism(tmp_path):
    anim = write_guidance(tmp_path / "anim", num_frames=5)
    out = refine(anim, None, cfg_of(), seed=3, models=FakeModels())
    assert out == anim / "refined"
    f1 = frames(out)
    assert len(f1) == 5 and f1[0].shape == (64, 64, 3)
    assert len(list((out / "inpainted").glob("*.png"))) == 5
    assert (out / "video.mp4").stat().st_size > 0
    assert read_image(out / "preview.png").shape == (3 * 64, 4 * 64, 3)  # C / C_inpainted / refined
    rec = json.loads((out / "run.json").read_text())
    plan = StagePlan.of(SDIConfig(steps=10, alpha=0.9, beta=0.5))
    theory = 2 * sum(plan.forwards_per_branch("bld_rs_rd").values())
    assert rec["forwards_total"] == theory == 2 * (2 * 10 + 9 - 2 * 5)
    assert rec["windows"][0]["frames"] == [0, 5] and rec["mask"] == "M = SDI ∪ background"
    assert rec["config"]["seed"] == 3
    # same seed -> identical frames; another seed -> different frames
    out2 = refine(anim, None, cfg_of(), out_dir=tmp_path / "again", seed=3, models=FakeModels())
    assert all(np.array_equal(a, b) for a, b in zip(f1, frames(out2)))
    out3 = refine(anim, None, cfg_of(), out_dir=tmp_path / "other", seed=4, models=FakeModels())
    assert not all(np.array_equal(a, b) for a, b in zip(f1, frames(out3)))
    # C_inpainted keeps the coarse render where M = 0 (character body outside the SDI region)
    g = Guidance(anim)
    C = g.frames("coarse", 0, 1)[0]
    keep = g.frames("silhouette", 0, 1)[0] & ~g.frames("mask", 0, 1)[0]
    inp = read_image(out / "inpainted" / "0000.png")
    inner = keep.copy()  # away from the seam, where resizing mixes pixels
    inner[:, :-1] &= keep[:, 1:]
    inner[:, 1:] &= keep[:, :-1]
    inner[:-1] &= keep[1:]
    inner[1:] &= keep[:-1]
    assert np.abs(inp[inner].astype(int) - C[inner]).max() <= 1


def test_empty_mask_sdi_equals_plain_sampling(tmp_path):
    anim = write_guidance(tmp_path / "anim", num_frames=3, sdi=False)
    kw = dict(mask_background=False)
    sdi = refine(anim, None, cfg_of(**kw), out_dir=tmp_path / "sdi", models=FakeModels())
    plain = refine(anim, None, cfg_of(variant="wo_sdi", **kw), out_dir=tmp_path / "plain", models=FakeModels())
    assert all(np.array_equal(a, b) for a, b in zip(frames(sdi), frames(plain)))
    assert not (plain / "inpainted").exists()


def test_long_video_windows_condition_on_previous_inpainted(tmp_path):
    anim = write_guidance(tmp_path / "anim", num_frames=7)
    models = FakeModels()
    out = refine(anim, None, cfg_of(context=4, overlap=2), models=models)
    rec = json.loads((out / "run.json").read_text())
    assert [w["frames"] for w in rec["windows"]] == [[0, 4], [2, 6], [3, 7]]
    assert len(frames(out)) == 7 and len(list((out / "inpainted").glob("*.png"))) == 7
    # first conditional v_theta call of each window: window 2's frames 0-1 (video frames 2-3) are known
    per_window = 2 * (10 - 5) + 2 * 10  # v_theta calls per window (stages 1-2 + stage 3, CFG pairs)
    firsts = [models.v_theta.calls[k * per_window]["coarse"] for k in range(3)]
    assert firsts[0][0, 3].sum() > 0  # SDI ∪ background mask on window 1
    assert torch.equal(firsts[1][0, 3, :2], torch.zeros_like(firsts[1][0, 3, :2]))
    assert firsts[1][0, 3, 2:].sum() > 0
    # ... and their coarse input is window 1's C_inpainted (stage-3 input of window 1, frames 2-3)
    stage3_w1 = models.v_theta.calls[per_window - 2]["coarse"]
    assert torch.equal(firsts[1][0, :3, :2], stage3_w1[0, :3, 2:4])
    # the last window (shifted back) shares frames 3-5 with the earlier ones
    assert torch.equal(firsts[2][0, 3, :3], torch.zeros_like(firsts[2][0, 3, :3]))


def test_preview_x0_every_step(tmp_path):
    anim = write_guidance(tmp_path / "anim", num_frames=2)
    out = refine(anim, None, cfg_of(preview_x0=True), models=FakeModels())
    names = sorted(p.name for p in (out / "preview_x0" / "w00").glob("*.png"))
    assert len(names) == (10 - 5) + 10
    assert names[0] == "00_stage1_t901.png" and names[-1] == "09_stage3_t001.png"
    assert read_image(out / "preview_x0" / "w00" / names[0]).shape == (16, 2 * 16, 3)


def test_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="not an animation folder"):
        refine(tmp_path, None, cfg_of(), models=FakeModels())
    anim = write_guidance(tmp_path / "anim", num_frames=3)
    (anim / "guidance" / "pose" / "0001.png").unlink()
    with pytest.raises(InputError, match="pose/0001.png"):
        refine(anim, None, cfg_of(), models=FakeModels())
    with pytest.raises(ConfigError, match="model_size"):
        cfg_of(model_size=(100, 128))
    with pytest.raises(ConfigError, match="overlap"):
        cfg_of(context=4, overlap=4)


def test_failed_run_keeps_earlier_output(tmp_path):
    anim = write_guidance(tmp_path / "anim", num_frames=2)
    out = refine(anim, None, cfg_of(), models=FakeModels())
    before = frames(out)

    class Broken(FakeModels):
        def encode_image(self, images):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        refine(anim, None, cfg_of(), models=Broken())
    assert all(np.array_equal(a, b) for a, b in zip(before, frames(out)))


def test_pose_maps_are_resized_nearest(tmp_path, monkeypatch):
    """The pose maps (and P_ref) reach the model with only the palette's colours: nearest resizing, as the
    released loader; bilinear would blend limb colours into new ones at every edge."""
    import rig2wave.diffusion.pipeline as pipeline

    anim = write_guidance(tmp_path / "anim", num_frames=2)
    seen = []
    real = pipeline.sample_sdi

    def spy(v, u, inp, *a, **k):
        seen.append(inp.dwpose)
        return real(v, u, inp, *a, **k)

    monkeypatch.setattr(pipeline, "sample_sdi", spy)
    refine(anim, None, cfg_of(model_size=(128, 192)), seed=0, models=FakeModels())
    src = np.concatenate([read_image(p).reshape(-1, 3) for p in sorted((anim / "guidance" / "pose").glob("*.png"))])
    palette = {tuple(c) for c in np.unique(src, axis=0)}
    got = np.rint(seen[0][0].permute(1, 2, 3, 0).reshape(-1, 3).numpy() * 255).astype(np.uint8)
    assert {tuple(c) for c in np.unique(got, axis=0)} <= palette
    assert len(palette) >= 2
