"""Shared fixtures. Tests that read ../shared/data skip cleanly when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from shared_paths import AD_EXAMPLES, REPO, SHARED, SHARED_BVH, SHARED_CHARACTERS  # noqa: F401

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

try:  # tiny models are overhead-bound: one thread is 10-50x faster than two on a busy 2-core machine
    import torch

    torch.set_num_threads(1)
except ImportError:  # the geometric half is tested without torch too
    pass


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data/animated_drawings/examples, or skip."""
    if not AD_EXAMPLES.is_dir():
        pytest.skip("../shared/data is not present (only in the project's own checkouts)")
    return AD_EXAMPLES


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(autouse=True)
def _not_quiet():
    """The CLI's --quiet sets the process-wide ``runtime.QUIET``; in-process CLI tests must not leak it."""
    from rig2wave import runtime

    yield
    runtime.QUIET = False
