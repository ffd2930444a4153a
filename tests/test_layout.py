"""The test tree has no __init__.py files (rootdir-relative imports), so module basenames must be unique."""

from collections import Counter
from pathlib import Path


def test_test_module_basenames_unique():
    names = Counter(p.name for p in Path(__file__).parent.rglob("*.py") if p.name != "conftest.py")
    dupes = [n for n, c in names.items() if c > 1]
    assert not dupes, f"rename these test modules, pytest cannot import two of the same name: {dupes}"
