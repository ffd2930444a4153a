# %% [markdown]
# # rig2wave from Python
#
# A notebook-style walk through the Python API (run it as a script, `python docs/examples/api.py [OUT]`,
# or cell by cell in an editor that understands `# %%` cells). `rig2wave.build` and `rig2wave.animate`
# are the entry points the `rig2wave build` / `rig2wave animate` commands call, with the same options.

# %%
import sys
from pathlib import Path

import numpy as np

import rig2wave
from rig2wave.assets import example_paths

OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "rig2wave-api-example")
paths = example_paths()  # the bundled example: a drawing, its char_cfg.yaml, a hair mask, SDI masks

# %% [markdown]
# ## 1. Build a character from a drawing
# Returns a `rig2wave.Character` (mesh, skeleton, skin weights, textures); `out=` also writes the
# character folder that `rig2wave animate` and `rig2wave.load_character` read.

# %%
character = rig2wave.build(paths["drawing"], joints=paths["joints"], hair_front=paths["hair_front"],
                           sdi_front=paths["sdi_front"], sdi_back=paths["sdi_back"], out=OUT / "character")
print(character.mesh.num_vertices, "vertices,", character.skeleton.num_joints, "joints")

# %% [markdown]
# ## 2. Animate it
# Any `AnimateConfig` field is a keyword (nested ones as dicts); `config=` takes a whole AnimateConfig.
# No progress bars unless `progress=True`.

# %%
anim = rig2wave.animate(character, "wave", out=OUT / "wave", size="128x128", motion={"end": 12},
                        formats=("png", "mp4"))
print(anim.num_frames, "frames at", anim.fps, "fps,", anim.size, "pixels; video:", anim.mp4)
print("seconds per stage:", anim.timings_s)

# %% [markdown]
# ## 3. Frames and guidance, loaded lazily
# `anim.frames[i]` reads one PNG; `.array()` stacks the clip; the guidance sequences the diffusion stage
# consumes are under `anim.guidance` (coarse, mask, coarse_masked, pose, depth, silhouette).

# %%
clip = anim.frames.array()  # (F, H, W, 3) uint8
depth = anim.guidance["depth"][0]  # (H, W) uint16, 0 = background
mask = anim.guidance["mask"].array() > 0  # (F, H, W) SDI region (True = regenerate)
print(clip.shape, depth.dtype, f"{mask.mean():.1%} of the pixels are to be regenerated")
print("dynamics:", anim.record["dynamics"].get("secondary_motion_px"))

# %% [markdown]
# ## 4. Without an output folder
# With `out=None` the animation lives in a temporary folder for as long as the returned object does
# (`keep_temporary(dest)` moves it somewhere permanent). A character folder works as input too.

# %%
quick = rig2wave.animate(OUT / "character", "jump", size="96x96", motion={"end": 6}, formats=("png",),
                         write_guidance=False, dynamics={"preset": "bouncy"})
print(quick.path, np.asarray(quick.frames).shape)
