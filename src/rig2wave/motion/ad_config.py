"""AnimatedDrawings motion and retarget configs, read safely.

* A **motion config** (``filepath``, ``start_frame_idx``, ``end_frame_idx``, ``up``, ``scale``,
  ``groundplane_joint``, ``forward_perp_joint_vectors``) names the BVH file (relative to the config, or
  to any folder above it: AD writes paths relative to its repository root), the source frames
  [start, end) to play (end exclusive, ``null`` = to the end) and the up axis (``+y`` / ``+z``).
  ``scale`` maps BVH units into AD's own scene; rig2wave scales the motion by leg lengths instead, so it
  is recorded, not applied. ``groundplane_joint`` and ``forward_perp_joint_vectors`` are recorded too
  (rig2wave grounds on the feet and finds the heading from the hips and shoulders the same way).
* A **retarget config** maps each character joint X to a BVH bone ``(a, b)``: the character's bone
  parent(X) -> X follows the BVH bone a -> b. As a canonical mapping: X's canonical joint is b, and the
  canonical joint of X's parent is a when nothing else names it (only for limb joints and the root: the
  torso's a is the hips). The 2D-projection settings (``bvh_projection_bodypart_groups``,
  ``char_bodypart_groups``, ``char_bvh_root_offset``, ``char_starting_location``,
  ``char_runtime_checks``) have no use in a 3D retarget and are ignored. Limb copies (``right_elbow2``)
  follow their twins in rig2wave; a quadruped's front legs (``*_f``) say which BVH leg drives them.

Tuple tags (``!!python/tuple``) are read as lists by :class:`AdSafeLoader`, a ``yaml.SafeLoader``
with that one constructor added: no other Python tag is accepted, no code runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rig2wave.errors import InputError

#: AD config files larger than this are refused (they are a few kB).
MAX_CONFIG_BYTES = 1 << 20
#: AD character joint -> its parent (the humanoid layout; see rig2wave.drawing.ad_canonical.AD_JOINTS)
_AD_PARENT = {"hip": "root", "torso": "hip", "neck": "torso",
              **{f"{s}_{a}": (f"{s}_{p}" if p else "torso" if a == "shoulder" else "root")
                 for s in ("right", "left")
                 for a, p in (("shoulder", None), ("elbow", "shoulder"), ("hand", "elbow"),
                              ("hip", None), ("knee", "hip"), ("foot", "knee"))}}
_AD_CANONICAL = {"root": "hips", "hip": "hips", "torso": "chest",
                 **{f"{s}_{a}": f"{s}_{c}" for s in ("right", "left")
                    for a, c in (("shoulder", "arm"), ("elbow", "forearm"), ("hand", "hand"),
                                 ("hip", "up_leg"), ("knee", "leg"), ("foot", "foot"))}}


def _yaml():
    import yaml

    class AdSafeLoader(yaml.SafeLoader):
        """SafeLoader + ``!!python/tuple`` read as a list (AnimatedDrawings writes its bone pairs so)."""

    AdSafeLoader.add_constructor("tag:yaml.org,2002:python/tuple",
                                 lambda loader, node: list(loader.construct_sequence(node)))
    return yaml, AdSafeLoader


def load_ad_yaml(path: str | Path, what: str) -> dict:
    """A mapping from an AD YAML file, with tuple tags as lists (config.read_yaml_file: safe, bounded,
    anchors/aliases refused; never ``yaml.unsafe_load``)."""
    from rig2wave.config import read_yaml_file

    path = Path(path)
    if not path.exists():
        raise InputError(f"{what} '{path}' does not exist")
    data = read_yaml_file(path, what, InputError, "give an AnimatedDrawings YAML config")
    if not isinstance(data, dict):
        raise InputError(f"{what} '{path}' must be a YAML mapping")
    return data


def is_motion_config(data: dict) -> bool:
    return "filepath" in data and ("up" in data or "start_frame_idx" in data or "scale" in data)


def is_retarget_config(data: dict) -> bool:
    return "char_joint_bvh_joints_mapping" in data


@dataclass
class AdMotion:
    """An AD motion config: bvh path, source frames [start, end) (end None = to the end), up axis
    ('y' or 'z'), and the recorded settings."""

    bvh: Path
    start: int = 0
    end: int | None = None
    up: str = "y"
    scale: float = 1.0
    recorded: dict = field(default_factory=dict)


def resolve_path(value: str, config: Path, what: str) -> Path:
    """``value`` as given (absolute), next to ``config``, or relative to a folder above it."""
    p = Path(value).expanduser()
    if p.is_absolute():
        if p.is_file():
            return p
        raise InputError(f"{what} '{config}': filepath '{value}' does not exist; fix the path")
    tried = []
    for base in [config.parent, *config.resolve().parent.parents]:
        q = base / p
        tried.append(str(base))
        if q.is_file():
            return q
    raise InputError(f"{what} '{config}': filepath '{value}' is found neither next to the config nor "
                     f"under a folder above it ({tried[0]}, ...); fix the path or copy the file there")


def read_motion_config(path: str | Path) -> AdMotion:
    """Read an AnimatedDrawings motion config (see the module doc); InputError names the key and fix."""
    path = Path(path)
    what = "AnimatedDrawings motion config"
    d = load_ad_yaml(path, what)
    if not isinstance(d.get("filepath"), str):
        raise InputError(f"{what} '{path}' has no 'filepath' (the BVH file); add 'filepath: path/to/motion.bvh'")
    bvh = resolve_path(d["filepath"], path, what)
    start, end = d.get("start_frame_idx", 0) or 0, d.get("end_frame_idx")
    for key, v in (("start_frame_idx", start), ("end_frame_idx", end)):
        if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 0):
            raise InputError(f"{what} '{path}': {key} = {v!r}; give a frame number >= 0 (or null for the end)")
    if end is not None and end <= start:
        raise InputError(f"{what} '{path}': end_frame_idx {end} must be greater than start_frame_idx {start}")
    up = str(d.get("up", "+y")).strip().lower()
    if up not in ("+y", "+z", "y", "z"):
        raise InputError(f"{what} '{path}': up = {d.get('up')!r}; AnimatedDrawings takes '+y' or '+z'")
    scale = d.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0:
        raise InputError(f"{what} '{path}': scale = {scale!r}; give a positive number")
    recorded = {k: d[k] for k in ("groundplane_joint", "forward_perp_joint_vectors", "scale") if k in d}
    return AdMotion(bvh, int(start), None if end is None else int(end), up[-1], float(scale), recorded)


@dataclass
class AdRetarget:
    """An AD retarget config as a canonical mapping: ``mapping`` canonical joint -> BVH joint;
    ``front_legs``: for a quadruped's front legs, side ('left'/'right') -> the BVH leg side driving it;
    ``ignored``: character joints of the config that the canonical mapping does not use."""

    mapping: dict[str, str]
    front_legs: dict[str, str] = field(default_factory=dict)
    ignored: list[str] = field(default_factory=list)


def read_retarget_config(path: str | Path, data: dict | None = None) -> AdRetarget:
    """Read an AnimatedDrawings retarget config (see the module doc)."""
    import re

    path = Path(path)
    what = "AnimatedDrawings retarget config"
    d = data if data is not None else load_ad_yaml(path, what)
    m = d.get("char_joint_bvh_joints_mapping")
    if not isinstance(m, dict) or not m:
        raise InputError(f"{what} '{path}' has no 'char_joint_bvh_joints_mapping'; it maps character joints "
                         f"to BVH bones, e.g. 'left_elbow: !!python/tuple [LeftArm, LeftForeArm]'")
    pairs: dict[str, tuple[str, str]] = {}
    for k, v in m.items():
        if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, str) for x in v)):
            raise InputError(f"{what} '{path}': char_joint_bvh_joints_mapping.{k} = {v!r}; give two BVH joint "
                             f"names [parent_joint, joint]")
        pairs[str(k)] = (v[0], v[1])
    copy = re.compile(r"^(?P<base>(?:right|left)_(?:shoulder|elbow|hand|hip|knee|foot)|neck|torso)"
                      r"(?:_?(?P<k>\d+)|_(?P<tag>[a-z]+))?$")
    # one character joint per AD joint: the plain one, else the first copy; tagged front legs aside
    chosen: dict[str, str] = {}
    front: dict[str, str] = {}
    ignored = []
    for k in sorted(pairs, key=lambda k: (copy.match(k) is None, k)):
        mm = copy.match(k)
        if not mm:
            ignored.append(k)
            continue
        base, tag = mm.group("base"), mm.group("tag")
        if tag in ("f", "front", "fore") and base.endswith(("_hip", "_knee", "_foot")):
            side = base.split("_")[0]
            bvh_side = "left" if pairs[k][1].lower().startswith(("left", "l")) else "right"
            front.setdefault(side, bvh_side)
            ignored.append(k)
            continue
        if base in chosen:
            ignored.append(k)
            continue
        chosen[base] = k
    out: dict[str, str] = {}
    for base, k in chosen.items():  # X's own canonical joint takes b
        a, b = pairs[k]
        if base == "neck":
            out["neck" if "neck" in b.lower() else "head"] = b
        else:
            out[_AD_CANONICAL[base]] = b
    for base, k in chosen.items():  # the parent's canonical joint takes a, when free (limbs and root only)
        a, _ = pairs[k]
        parent = _AD_PARENT.get(base)
        if parent in ("root", "hip") or (parent and parent != "torso"):
            out.setdefault(_AD_CANONICAL[parent], a)
    return AdRetarget(out, front, ignored)


def front_legs_mode(mapping: str | Path | None) -> str | None:
    """'same_side' / 'diagonal' when ``mapping`` is an AD retarget config that drives a quadruped's front
    legs (``*_f`` joints), else None."""
    if not mapping:
        return None
    try:
        data = load_ad_yaml(mapping, "mapping file")
    except InputError:
        return None
    if not is_retarget_config(data):
        return None
    front = read_retarget_config(mapping, data).front_legs
    if not front:
        return None
    return "same_side" if all(a == b for a, b in front.items()) else "diagonal"
