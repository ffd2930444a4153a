"""Test skeletons: the reference A-pose character and one made from a source's own rest pose."""

from __future__ import annotations

import numpy as np

from rig2wave.domain import CANONICAL_JOINTS, Skeleton, canonical_skeleton_names
from rig2wave.motion.library import reference_skeleton
from rig2wave.motion.source import SourceMotion


def a_pose_skeleton() -> Skeleton:
    return reference_skeleton()


def skeleton_from_source(src: SourceMotion) -> Skeleton:
    """The canonical skeleton whose rest pose is the source's rest pose (mapped joints only)."""
    names = [n for n in canonical_skeleton_names() if n in src.joint_map]
    parent_of = dict(CANONICAL_JOINTS)
    par = []
    for n in names:
        p = parent_of[n]
        while p is not None and p not in names:
            p = parent_of[p]
        par.append(-1 if p is None else names.index(p))
    rest = src.rest_positions()
    return Skeleton(names, np.array(par), np.array([rest[src.index(src.joint_map[n])] for n in names]))
