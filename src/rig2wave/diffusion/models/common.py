"""Small helpers shared by the model modules."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from torch import nn


@contextlib.contextmanager
def seeded_init(seed: int | None) -> Iterator[None]:
    """Make module construction (PyTorch's default init uses the global RNG) depend only on ``seed``.

    The global RNG state is restored afterwards, so building a model never perturbs other code.
    ``seed=None`` leaves the global RNG alone (normal unseeded construction).
    """
    if seed is None:
        yield
        return
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        yield


def zero_(module: nn.Module, enabled: bool = True) -> nn.Module:
    """Set every parameter of ``module`` to zero (the official zero-initialised layers); returns it."""
    if enabled:
        with torch.no_grad():
            for p in module.parameters():
                p.zero_()
    return module


def parameter_count(module: nn.Module) -> int:
    """Number of scalar parameters (works on the meta device)."""
    return sum(p.numel() for p in module.parameters())
