"""Full-size models, built on the meta device, have exactly the official checkpoints' keys and shapes."""

from __future__ import annotations

import json

import pytest
import torch

from rig2wave.diffusion.models import (
    AutoencoderKL, CLIPConfig, OpenCLIP, UNetConfig, VAEConfig, VideoUNet, parameter_count,
    spatial_trainable_parameter_names,
)

UNETS = [("unianimate", "unianimate_unet.tsv", 1_416_564_300), ("r2w", "r2w_unet.tsv", 1_416_564_588)]


def _meta(build):
    with torch.device("meta"):
        return build()


def _header(path):
    return json.loads(path.read_text().splitlines()[0][1:])


@pytest.mark.parametrize("variant,name,count", UNETS)
def test_unet_state_dict_matches_manifest(manifests, read_rows, variant, name, count):
    rows = read_rows(manifests / name)
    model = _meta(lambda: VideoUNet(UNetConfig.full(), variant))
    got = [(k, tuple(v.shape)) for k, v in model.state_dict().items()]
    assert got == [(k, s) for k, s, _ in rows]  # key for key, shape for shape, same order
    assert parameter_count(model) == count == _header(manifests / name)["total_params"]
    assert len(got) == 1544
    assert all(r[2][0] == "float32" for r in rows) and next(model.parameters()).dtype == torch.float32


@pytest.mark.parametrize("variant,name,count", UNETS)
def test_trainable_selection_matches_manifest(manifests, read_rows, variant, name, count):
    rows = read_rows(manifests / name)
    model = _meta(lambda: VideoUNet(UNetConfig.full(), variant))
    want = [k for k, _, rest in rows if rest[1] == "1"]
    got = spatial_trainable_parameter_names(model)
    assert got == want
    header = _header(manifests / name)
    assert len(got) == header["trainable_in_r2w_tensors"]
    sd = model.state_dict()
    assert sum(sd[k].numel() for k in got) == header["trainable_in_r2w_params"]


def test_vae_state_dict_matches_manifest(manifests, read_rows):
    rows = read_rows(manifests / "sd21_vae.tsv")
    model = _meta(lambda: AutoencoderKL(VAEConfig.full()))
    assert [(k, tuple(v.shape)) for k, v in model.state_dict().items()] == [(k, s) for k, s, _ in rows]
    assert parameter_count(model) == 83_653_863
    assert all(rest[1] == "first_stage_model." + k for k, _, rest in rows)  # what load_vae strips


def test_clip_state_dict_matches_manifest(manifests, read_rows):
    rows = read_rows(manifests / "openclip_vith14.tsv")
    model = _meta(lambda: OpenCLIP(CLIPConfig.full()))
    assert [(k, tuple(v.shape)) for k, v in model.state_dict().items()] == [(k, s) for k, s, _ in rows]
    assert parameter_count(model) == 986_109_441
    assert parameter_count(model.visual) == 632_076_800


def test_full_unet_meta_forward_shapes():
    """The forward interface of the manifest README (B=1, F=2 here, 768x512 pixels) on the meta device."""
    model = _meta(lambda: VideoUNet(UNetConfig.full(), "r2w"))
    with torch.device("meta"):
        x = torch.empty(1, 4, 2, 96, 64)
        out = model(x, torch.tensor([949]), image=torch.empty(1, 1, 1024), dwpose=torch.empty(1, 3, 3, 768, 512),
                    randomref=torch.empty(1, 4, 2, 96, 64), coarse_image=torch.empty(1, 4, 2, 768, 512))
    assert tuple(out.shape) == (1, 4, 2, 96, 64)


def _fake_checkpoint(rows, key_column=None):
    """Meta tensors with the manifest's keys (or its checkpoint_key column) and shapes: a stand-in for the
    user's real multi-GB file, checked through the same unwrap / prefix / key-check code the loaders use."""
    return {(rest[key_column] if key_column is not None else k): torch.empty(s, device="meta")
            for k, s, rest in rows}


@pytest.mark.parametrize("variant,name,count", UNETS)
def test_official_unet_checkpoint_layouts_pass_the_loader_checks(manifests, read_rows, variant, name, count):
    from rig2wave.diffusion.weights import check_unet_state_dict, unwrap_state_dict

    sd = _fake_checkpoint(read_rows(manifests / name))
    model = _meta(lambda: VideoUNet(UNetConfig.full(), variant))
    for wrapped in ({"state_dict": sd, "step": 40000}, {"module." + k: v for k, v in sd.items()}, sd):
        check_unet_state_dict(model, unwrap_state_dict(wrapped, name), name)
    other = _meta(lambda: VideoUNet(UNetConfig.full(), "r2w" if variant == "unianimate" else "unianimate"))
    from rig2wave.errors import WeightsError

    with pytest.raises(WeightsError, match="looks like the"):
        check_unet_state_dict(other, sd, name)


def test_official_vae_and_clip_checkpoints_pass_the_loader_checks(manifests, read_rows, to_hf):
    from rig2wave.diffusion.models import convert_hf_clip_state_dict
    from rig2wave.diffusion.weights import check_state_dict, unwrap_state_dict, vae_state_dict

    ckpt = _fake_checkpoint(read_rows(manifests / "sd21_vae.tsv"), key_column=1)
    ckpt["model.diffusion_model.out.2.weight"] = torch.empty(4, 320, 3, 3, device="meta")  # SD UNet: ignored
    ckpt["cond_stage_model.model.ln_final.weight"] = torch.empty(1024, device="meta")
    vae = _meta(lambda: AutoencoderKL(VAEConfig.full()))
    check_state_dict(vae, vae_state_dict(unwrap_state_dict({"state_dict": ckpt}, "v2-1")), "v2-1", "vae", "")
    clip_sd = _fake_checkpoint(read_rows(manifests / "openclip_vith14.tsv"))
    clip = _meta(lambda: OpenCLIP(CLIPConfig.full()))
    check_state_dict(clip, unwrap_state_dict(clip_sd, "clip"), "clip", "clip", "")
    hf = to_hf(clip_sd)
    assert len(hf) == 910 + 1  # the documented HF entry count, plus a legacy position_ids buffer
    check_state_dict(clip, convert_hf_clip_state_dict(hf), "hf", "clip", "")
