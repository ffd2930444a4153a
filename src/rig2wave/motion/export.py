"""The retargeted motion as a BVH file (``rig2wave animate --export-bvh FILE``).

The character's rest skeleton is the BVH hierarchy (offsets in centimetres, the unit Blender and most
``bvh`` parsers expect; the face points, which follow the head rigidly, are left out and the head top is
the head's End Site); every joint gets three rotation channels (ZXY, the common order), the root also
its position. rig2wave's local rotations
are relative to a rest pose with world-aligned joint frames, which is exactly BVH's convention (a zero
frame is the rest pose), so the file replays the motion exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig2wave.domain import LANDMARK_JOINTS, Motion, Skeleton
from rig2wave.errors import InputError
from rig2wave.io.bone_names import bone_names
from rig2wave.motion.bvh import write_bvh

#: landmarks left out of the BVH (they follow the head rigidly); head_top stays as the head's End Site
FACE_POINTS = frozenset(LANDMARK_JOINTS - {"head_top"})
#: BVH length unit: centimetres per metre
BVH_SCALE = 100.0


def check_export_path(path: str | Path, protect=(), overwrite: bool = False) -> Path:
    """Refuse an export path that is a folder, one of the inputs, an existing file unless ``overwrite``
    (the one rule of single-file outputs, rig2wave.io.files.check_out_file), or whose folder is missing;
    returns it as a Path."""
    from rig2wave.io.files import check_out_file

    p = check_out_file(path, [q for q in protect if q is not None], overwrite=overwrite, what="--export-bvh")
    if not p.parent.exists():
        raise InputError(f"--export-bvh '{p}': folder '{p.parent}' does not exist; create it or choose another")
    return p


def export_motion_bvh(path: str | Path, skeleton: Skeleton, motion: Motion, names: str = "rig2wave") -> Path:
    """Write ``motion`` on ``skeleton`` as a BVH file (atomically); ``names``: bone name style
    (rig2wave.io.bone_names)."""
    keep = [j for j, n in enumerate(skeleton.names) if n not in FACE_POINTS]  # rigid with the head
    new = {j: k for k, j in enumerate(keep)}
    parents = np.array([-1 if skeleton.parents[j] < 0 else new[int(skeleton.parents[j])] for j in keep])
    end_site = np.array([skeleton.names[j] in LANDMARK_JOINTS for j in keep])  # head_top: the head's End Site
    return write_bvh(path, bone_names([skeleton.names[j] for j in keep], names), parents, skeleton.offsets()[keep],
                     motion.rotations[:, keep].astype(np.float64), motion.root_positions.astype(np.float64),
                     motion.fps, order="ZXY", end_site=end_site, scale=BVH_SCALE)
