"""Weights: save_pretrained/load_models round trip, official-layout files, mismatches, refused pickles."""

from __future__ import annotations

import json
import pickle

import pytest
import torch

from rig2wave.diffusion.models import CLIPConfig, UNetConfig, VAEConfig
from rig2wave.diffusion.weights import (
    OFFICIAL_FILES, load_models, load_unet, read_state_dict, save_pretrained, tiny_models,
)
from rig2wave.errors import WeightsError

TINY = dict(unet_config=UNetConfig.tiny(), vae_config=VAEConfig.tiny(),
            clip_config=CLIPConfig.tiny(embed_dim=32, text_width=32))


@pytest.fixture(scope="module")
def models():
    return tiny_models(seed=0)


def _same(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return list(sa) == list(sb) and all(torch.equal(sa[k], sb[k]) for k in sa)


def _forward(unet, frames=2):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(1, 4, frames, 8, 8, generator=g)
    with torch.no_grad():
        return unet(x, torch.tensor([900]), dwpose=torch.rand(1, 3, frames + 1, 64, 64, generator=g),
                    randomref=torch.randn(1, 4, 1, 8, 8, generator=g))


def test_tiny_models_are_deterministic(models):
    again = tiny_models(seed=0)
    assert _same(models.v_theta, again.v_theta) and _same(models.clip, again.clip)
    assert not _same(models.v_theta.input_blocks, tiny_models(seed=1).v_theta.input_blocks)
    assert models.zero_text.shape == (1, 77, 32)
    assert torch.equal(models.v_theta.zero_y, models.zero_text) and torch.equal(models.u_theta.zero_y, models.zero_text)
    assert models.encode_image(torch.rand(2, 3, 64, 48)).shape == (2, 1, 32)


def test_save_pretrained_round_trip(models, tmp_path):
    out = save_pretrained(models, tmp_path / "tiny")
    meta = json.loads((out / "config.json").read_text())
    assert meta["format_version"] == 1 and meta["v_theta"]["dim"] == 16
    loaded = load_models(out)
    for name in ("v_theta", "u_theta", "vae", "clip"):
        assert _same(getattr(models, name), getattr(loaded, name)), name
    assert torch.equal(loaded.zero_text, models.zero_text)
    torch.testing.assert_close(_forward(loaded.v_theta), _forward(models.v_theta), atol=0, rtol=0)
    half = load_models(out, dtype=torch.bfloat16)
    assert half.v_theta.out[2].weight.dtype == torch.bfloat16 and half.v_theta.zero_y.dtype == torch.bfloat16
    assert half.vae.dtype == torch.float32
    assert _forward(half.v_theta).dtype == torch.bfloat16


def test_pretrained_folder_version_and_missing_file(models, tmp_path):
    out = save_pretrained(models, tmp_path / "tiny")
    cfg = json.loads((out / "config.json").read_text())
    (out / "config.json").write_text(json.dumps(dict(cfg, format_version=99)))
    with pytest.raises(WeightsError, match="format_version 99"):
        load_models(out)
    (out / "config.json").write_text(json.dumps(cfg))
    (out / "vae.safetensors").unlink()
    with pytest.raises(WeightsError, match="vae.safetensors"):
        load_models(out)


def _write_official(models, root, wrap_module=True):
    root.mkdir(parents=True, exist_ok=True)

    def wrap(sd, prefix=""):
        return {("module." if wrap_module else "") + prefix + k: v.clone() for k, v in sd.items()}

    torch.save({"state_dict": wrap(models.u_theta.state_dict())}, root / OFFICIAL_FILES["u_theta"][0])
    torch.save({"state_dict": wrap(models.v_theta.state_dict()), "step": 40000}, root / OFFICIAL_FILES["v_theta"][0])
    sd_ckpt = {"first_stage_model." + k: v.half() for k, v in models.vae.state_dict().items()}
    sd_ckpt["model.diffusion_model.input_blocks.0.0.weight"] = torch.zeros(3)  # ignored: not the VAE
    torch.save({"state_dict": sd_ckpt}, root / OFFICIAL_FILES["vae"][0])
    torch.save(models.clip.state_dict(), root / OFFICIAL_FILES["clip"][0])


def test_official_layout_loads_with_wrapping_prefixes_and_fp16(models, tmp_path):
    _write_official(models, tmp_path / "official")
    loaded = load_models(tmp_path / "official", **TINY)
    assert _same(models.u_theta, loaded.u_theta) and _same(models.v_theta, loaded.v_theta)
    assert _same(models.clip, loaded.clip)
    vae_ref = {k: v.half().float() for k, v in models.vae.state_dict().items()}  # stored fp16, loaded fp32
    assert all(torch.equal(loaded.vae.state_dict()[k], vae_ref[k]) for k in vae_ref)
    torch.testing.assert_close(loaded.zero_text, models.zero_text)  # recomputed from the text tower


def test_missing_official_files_are_listed(models, tmp_path):
    _write_official(models, tmp_path / "official")
    (tmp_path / "official" / OFFICIAL_FILES["vae"][0]).unlink()
    (tmp_path / "official" / OFFICIAL_FILES["clip"][0]).unlink()
    with pytest.raises(WeightsError) as err:
        load_models(tmp_path / "official", **TINY)
    msg = str(err.value)
    assert "v2-1_512-ema-pruned.ckpt" in msg and "open_clip_pytorch_model.bin" in msg
    assert "unianimate_16f_32f" not in msg
    with pytest.raises(WeightsError, match="does not exist"):
        load_models(tmp_path / "nowhere")


def test_mismatching_checkpoint_names_keys_and_file(models, tmp_path):
    sd = models.u_theta.state_dict()
    bad = {k: v for k, v in sd.items() if not k.startswith("out.")}
    bad["input_blocks.0.0.weight"] = torch.zeros(16, 11, 3, 3)
    bad["extra.weight"] = torch.zeros(1)
    path = tmp_path / "bad.pth"
    torch.save({"state_dict": bad}, path)
    with pytest.raises(WeightsError) as err:
        load_unet(path, "unianimate", UNetConfig.tiny())
    msg = str(err.value)
    assert "bad.pth" in msg and "out.2.weight" in msg and "extra.weight" in msg
    assert "input_blocks.0.0.weight: file (16, 11, 3, 3) vs model (16, 12, 3, 3)" in msg and "fix:" in msg
    # the R2W file under the UniAnimate name is recognised
    torch.save(models.v_theta.state_dict(), path)
    with pytest.raises(WeightsError, match="looks like the R2W checkpoint"):
        load_unet(path, "unianimate", UNetConfig.tiny())


class _Evil:
    def __reduce__(self):
        return (print, ("pwned",))


def test_pickle_with_arbitrary_objects_is_refused(tmp_path):
    path = tmp_path / "evil.pth"
    torch.save({"state_dict": {"w": torch.zeros(1)}, "hook": _Evil()}, path)
    with pytest.raises(WeightsError, match="refused"):
        read_state_dict(path)
    with open(tmp_path / "plain.pkl", "wb") as fh:
        pickle.dump({"hook": _Evil()}, fh, protocol=2)
    with pytest.raises(WeightsError, match="refused"):
        read_state_dict(tmp_path / "plain.pkl")
    (tmp_path / "trunc.pth").write_bytes(b"PK\x03\x04truncated")
    with pytest.raises(WeightsError, match="cannot be read"):
        read_state_dict(tmp_path / "trunc.pth")


def test_r2w_from_unianimate_initialises_only_the_coarse_encoder(models, tmp_path):
    path = tmp_path / OFFICIAL_FILES["u_theta"][0]
    torch.save({"state_dict": models.u_theta.state_dict()}, path)
    v = load_unet(path, "r2w", UNetConfig.tiny(), init_coarse_from_unianimate=True)
    su, sv = models.u_theta.state_dict(), v.state_dict()
    shared = [k for k in sv if not k.startswith("coarse_image_embedding")]
    assert len(shared) == len(sv) - 15 and all(torch.equal(sv[k], su[k]) for k in shared)
    assert all(torch.count_nonzero(sv[k]) == 0 for k in sv if k.startswith("coarse_image_embedding_after"))
    assert torch.count_nonzero(sv["coarse_image_embedding.0.weight"]) > 0


def test_load_models_can_start_v_theta_from_unianimate(models, tmp_path):
    _write_official(models, tmp_path / "official")
    (tmp_path / "official" / OFFICIAL_FILES["v_theta"][0]).unlink()
    with pytest.raises(WeightsError, match="rigging2waving_non_ema_00040000.pth"):
        load_models(tmp_path / "official", **TINY)
    loaded = load_models(tmp_path / "official", **TINY, v_theta_from_unianimate=True)
    sv, su = loaded.v_theta.state_dict(), models.u_theta.state_dict()
    assert torch.equal(sv["input_blocks.1.1.proj_in.weight"], su["input_blocks.1.1.proj_in.weight"])
    assert "coarse_image_embedding.0.weight" in sv and torch.equal(loaded.v_theta.zero_y, loaded.zero_text)
