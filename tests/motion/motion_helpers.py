"""Test skeletons: a canonical character in A-pose (1.7 m, feet on y = 0) and one made from a
source motion's own rest pose."""

from __future__ import annotations

import numpy as np

from rig2wave.domain import Skeleton, canonical_parents, canonical_skeleton_names
from rig2wave.motion.source import SourceMotion

#: plausible A-pose joint positions (metres), character's left = +X, facing +Z
A_POSE = {
    "hips": (0.0, 0.95, 0.0), "spine": (0.0, 1.08, -0.01), "chest": (0.0, 1.28, 0.0),
    "neck": (0.0, 1.45, 0.0), "head": (0.0, 1.55, 0.01), "head_top": (0.0, 1.70, 0.0),
    "nose": (0.0, 1.57, 0.10), "right_eye": (-0.035, 1.62, 0.08), "left_eye": (0.035, 1.62, 0.08),
    "right_ear": (-0.08, 1.59, 0.0), "left_ear": (0.08, 1.59, 0.0),
    "right_shoulder": (-0.04, 1.40, 0.0), "right_arm": (-0.18, 1.40, 0.0),
    "right_forearm": (-0.38, 1.20, 0.0), "right_hand": (-0.57, 1.01, 0.0),
    "left_shoulder": (0.04, 1.40, 0.0), "left_arm": (0.18, 1.40, 0.0),
    "left_forearm": (0.38, 1.20, 0.0), "left_hand": (0.57, 1.01, 0.0),
    "right_up_leg": (-0.10, 0.90, 0.0), "right_leg": (-0.11, 0.50, 0.01), "right_foot": (-0.12, 0.08, 0.0),
    "left_up_leg": (0.10, 0.90, 0.0), "left_leg": (0.11, 0.50, 0.01), "left_foot": (0.12, 0.08, 0.0),
}


def a_pose_skeleton() -> Skeleton:
    names = canonical_skeleton_names()
    return Skeleton(names, canonical_parents(names), np.array([A_POSE[n] for n in names]))


def skeleton_from_source(src: SourceMotion) -> Skeleton:
    """The canonical skeleton whose rest pose is the source's rest pose (mapped joints only)."""
    names = [n for n in canonical_skeleton_names() if n in src.joint_map]
    from rig2wave.domain import CANONICAL_JOINTS
    parent_of = dict(CANONICAL_JOINTS)
    par = []
    for n in names:
        p = parent_of[n]
        while p is not None and p not in names:
            p = parent_of[p]
        par.append(-1 if p is None else names.index(p))
    rest = src.rest_positions()
    return Skeleton(names, np.array(par), np.array([rest[src.index(src.joint_map[n])] for n in names]))
