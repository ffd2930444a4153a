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
