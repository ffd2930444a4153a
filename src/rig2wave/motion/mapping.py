"""Joint-name mapping from a source skeleton (BVH) onto the canonical joint set.

Limbs and hips/head are matched by name through a table of naming profiles (CMU as converted
by cgspeed, the AnimatedDrawings ``cmu1``/``fair1`` files, Mixamo with ``mixamorig:`` or
``mixamorig_`` prefixes, Rokoko, Xsens MVN, Kinect, iPi, MikuMikuDance (Japanese names), Daz/Poser and Genesis' Bend joints, 3ds Max Biped,
Unreal/Blender ``thigh_l``/``thigh.L`` suffixes, OptiTrack's ``LUArm``); a side token may open or close a
name (``LeftArm``, ``lShldr``, ``upperarm_l``), and a prefix every joint shares (``Bip01 ``,
``Character1_``, ``Skeleton_``) is ignored; the trunk (spine, chest, neck) and head_top are
found from the hierarchy: chest is where the two arm chains and the head chain branch, spine
and neck are the first joints on the way from hips to chest and from chest to head that are
not at the same place as their start, head_top is the end of the head's single-child chain.
A user YAML file (``canonical_name: source_joint``, ``null`` to unmap) overrides all of it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from rig2wave.domain import CANONICAL_JOINTS, LANDMARK_JOINTS
from rig2wave.errors import ConfigError, InputError

CANONICAL_NAMES = tuple(n for n, _ in CANONICAL_JOINTS)
LIMB = ("shoulder", "arm", "forearm", "hand", "up_leg", "leg", "foot")
#: Canonical joints a source must provide (the rest are optional or follow their parent).
REQUIRED = ("hips", "head") + tuple(f"{s}_{p}" for s in ("left", "right") for p in LIMB if p != "shoulder")
#: The leg joints: a source without all of them and without any unnamed chain below its hips is an upper-body
#: capture (the character's legs stand in their rest pose).
LEG_JOINTS = tuple(f"{s}_{p}" for s in ("left", "right") for p in ("up_leg", "leg", "foot"))

#: Naming profiles tried in order: per limb part, candidate normalised names, "{S}" = side token.
PROFILES: dict[str, dict] = {
    # AnimatedDrawings cmu1 (and ASF-derived CMU BVHs): LeftShoulder is the shoulder *joint*.
    # Xsens MVN and Kinect (ShoulderLeft, ElbowLeft, ...; root SpineBase / HipCenter) name the joints so too.
    "cmu_asf": {"sides": ("left", "right"), "hips": ["hips", "root", "spinebase", "hipcenter"], "head": ["head"],
                "shoulder": ["{S}collar", "{S}clavicle"], "arm": ["{S}shoulder", "{S}humerus"],
                "forearm": ["{S}elbow", "{S}radius"], "hand": ["{S}wrist"],
                "up_leg": ["{S}hip", "{S}femur"], "leg": ["{S}knee", "{S}tibia"], "foot": ["{S}ankle", "{S}foot"]},
    # Mixamo, fair1, CMU (cgspeed), Rokoko, Unreal-like names.
    # Biped (Bip01 L UpperArm / Calf), Unreal and Blender (upperarm_l, lowerarm_l, calf_l, thigh.L), OptiTrack
    # (LUArm, LFArm): a side token before or after the part, spelled out or one letter.
    "standard": {"sides": (("left", "l"), ("right", "r")), "hips": ["hips", "hip", "pelvis"], "head": ["head"],
                 "shoulder": ["{S}shoulder", "{S}collar", "{S}clavicle"],
                 "arm": ["{S}arm", "{S}upperarm", "{S}uparm", "{S}uarm"],
                 "forearm": ["{S}forearm", "{S}lowerarm", "{S}farm"], "hand": ["{S}hand", "{S}wrist"],
                 "up_leg": ["{S}upleg", "{S}thigh", "{S}upperleg"],
                 "leg": ["{S}leg", "{S}shin", "{S}lowerleg", "{S}calf", "{S}knee"],
                 "foot": ["{S}foot", "{S}ankle"]},
    # Daz / Poser (lShldr, rThigh, ...) and Genesis 3/8 (lShldrBend, lForearmBend, lThighBend).
    "daz": {"sides": ("l", "r"), "hips": ["hip", "hips", "pelvis"], "head": ["head"],
            "shoulder": ["{S}collar", "{S}clavicle"], "arm": ["{S}shldr", "{S}shldrbend", "{S}shoulder"],
            "forearm": ["{S}forearm", "{S}forearmbend"], "hand": ["{S}hand"], "up_leg": ["{S}thigh", "{S}thighbend"],
            "leg": ["{S}shin"], "foot": ["{S}foot"]},
    # MikuMikuDance (VMD/PMX converted to BVH): Japanese standard bone names, the centre bone above the lower body.
    "mmd": {"sides": ("左", "右"), "hips": ["センター", "グルーブ", "下半身"], "head": ["頭"], "shoulder": ["{S}肩"],
            "arm": ["{S}腕"], "forearm": ["{S}ひじ", "{S}肘"], "hand": ["{S}手首"], "up_leg": ["{S}足"],
            "leg": ["{S}ひざ", "{S}膝"], "foot": ["{S}足首"]},
}
_PROFILE_NEEDS = {"cmu_asf": ("left_forearm",)}  # only chosen when its distinctive names exist


def normalize(name: str) -> str:
    """'mixamorig:LeftUpLeg' / 'mixamorig_LeftUpLeg' / 'Left_Up_Leg' -> 'leftupleg'."""
    n = name.rsplit(":", 1)[-1]
    n = re.sub(r"^mixamorig\d*_", "", n, flags=re.IGNORECASE)
    return re.sub(r"[\W_]", "", n.lower())  # letters and digits of any script (MMD's 左腕) stay


def shared_prefix(names: list[str], share: float = 0.6) -> str:
    """The prefix most joint names (``share`` of them) start with, up to and including its first separator
    (``Bip01 ``, ``Character1_``, ``Skeleton_``; a root named the bare prefix, Biped's ``Bip01``, counts),
    or ''. (A majority, not all: a ``Reference`` root or unprefixed End Sites may sit beside it.)"""
    from collections import Counter

    heads = Counter()
    for n in names:
        k = next((i for i, ch in enumerate(n) if not ch.isalnum()), None)
        if k is not None and 0 < k < len(n) - 1:
            heads[n[:k + 1]] += 1
    if not heads:
        return ""
    pre, count = heads.most_common(1)[0]
    count += sum(n == pre[:-1] for n in names)
    return pre if count >= share * len(names) else ""


def _lookup(names: list[str]) -> dict[str, str]:
    """normalised name -> joint name, for the names and for them without their shared prefix."""
    pre = shared_prefix(names)
    lookup: dict[str, str] = {}
    for n in names:
        if pre and n.startswith(pre) and n != pre:
            lookup.setdefault(normalize(n[len(pre):]), n)
    for n in names:
        lookup.setdefault(normalize(n), n)
    return lookup


def _spellings(pattern: str, tokens) -> list[str]:
    """'{S}arm' with tokens ('left', 'l') -> ['leftarm', 'armleft', 'larm', 'arml']."""
    out = []
    for tok in (tokens,) if isinstance(tokens, str) else tokens:
        out.append(pattern.format(S=tok))
        if pattern.startswith("{S}"):
            out.append(pattern[3:] + tok)
    return out


def _by_name(names: list[str], profile: dict) -> dict[str, str]:
    lookup = _lookup(names)
    out: dict[str, str] = {}
    for key in ("hips", "head"):
        hit = next((lookup[c] for c in profile[key] if c in lookup), None)
        if hit:
            out[key] = hit
    for side, tok in zip(("left", "right"), profile["sides"]):
        for part in LIMB:
            hit = next((lookup[c] for p in profile[part] for c in _spellings(p, tok) if c in lookup), None)
            if hit and hit not in out.values():
                out[f"{side}_{part}"] = hit
    return out


def _ancestors(parents: np.ndarray, j: int) -> list[int]:
    out = []
    while j >= 0:
        out.append(j)
        j = int(parents[j])
    return out


def _path(parents: np.ndarray, top: int, bottom: int) -> list[int] | None:
    """Joints strictly between ``top`` and ``bottom`` (top-down), or None if not an ancestor."""
    anc = _ancestors(parents, bottom)
    if top not in anc:
        return None
    return anc[1:anc.index(top)][::-1]


def _structural(names: list[str], parents: np.ndarray, rest: np.ndarray, m: dict[str, str]) -> dict[str, str]:
    idx = {n: i for i, n in enumerate(names)}
    height = float(np.ptp(rest, axis=0).max()) or 1.0
    out = dict(m)
    hips, head = idx[m["hips"]], idx[m["head"]]
    la, ra = idx[m["left_arm"]], idx[m["right_arm"]]
    common = set(_ancestors(parents, la)) & set(_ancestors(parents, ra)) & set(_ancestors(parents, head))
    chest = max(common, key=lambda j: len(_ancestors(parents, j)))
    out["chest"] = names[chest]

    def first_distinct(a: int, b: int) -> int | None:
        for k in _path(parents, a, b) or []:
            if np.linalg.norm(rest[k] - rest[a]) > 0.01 * height and np.linalg.norm(rest[b] - rest[k]) > 0.01 * height:
                return k
        return None

    sp = first_distinct(hips, chest) if chest != hips else None
    if sp is not None:
        out["spine"] = names[sp]
    nk = first_distinct(chest, head)
    if nk is not None:
        out["neck"] = names[nk]
    # head_top: end of the head's single-child chain
    children = [[c for c in range(len(names)) if parents[c] == j] for j in range(len(names))]
    j = head
    while len(children[j]) == 1:
        j = children[j][0]
    if j != head and np.linalg.norm(rest[j] - rest[head]) > 0.01 * height:
        out["head_top"] = names[j]
    return out


def load_mapping_file(path: str | Path) -> dict[str, str | None]:
    """Read a user mapping YAML ``canonical_name: source_joint`` (null = leave unmapped), or an
    AnimatedDrawings retarget config (:mod:`rig2wave.motion.ad_config`)."""
    from rig2wave.motion.ad_config import is_retarget_config, load_ad_yaml, read_retarget_config

    path = Path(path)
    try:
        data = load_ad_yaml(path, "mapping file")
    except InputError as exc:
        raise ConfigError(str(exc).replace("must be a YAML mapping", "must hold 'canonical_name: source_joint' "
                                           "lines")) from None
    if is_retarget_config(data):  # an AnimatedDrawings retarget config
        return dict(read_retarget_config(path, data).mapping)
    bad = sorted(str(k) for k in data if k not in CANONICAL_NAMES)
    if bad:
        raise ConfigError(f"mapping file '{path}': unknown canonical joint(s) {bad}; valid names are "
                          f"{', '.join(CANONICAL_NAMES)}")
    return {str(k): (None if v is None else str(v)) for k, v in data.items()}


def map_joints(names: list[str], parents: np.ndarray, rest: np.ndarray, source: str = "BVH",
               user: dict[str, str | None] | None = None, user_file: str = "") -> tuple[dict[str, str], str]:
    """Canonical name -> source joint name, and the profile used.

    rest: (J, 3) rest positions in any consistent frame (only distances are used).
    """
    # the first profile that finds every required joint, else the one that finds most
    found, profile_used, best = {}, "user", -1
    for pname, prof in PROFILES.items():
        m = _by_name(names, prof)
        if not all(k in m for k in _PROFILE_NEEDS.get(pname, ())):
            continue
        score = sum(k in m for k in REQUIRED)
        if score > best:
            found, profile_used, best = m, pname, score
        if score == len(REQUIRED):
            break
    if user:
        lookup = {normalize(n): n for n in names}
        for k, v in user.items():
            if v is None:
                found.pop(k, None)
                continue
            hit = v if v in names else lookup.get(normalize(v))
            if hit is None:
                raise InputError(f"mapping file '{user_file}': {k} -> '{v}', but {source} has no joint '{v}'; "
                                 f"its joints are: {', '.join(names)}")
            found[k] = hit
        profile_used = f"{profile_used}+{user_file or 'user'}"
    missing = [k for k in REQUIRED if k not in found]
    if missing and set(missing) == set(LEG_JOINTS) and not _has_unnamed_legs(names, parents, rest, found):
        missing = []  # an upper-body capture: the character's legs keep their rest pose below the hips
    if missing:
        raise InputError(
            f"{source}: unknown skeleton, rig2wave cannot find the joints {', '.join(missing)}.\n"
            f"  joints found: {', '.join(names)}\n"
            f"  joints needed: {', '.join(REQUIRED)} (optional: spine, chest, neck, head_top, "
            f"left_shoulder, right_shoulder)\n"
            f"  fix: write a mapping file (YAML, 'canonical_name: source_joint' per line, e.g. "
            f"'left_arm: L_UpperArm') and pass it with --mapping FILE")
    auto = _structural(names, parents, rest, found)
    if user:
        auto.update({k: v for k, v in found.items() if k in user})
        for k, v in user.items():
            if v is None:
                auto.pop(k, None)
    _check_chains(names, parents, auto, source)
    return {k: auto[k] for k in CANONICAL_NAMES if k in auto}, profile_used


def _has_unnamed_legs(names: list[str], parents: np.ndarray, rest: np.ndarray, m: dict[str, str]) -> bool:
    """Whether a chain hangs from the hips besides the trunk (the way to the head and arms, and below it): legs
    the names did not tell (then a mapping file is the fix), not an upper-body capture."""
    idx = {n: i for i, n in enumerate(names)}
    hips = idx[m["hips"]]
    trunk = set()
    for k in ("head", "left_arm", "right_arm"):
        if k in m:
            trunk.update(_ancestors(parents, idx[m[k]]))
    size = max(float(np.linalg.norm(rest[idx[m["head"]]] - rest[hips])), 1e-9)
    for j in range(len(names)):
        anc = _ancestors(parents, j)
        if j in trunk or hips not in anc or any(a in trunk and a != hips for a in anc[1:]):
            continue  # the trunk, what hangs from it above the hips, or not below the hips at all
        if np.linalg.norm(rest[j] - rest[hips]) > 0.3 * size:
            return True
    return False


def _check_chains(names: list[str], parents: np.ndarray, m: dict[str, str], source: str) -> None:
    """Each mapped canonical joint must lie below its nearest mapped canonical ancestor."""
    idx = {n: i for i, n in enumerate(names)}
    parent_of = dict(CANONICAL_JOINTS)
    for k, v in m.items():
        if k in LANDMARK_JOINTS and k != "head_top":
            continue
        p = parent_of[k]
        while p is not None and p not in m:
            p = parent_of[p]
        if p is None:
            continue
        a, b = idx[m[p]], idx[v]
        if a != b and a not in _ancestors(parents, b):
            raise InputError(f"{source}: joint mapping {k} -> '{v}' is not below {p} -> '{m[p]}' in the "
                             f"hierarchy; fix the mapping file")
