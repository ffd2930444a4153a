"""Where the project's shared test data lives (import this module, never ``conftest``: several
conftest modules exist and ``from conftest import ...`` picks whichever was imported last)."""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("RIG2WAVE_SHARED", REPO.parent / "shared"))
AD_EXAMPLES = SHARED / "data" / "animated_drawings" / "examples"
SHARED_CHARACTERS = ["char1", "char2", "char3"]
SHARED_BVH = ["cmu1/jumping_jacks.bvh", "fair1/dab.bvh", "fair1/jumping.bvh"]
