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


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny models gain nothing from threads; on a shared CPU torch's default threads slow them 10-50x."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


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
