"""Lift the drawing's 2D joints to a 3D rest skeleton inside the reconstructed body.

x, y come from the 2D joints through the framing; z is the middle of the body's thickness at that
(x, y): a ray along z through the body layer (``mesh.part == 0``) gives its crossings, and the joint
sits at the midpoint of the front-most inside interval. Face points (nose, eyes, ears) sit on the
front surface of the head. Where the ray misses the body (a joint on the outline), the nearest body
vertices in (x, y) decide. An arm drawn over the torso has its own surface in front of it (mesh part
``domain.LIMB_PARTS[side]``): that arm's joints (``*_arm``, ``*_forearm``, ``*_hand``) are placed
in the body together with that surface, so they sit inside the arm, not inside the torso behind it.

Extra limbs: a joint named ``<canonical name>_<k>`` (e.g. ``right_arm_2``, ``right_forearm_2``,
``right_hand_2`` for a second right arm) extends the canonical skeleton with a copy of that chain;
its parent is the same-suffix copy of the canonical parent when given, else the canonical parent
itself (``right_arm_2`` hangs from ``right_shoulder``). Such joints are appended after the canonical
ones, so parents always precede children.
"""

from __future__ import annotations

import re

import numpy as np

from rig2wave.domain import CANONICAL_JOINTS, LANDMARK_JOINTS, LIMB_PARTS, Framing, Mesh, Skeleton
from rig2wave.errors import InputError
from rig2wave.rig.geometry import ZCrossings, edge_lengths

FACE_POINTS = frozenset({"nose", "right_eye", "left_eye", "right_ear", "left_ear"})
_EXTRA = re.compile(r"^(?P<base>[a-z_]+?)_(?P<k>\d+)$")


def base_name(name: str) -> str:
    """Canonical joint a (possibly extra-limb) joint copies: ``right_arm_2`` -> ``right_arm``."""
    m = _EXTRA.match(name)
    return m.group("base") if m and m.group("base") in dict(CANONICAL_JOINTS) else name


def joint_side(name: str) -> str:
    """'right', 'left' or 'center' (the character's own side)."""
    b = base_name(name)
    return "right" if b.startswith("right_") else "left" if b.startswith("left_") else "center"


def skeleton_layout(joint_names, free_parents: dict[str, str] | None = None) -> tuple[list[str], np.ndarray]:
    """Names (canonical first, then extra limbs, then free joints) and parents for a set of 2D joint names.

    free_parents: free joints (tails, ears: joints of no canonical limb) -> their parent's name; they
    come last, parents first. Raises InputError for missing canonical joints or names that are neither
    canonical, ``<canonical>_<k>`` copies nor free joints."""
    free_parents = dict(free_parents or {})
    given = set(joint_names) - set(free_parents)
    canon = [n for n, _ in CANONICAL_JOINTS]
    parent_of = dict(CANONICAL_JOINTS)
    missing = [n for n in canon if n not in given]
    if missing:
        raise InputError(
            f"the 2D joints lack {len(missing)} canonical joint(s): {', '.join(missing)}; "
            f"give them in the char_cfg.yaml (or omit --joints to detect them automatically)")
    extras, unknown = [], []
    for n in sorted(given - set(canon)):
        m = _EXTRA.match(n)
        if m and m.group("base") in parent_of and parent_of[m.group("base")] is not None \
                and m.group("base") not in LANDMARK_JOINTS:
            extras.append((canon.index(m.group("base")), int(m.group("k")), n))
        else:
            unknown.append(n)
    if unknown:
        raise InputError(
            f"unknown joint name(s) {', '.join(unknown)}; joints must be canonical "
            f"({', '.join(canon)}) or an extra limb named <canonical>_<k> such as right_arm_2")
    extras.sort()
    names = canon + [n for _, _, n in extras]
    parents = []
    for n in names:
        if n in parent_of:
            p = parent_of[n]
        else:
            m = _EXTRA.match(n)
            cp = parent_of[m.group("base")]
            p = f"{cp}_{m.group('k')}" if f"{cp}_{m.group('k')}" in given else cp
        parents.append(-1 if p is None else names.index(p))
    todo = [n for n in joint_names if n in free_parents]
    while todo:
        ready = [n for n in todo if free_parents[n] in names]
        if not ready:
            raise InputError(f"free joint(s) {', '.join(todo)} hang from joints that are not in the skeleton "
                             f"({', '.join(sorted({free_parents[n] for n in todo}))})")
        for n in ready:
            names.append(n)
            parents.append(names.index(free_parents[n]))
        todo = [n for n in todo if n not in ready]
    return names, np.array(parents, np.int32)


def lift_skeleton(joints2d: dict[str, np.ndarray], mesh: Mesh, framing: Framing,
                  free_parents: dict[str, str] | None = None) -> Skeleton:
    """3D rest skeleton from 2D joints.

    joints2d: name -> (2,) pixel (x, y) in the drawing (canonical names, optionally extra limbs and
    free joints, whose parents ``free_parents`` gives);
    mesh: the reconstructed character (body layer = part 0); framing: pixel <-> world map.
    Returns a Skeleton with (J, 3) float32 rest positions in metres.
    """
    names, parents = skeleton_layout(list(joints2d), free_parents)
    body = mesh.part == 0
    body_faces = mesh.faces[body[mesh.faces].all(axis=1)]
    if len(body_faces) == 0:
        raise InputError("the reconstructed mesh has no body layer (part 0) to place the skeleton in")
    px = np.stack([np.asarray(joints2d[n], np.float64).reshape(2) for n in names])
    if not np.isfinite(px).all():
        bad = [n for n, p in zip(names, px) if not np.isfinite(p).all()]
        raise InputError(f"2D joint(s) {', '.join(bad)} are not finite numbers")
    xy = framing.to_world(px).astype(np.float64)
    cell = float(np.median(edge_lengths(mesh.vertices, body_faces)))
    zc = ZCrossings.build(mesh.vertices, body_faces, cell)
    bv = mesh.vertices[body].astype(np.float64)
    hits_of = zc.hits(xy)
    for side, part in LIMB_PARTS.items():
        own = (mesh.part == 0) | (mesh.part == part)
        faces = mesh.faces[own[mesh.faces].all(axis=1)]
        if not (mesh.part == part).any() or len(faces) == 0:
            continue
        idx = [j for j, n in enumerate(names) if base_name(n) in (f"{side}_arm", f"{side}_forearm", f"{side}_hand")]
        arm_hits = ZCrossings.build(mesh.vertices, faces, cell).hits(xy[idx])
        for j, h in zip(idx, arm_hits):
            hits_of[j] = h
    z = np.zeros(len(names))
    for j, (n, hits) in enumerate(zip(names, hits_of)):
        front = base_name(n) in FACE_POINTS
        if len(hits) >= 2:
            z[j] = hits[-1] if front else 0.5 * (hits[-1] + hits[-2])
        else:  # on or outside the outline: the nearest body vertices in (x, y)
            d = np.linalg.norm(bv[:, :2] - xy[j], axis=1)
            near = bv[d <= d.min() + 2.0 * cell]
            z[j] = near[:, 2].max() if front else 0.5 * (near[:, 2].max() + near[:, 2].min())
    return Skeleton(names, parents, np.column_stack([xy, z]).astype(np.float32))
