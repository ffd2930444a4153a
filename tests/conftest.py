"""Shared fixtures. Tests that read ../shared/data skip cleanly when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("RIG2WAVE_SHARED", REPO.parent / "shared"))
AD_EXAMPLES = SHARED / "data" / "animated_drawings" / "examples"
SHARED_CHARACTERS = ["char1", "char2", "char3"]
SHARED_BVH = ["cmu1/jumping_jacks.bvh", "fair1/dab.bvh", "fair1/jumping.bvh"]


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data/animated_drawings/examples, or skip."""
    if not AD_EXAMPLES.is_dir():
        pytest.skip("../shared/data is not present (only in the project's own checkouts)")
    return AD_EXAMPLES


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
