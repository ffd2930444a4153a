"""BVH files of one motion written in other exporters' conventions (tests/motion).

The built-in walk (Y-up, metres, A-pose rest) is re-expressed with: its rest pose laid along another
axis (as Rokoko lays it along +X) and stood up again in the frames, a T-pose rest, a Z-up file and
centimetres. The posed joint positions never change, so a reader that understands the file gets back
exactly the original motion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig2wave.motion import rotations as rot
from rig2wave.motion.bvh import write_bvh
from rig2wave.motion.library import builtin_source
from rig2wave.motion.source import UP_BASIS, SourceMotion

#: rest-pose orientation -> rotation taking the upright rest onto it (world axes)
REST_TURN = {"upright": np.eye(3), "along_x": rot.axis_rotation("Z", -np.pi / 2),
             "along_z": rot.axis_rotation("X", np.pi / 2)}


def _subtree(parents: np.ndarray, j: int) -> list[int]:
    out = [j]
    for c in range(j + 1, len(parents)):
        if parents[c] in out:
            out.append(c)
    return out


def re_rest(s: SourceMotion, joint: str, Q: np.ndarray) -> SourceMotion:
    """The same posed motion with the rest pose of ``joint``'s subtree turned by Q (3, 3): the offsets
    below it turn by Q, its local rotation becomes L Q^T, those below it Q L Q^T (world W' = W Q^T)."""
    j0 = s.index(joint)
    sub = _subtree(s.parents, j0)
    off, R, T = s.offsets.copy(), s.rotations.copy(), s.translations.copy()
    for j in sub:
        if j == j0:
            R[:, j] = R[:, j] @ Q.T
        else:
            off[j] = Q @ off[j]
            T[:, j] = T[:, j] @ Q.T
            R[:, j] = Q @ R[:, j] @ Q.T
    return SourceMotion(s.names, s.parents, off, R, T, s.fps, s.joint_map, s.end_site, dict(s.meta))


def t_pose(s: SourceMotion) -> SourceMotion:
    """The A-pose rest's arms raised to horizontal (the posed motion unchanged)."""
    P = s.rest_positions()
    for side, sgn in (("Left", 1.0), ("Right", -1.0)):
        a, b = s.index(f"{side}Arm"), s.index(f"{side}ForeArm")
        Q = rot.swing(P[b] - P[a], np.array([sgn, 0.0, 0.0]))
        s = re_rest(s, f"{side}Arm", Q)
    return s


def write_convention(path: Path, rest: str = "upright", up: str = "y", unit_per_m: float = 1.0,
                     pose: str = "a", frames: int = 40) -> tuple[Path, SourceMotion]:
    """Write the built-in walk as a BVH with the rest pose ``rest`` (REST_TURN), file up axis ``up``,
    ``unit_per_m`` file units per metre and an A- or T-pose rest. Returns (path, the original motion)."""
    s = builtin_source("walk")
    s = SourceMotion(s.names, s.parents, s.offsets, s.rotations[:frames], s.translations[:frames], s.fps,
                     s.joint_map, s.end_site, dict(s.meta))
    orig = s
    if pose == "t":
        s = t_pose(s)
    if rest != "upright":
        s = re_rest(s, "Hips", REST_TURN[rest])
    M = UP_BASIS[up].T  # world -> file axes
    R = M @ s.rotations @ M.T
    write_bvh(path, s.names, s.parents, s.offsets @ M.T, R, s.translations[:, 0] @ M.T, s.fps,
              end_site=s.end_site, scale=unit_per_m)
    return path, orig
