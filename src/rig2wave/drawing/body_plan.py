"""The body plan of an AnimatedDrawings skeleton, and its joints renamed onto AD's humanoid layout.

AnimatedDrawings accepts any joint tree in ``char_cfg.yaml``; rig2wave rigs every joint of it. Before the
AD -> canonical conversion (:mod:`rig2wave.drawing.ad_canonical`) :func:`normalize_skeleton` renames the
file's joints so that the 16 AD humanoid joints exist, and says what every joint became:

* numbered or tagged copies of an AD limb joint (``right_shoulder1/2/3``, ``left_elbow_2``, ``right_hip_b``)
  are grouped into limbs (one copy id = one limb); a limb whose plain twin is missing is *promoted*: the
  lowest-numbered copy becomes the plain limb (``right_shoulder1`` -> ``right_shoulder``), the others stay
  extra limbs (numbered ``<name><k>``, k >= 2) that move like their twin;
* **quadruped** (declared, or found: no arm joints and two legs on each side, e.g. AD's four-legged
  ``*_hip_f`` / ``*_hip_b``): the pair of legs whose hips are nearer the torso are the *front* legs and
  take the arm names (hip -> shoulder, knee -> elbow, foot -> hand), so they hang from the chest; the pair
  nearer the root are the hind legs;
* limbs the drawing does not have (no arms, one leg) become **virtual** AD joints: short stubs inside the
  body at the torso / root, which no vertex follows (the skinning skips them);
* extra heads (``neck2``, ``head_2``) stay extra heads; any other joint (tails, ears, fingers: a chain that
  is no AD limb) is a **free** joint, rigged under its own name, that keeps its rest pose relative to its
  parent.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from rig2wave.domain import CANONICAL_JOINTS
from rig2wave.drawing.ad_canonical import AD_JOINTS, AD_LIMB_CHILD
from rig2wave.errors import InputError

#: declared body plans (DrawingConfig.body_plan)
BODY_PLANS = ("auto", "biped", "quadruped")
#: ``<AD limb joint or neck/head><k>`` / ``..._<k>`` / ``..._<tag>``
AD_NAME = re.compile(r"^(?P<base>(?:right|left)_(?:shoulder|elbow|hand|hip|knee|foot)|neck|head)"
                     r"(?:_?(?P<k>\d+)|_(?P<tag>[a-z]+))?$")
#: copy tags meaning "front" / "hind" (quadruped legs)
FRONT_TAGS = frozenset({"f", "front", "fore", "fr", "a"})
HIND_TAGS = frozenset({"b", "back", "hind", "rear", "r"})
#: names that are free joints (no limb copy) whatever their place in the tree
FREE_WORDS = re.compile(r"tail|ear|antenna|horn|hair|finger|thumb|toe|fin|beak|trunk|tongue|jaw|eye")
_ARM = ("shoulder", "elbow", "hand")
_LEG = ("hip", "knee", "foot")
#: virtual limb stub: joint spacing as a fraction of the root -> torso distance
VIRTUAL_STEP = 0.06


@dataclass
class NormalizedSkeleton:
    """``joints``/``parents``: the file's joints under their new names (AD names for the humanoid
    layout, ``<AD limb joint><k>`` for extra limbs, ``head<k>`` for extra heads, free joints' own
    names); ``renamed``: file name -> new name; ``virtual``: AD names added for limbs the drawing lacks;
    ``free``: new names of the free joints; ``body_plan``: 'biped' or 'quadruped'."""

    joints: dict[str, np.ndarray]
    parents: dict[str, str | None]
    renamed: dict[str, str]
    virtual: list[str] = field(default_factory=list)
    free: list[str] = field(default_factory=list)
    body_plan: str = "biped"


def _limb_of(name: str):
    """(side, kind 'arm'/'leg', part, copy id) of an AD limb joint name or copy, else None."""
    m = AD_NAME.match(name)
    if not m or m.group("base") not in AD_LIMB_CHILD:
        return None
    side, part = m.group("base").split("_", 1)
    cid = m.group("k") if m.group("k") is not None else m.group("tag")
    return side, ("arm" if part in _ARM else "leg"), part, cid


def _id_key(cid):
    """Sort key of copy ids: none (the plain limb) first, then numbers ascending, then tags."""
    if cid is None:
        return (0, 0, "")
    return (1, int(cid), "") if cid.isdigit() else (2, 0, cid)


def normalize_skeleton(joints: dict[str, np.ndarray], parents: dict[str, str | None], path,
                       body_plan: str = "auto") -> NormalizedSkeleton:
    """Rename a char_cfg.yaml's joints onto AD's humanoid layout (see the module doc).

    joints: file name -> (2,) float64 pixel (x, y); parents: file name -> parent file name (None for the
    root), already checked to name joints of the file. Raises InputError (naming the file) when the
    trunk (root or hip, torso, neck) is missing."""
    if body_plan not in BODY_PLANS:
        raise InputError(f"body_plan must be one of {', '.join(BODY_PLANS)}, not {body_plan!r}")
    J = dict(joints)
    if "root" not in J and "hip" in J:
        J["root"] = J["hip"]
    trunk_missing = [n for n in ("root", "torso", "neck") if n not in J]
    if trunk_missing:
        raise InputError(f"joints file '{path}' lacks the trunk joint(s) {', '.join(trunk_missing)}; every "
                         f"AnimatedDrawings skeleton needs root (or hip), torso and neck (the head's centre)")
    # limbs: (side, kind) -> copy id -> {part: file name}
    limbs: dict[tuple[str, str], dict] = {}
    for n in joints:
        lim = _limb_of(n)
        if lim is not None and not (lim[3] and not lim[3].isdigit() and lim[3] not in FRONT_TAGS | HIND_TAGS
                                    and FREE_WORDS.search(lim[3])):
            side, kind, part, cid = lim
            limbs.setdefault((side, kind), {}).setdefault(cid, {})[part] = n
    has_arms = any(k == "arm" for _, k in limbs)
    legs_per_side = [len(limbs.get((s, "leg"), {})) for s in ("right", "left")]
    plan = body_plan
    if plan == "auto":
        plan = "quadruped" if not has_arms and min(legs_per_side) >= 2 else "biped"
    if plan == "quadruped" and has_arms:
        raise InputError(f"joints file '{path}' is declared a quadruped but has arm joints; name the front legs "
                         f"*_hip_f/*_knee_f/*_foot_f (or drop body_plan: quadruped)")
    torso, root = np.asarray(J["torso"], np.float64), np.asarray(J["root"], np.float64)
    rename: dict[str, str] = {}
    pending: list = []
    for (side, kind), groups in sorted(limbs.items()):
        ids = sorted(groups, key=_id_key)
        if plan == "quadruped" and kind == "leg":
            if len(ids) < 2:
                raise InputError(f"joints file '{path}': a quadruped needs a front and a hind {side} leg, found "
                                 f"{len(ids)}; add the missing leg (e.g. {side}_hip_f, {side}_knee_f, {side}_foot_f)")

            def hip(c):
                g = groups[c]
                return np.asarray(joints[g.get("hip") or next(iter(g.values()))], np.float64)
            front = next((c for c in ids if c in FRONT_TAGS), None) or \
                min(ids, key=lambda c: (np.linalg.norm(hip(c) - torso) - np.linalg.norm(hip(c) - root), _id_key(c)))
            rest = [c for c in ids if c != front]
            hind = next((c for c in rest if c in HIND_TAGS), None) or \
                min(rest, key=lambda c: (np.linalg.norm(hip(c) - root), _id_key(c)))
            for part, n in groups[front].items():
                rename[n] = f"{side}_{_ARM[_LEG.index(part)]}"
            for part, n in groups[hind].items():
                rename[n] = f"{side}_{part}"
            ids = [c for c in ids if c not in (front, hind)]
        elif None not in groups:  # no plain twin: promote the first copy
            for part, n in groups[ids[0]].items():
                rename[n] = f"{side}_{part}"
            ids = ids[1:]
        else:
            ids = ids[1:]
        for cid in ids:  # extra limbs: numbered copies keep their names, tagged ones get free numbers
            pending.append((side, kind, cid, groups[cid]))
    used = {n for n in joints} | set(rename.values())
    for side, kind, cid, group in pending:
        if cid is not None and cid.isdigit() and int(cid) >= 2:
            rename.update({n: n for n in group.values()})
            continue
        parts = _ARM if kind == "arm" else _LEG
        k = 2
        while any(f"{side}_{q}{k}" in used or f"{side}_{q}_{k}" in used for q in parts):
            k += 1
        for part, n in group.items():
            rename[n] = f"{side}_{part}{k}"
            used.add(rename[n])
    # extra heads, limbs without AD names (the tree decides, in extra_limb_names) and free joints
    free: list[str] = []
    chain: dict[str, int] = {}  # unnamed limb joint -> its place on the limb (1 = at the trunk)
    depth: dict[str, int] = {}

    def depth_of(n: str) -> int:
        if n not in depth:
            depth[n] = 0 if parents[n] is None else depth_of(str(parents[n])) + 1
        return depth[n]

    for n in sorted(joints, key=lambda n: (depth_of(n), n)):
        if n in rename or n in AD_JOINTS:
            rename.setdefault(n, n)
            continue
        m = AD_NAME.match(n)
        p = parents[n]
        lim_p = _limb_of(p) if p is not None else None
        place = (1 if p in ("torso", "root", "hip") else chain[p] + 1 if p in chain
                 else _ARM.index(lim_p[2]) + 2 if lim_p and lim_p[1] == "arm" and p not in free
                 else _LEG.index(lim_p[2]) + 2 if lim_p and p not in free else 99)
        if m and m.group("base") in ("neck", "head") and (m.group("k") or m.group("tag")):
            k = int(m.group("k")) if m.group("k") and int(m.group("k")) >= 2 else 2
            while f"head{k}" in used:
                k += 1
            rename[n] = f"head{k}"
        elif _limb_of(n) is None and not FREE_WORDS.search(n) and place <= 3:
            rename[n] = n  # extra_limb_names decides from the tree (arm from the torso, leg from the root)
            chain[n] = place
        else:
            rename[n] = f"x_{n}" if _reserved(n) else n
            free.append(n)
        used.add(rename[n])
    out_j = {rename[n]: np.asarray(v, np.float64) for n, v in joints.items()}
    out_p = {rename[n]: (None if parents[n] is None else rename.get(parents[n], parents[n])) for n in joints}
    if "root" not in out_j:
        out_j["root"] = out_j["hip"]
        out_p["root"] = None
    out_j.setdefault("hip", out_j["root"])
    out_p.setdefault("hip", "root")
    # promoted or renamed limbs hang from the AD parent of their new name
    for n in list(out_j):
        if n in AD_JOINTS and AD_JOINTS[n] is not None and n not in ("hip",):
            out_p[n] = AD_JOINTS[n]
    virtual = _virtual_limbs(out_j, out_p)
    return NormalizedSkeleton(out_j, out_p, rename, virtual, [rename[n] for n in free], plan)


def _reserved(name: str) -> bool:
    """A name the rig uses for its own joints (canonical, ``<canonical>_<k>``, AD humanoid)."""
    canon = {n for n, _ in CANONICAL_JOINTS}
    m = re.match(r"^(?P<base>[a-z_]+?)_(?P<k>\d+)$", name)
    return name in canon or name in AD_JOINTS or bool(m and m.group("base") in canon)


def _virtual_limbs(joints: dict[str, np.ndarray], parents: dict[str, str | None]) -> list[str]:
    """Add stub joints (in place) for the AD limb joints the drawing lacks; returns their names.

    A limb with none of its joints gets a short stub sideways from the torso (arms) or the root (legs),
    VIRTUAL_STEP x |root -> torso| per joint; a missing hand or foot continues its limb by half its
    last bone."""
    torso, root = np.asarray(joints["torso"], np.float64), np.asarray(joints["root"], np.float64)
    L = max(float(np.linalg.norm(torso - root)), 4.0)
    added = []
    for side, sgn in (("right", -1.0), ("left", 1.0)):  # the character's right is on the image's left
        for anchor, parts in ((torso, _ARM), (root, _LEG)):
            names = [f"{side}_{p}" for p in parts]
            for k, n in enumerate(names):
                if n in joints:
                    continue
                if k >= 1 and names[k - 1] in joints and (k == 1 or names[k - 2] in joints) and \
                        names[k - 1] not in added:
                    prev = joints[names[k - 2]] if k >= 2 else anchor
                    joints[n] = joints[names[k - 1]] + 0.5 * (joints[names[k - 1]] - prev)
                else:
                    joints[n] = anchor + np.array([sgn * VIRTUAL_STEP * L * (k + 1), 0.0])
                parents[n] = AD_JOINTS[n]
                added.append(n)
    return added


#: A silhouette standing on four or more separate feet, or on three and this much wider than tall, is an animal's.
WIDE_BODY = 1.15


def silhouette_plan(mask: np.ndarray) -> tuple[str, int]:
    """('quadruped' | 'biped', feet on the ground) of an (H, W) bool silhouette: a body standing on four
    or more separate feet (runs of the row 4% of its height above its lowest row, each wider than 1% of
    its width), or on three and wider than tall (WIDE_BODY), is read as a four-legged animal."""
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return "biped", 0
    h, w = int(ys.max() - ys.min() + 1), int(xs.max() - xs.min() + 1)
    row = mask[int(ys.max() - 0.04 * h), xs.min(): xs.max() + 1].astype(np.int8)
    edges = np.diff(np.concatenate([[0], row, [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    feet = int(((ends - starts) >= max(1.0, 0.01 * w)).sum())
    return ("quadruped" if feet >= 4 or (feet == 3 and w > WIDE_BODY * h) else "biped"), feet
