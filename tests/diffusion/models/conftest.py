"""Fixtures for the model tests: the checkpoint manifests in ../shared/interfaces (skip when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

INTERFACES = Path(__file__).resolve().parents[3].parent / "shared" / "interfaces"


def read_manifest(path: Path) -> list[tuple[str, tuple[int, ...], list[str]]]:
    """(key, shape, other columns) rows of a manifest .tsv, in state_dict order."""
    rows = []
    for line in path.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        key, shape, *rest = line.split("\t")
        rows.append((key, tuple(int(s) for s in shape.split(",")) if shape else (), rest))
    return rows



@pytest.fixture(scope="session")
def read_rows():
    """The ``read_manifest`` function, for tests."""
    return read_manifest


@pytest.fixture(scope="session")
def manifests() -> Path:
    import os

    root = Path(os.environ.get("RIG2WAVE_SHARED", INTERFACES.parent)) / "interfaces"
    if not (root / "unianimate_unet.tsv").is_file():
        pytest.skip("../shared/interfaces (checkpoint manifests) is not present")
    return root


def _to_hf(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The documented open_clip -> HF CLIPModel mapping, written out independently of the converter."""
    hf = {"text_model.embeddings.position_ids": torch.arange(77)[None]}
    top = {"token_embedding.weight": "text_model.embeddings.token_embedding.weight",
           "positional_embedding": "text_model.embeddings.position_embedding.weight",
           "ln_final.weight": "text_model.final_layer_norm.weight", "ln_final.bias": "text_model.final_layer_norm.bias",
           "logit_scale": "logit_scale", "visual.conv1.weight": "vision_model.embeddings.patch_embedding.weight",
           "visual.class_embedding": "vision_model.embeddings.class_embedding",
           "visual.positional_embedding": "vision_model.embeddings.position_embedding.weight",
           "visual.ln_pre.weight": "vision_model.pre_layrnorm.weight", "visual.ln_pre.bias": "vision_model.pre_layrnorm.bias",
           "visual.ln_post.weight": "vision_model.post_layernorm.weight",
           "visual.ln_post.bias": "vision_model.post_layernorm.bias"}
    block = {"ln_1": "layer_norm1", "attn.out_proj": "self_attn.out_proj", "ln_2": "layer_norm2",
             "mlp.c_fc": "mlp.fc1", "mlp.c_proj": "mlp.fc2"}
    for k, v in sd.items():
        if k in top:
            hf[top[k]] = v
        elif k == "text_projection":
            hf["text_projection.weight"] = v.t()
        elif k == "visual.proj":
            hf["visual_projection.weight"] = v.t()
        else:
            tower = "vision_model" if k.startswith("visual.") else "text_model"
            rest = k.split("resblocks.", 1)[1]
            idx, sub = rest.split(".", 1)
            base = f"{tower}.encoder.layers.{idx}."
            if sub.startswith("attn.in_proj_"):
                leaf = "weight" if sub.endswith("weight") else "bias"
                for name, part in zip(("q", "k", "v"), v.chunk(3, dim=0)):
                    hf[f"{base}self_attn.{name}_proj.{leaf}"] = part
            else:
                mod, leaf = sub.rsplit(".", 1)
                hf[f"{base}{block[mod]}.{leaf}"] = v
    return hf


@pytest.fixture(scope="session")
def to_hf():
    """open_clip state_dict -> Hugging Face CLIPModel state_dict (the documented mapping, written out
    independently of ``convert_hf_clip_state_dict``)."""
    return _to_hf
