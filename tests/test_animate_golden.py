"""Golden frames of ``animate``: one small image per output kind (final frame, coarse C, mask M, pose P,
depth, silhouette) of the bundled example character, compared with the images the code wrote before the
render hot path was optimised (issue 12), within the tolerances stated in TOLERANCE.

The example is built at test time (about 2 s), so a change of the *build* (reconstruction, weights)
also moves these frames; after such an intended change, regenerate the goldens with

    PYTHONPATH=src python tests/test_animate_golden.py --update

and look at them (tests/data/golden/) before committing.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parent / "data" / "golden"

#: output kind -> path inside the animation folder of the golden frame
KINDS = {"final": "frames/{f:04d}.png", "coarse": "guidance/coarse/{f:04d}.png", "mask": "guidance/mask/{f:04d}.png",
         "pose": "guidance/pose/{f:04d}.png", "depth": "guidance/depth/{f:04d}.png",
         "silhouette": "guidance/silhouette/{f:04d}.png"}

#: The frame compared (the last of the clip: dynamics have acted for a few frames).
FRAME = 3

#: kind -> (largest fraction of differing pixels, largest mean absolute difference in grey levels / depth
#: units of 1/65534 of the depth range, 0.04 mm here). The pose image is geometry only: exact. With the
#: simplified render mesh (4000 faces instead of 62668 at this size) the frames measured 0.012 / 1.04
#: (final), 0.006 / 0.36 (coarse), 0.0024 / 0.61 (mask), 0.0016 / 0.42 (silhouette), depth 2.6 mm mean.
#: With the lines' distances from the 5x5 chamfer transform (rig2wave.style.stylize.DISTANCE_MASK, within 0.12 px
#: of the exact one) the final frame measured 0.0154 / 1.20 (antialiased line edges move by <= 0.12 px).
TOLERANCE = {"final": (0.04, 3.0), "coarse": (0.03, 2.0), "mask": (0.01, 2.5), "pose": (0.0, 0.0),
             "depth": (0.03, 100.0), "silhouette": (0.01, 2.5)}


def render_golden_frames(out: Path) -> dict[str, np.ndarray]:
    """Build the bundled example and animate 4 frames of the built-in 'wave' (dynamics auto, lines on)
    at 128x128; -> kind -> image of frame FRAME."""
    from rig2wave import runtime
    from rig2wave.animate import AnimateConfig, animate
    from rig2wave.assets import example_paths
    from rig2wave.build import BuildConfig, build_character
    from rig2wave.config import from_dict
    from rig2wave.motion import MotionConfig

    runtime.QUIET = True
    p = example_paths()
    bcfg = from_dict(BuildConfig, {"drawing": {"image": str(p["drawing"]), "joints": str(p["joints"]),
                                               "hair_front": str(p["hair_front"]), "sdi_front": str(p["sdi_front"]),
                                               "sdi_back": str(p["sdi_back"])}})
    character = build_character(bcfg)
    cfg = AnimateConfig(size="128x128", formats=("png",), glb=False, motion=MotionConfig(start=40, end=44))
    animate(character, "wave", cfg, out / "anim")
    return {k: read_png(out / "anim" / v.format(f=FRAME)) for k, v in KINDS.items()}


def read_png(path: Path) -> np.ndarray:
    """The PNG's pixels as stored (uint16 for the depth)."""
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im)


def compare(kind: str, got: np.ndarray, want: np.ndarray) -> tuple[float, float]:
    """(fraction of pixels that differ, mean absolute difference) of two images of one kind."""
    assert got.shape == want.shape and got.dtype == want.dtype, (kind, got.shape, want.shape)
    d = np.abs(got.astype(np.float64) - want.astype(np.float64))
    if d.ndim == 3:
        d = d.max(-1)
    tol = 3 if got.dtype == np.uint8 else 256  # rounding-level differences (depth: 1 cm) are not "differing"
    return float((d > tol).mean()), float(d.mean())


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    return render_golden_frames(tmp_path_factory.mktemp("golden"))


@pytest.mark.parametrize("kind", list(KINDS))
def test_frames_match_golden(frames, kind):
    path = GOLDEN / f"{kind}.png"
    assert path.is_file(), f"golden {path} is missing; see this module's docstring"
    frac, mad = compare(kind, frames[kind], read_png(path))
    max_frac, max_mad = TOLERANCE[kind]
    assert frac <= max_frac and mad <= max_mad, (f"{kind}: {frac:.4f} of the pixels differ (<= {max_frac}), "
                                                 f"mean abs difference {mad:.2f} (<= {max_mad})")


def test_compare_detects_a_changed_frame(frames):
    """The comparison is not vacuous: a frame shifted by 3 pixels is outside the final frame's tolerance."""
    f = frames["final"]
    frac, mad = compare("final", np.roll(f, 3, axis=1), f)
    assert frac > TOLERANCE["final"][0] or mad > TOLERANCE["final"][1]


if __name__ == "__main__" and "--update" in sys.argv:
    import tempfile

    from rig2wave.io.png import write_png

    GOLDEN.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for kind, img in render_golden_frames(Path(tmp)).items():
            write_png(GOLDEN / f"{kind}.png", img)
            print(f"wrote {GOLDEN / kind}.png {img.shape} {img.dtype}")
