"""AnimatedDrawings ``char_cfg.yaml`` files: reading (validated, snapped onto the silhouette) and writing.

Extra limbs (a six-armed or four-legged drawing): joints of a char_cfg.yaml beyond AD's 16 become
extended canonical limbs ``<canonical>_<k>`` (see :mod:`rig2wave.rig.skeleton`) by
:func:`extra_limb_names`: each extra joint copies a canonical "twin", taken from its name
(``right_shoulder2``, ``right_elbow_2``) or else from its place in the tree (a chain hanging from
the torso is an arm, from the root a leg, on the side of the image it lies on; below an arm joint
the next joint of the arm). An extra arm gets its own clavicle ``*_shoulder_<k>``, derived as for
the canonical ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from rig2wave.drawing.ad_canonical import (AD_COPY, AD_JOINTS, AD_LIMB_CHILD, AD_TO_CANONICAL, ad_to_canonical,
                                           canonical_to_ad, nearest_inside, unit)
from rig2wave.drawing.body_plan import normalize_skeleton
from rig2wave.errors import InputError, shorten

#: Distance (px) within which a given joint outside the silhouette is snapped onto it.
SNAP_PX = 6.0
#: choices of DrawingConfig.extra_joints
EXTRA_JOINTS_MODES = ("extend", "error", "ignore")


@dataclass
class CharCfgJoints:
    """A char_cfg.yaml read for rigging.

    joints: rig joint name -> (2,) float32 pixel (x, y): the canonical joints, then extra limbs
    (``<canonical>_<k>``), extra heads (``head_<k>``) and free joints (their own names);
    free_parents: free joint -> its parent's rig name; virtual: canonical joints the drawing has no limb
    for (stubs no vertex follows); body_plan: 'biped' or 'quadruped'; roles: file joint name ->
    {"joint": rig name, "moves": how} (see :func:`describe_roles`).
    """

    joints: dict[str, np.ndarray]
    free_parents: dict[str, str] = field(default_factory=dict)
    virtual: list[str] = field(default_factory=list)
    body_plan: str = "biped"
    roles: dict[str, dict[str, str]] = field(default_factory=dict)

    def meta(self) -> dict:
        """The JSON-able part, for ``Drawing.meta``."""
        return {"body_plan": self.body_plan, "joint_parents": dict(self.free_parents),
                "virtual_joints": list(self.virtual), "joint_roles": {k: dict(v) for k, v in self.roles.items()}}


def read_char_cfg(path: str | Path, image_shape: tuple[int, ...], mask: np.ndarray | None = None,
                  hair: np.ndarray | None = None, snap_px: float = SNAP_PX,
                  extra_joints: str = "extend", image: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Read an AnimatedDrawings char_cfg.yaml: :func:`read_char_cfg_joints` (same arguments) ``.joints``."""
    return read_char_cfg_joints(path, image_shape, mask, hair, snap_px, extra_joints, image).joints


#: Joints a char_cfg.yaml may hold (AnimatedDrawings' humanoid has 16; every joint adds a (V,) column to
#: the skinning solve: 40 extra limbs (136 joints) take ~14 s and 0.6 GB to rig, 200 (616) took 73 s, 1.7 GB).
MAX_CHAR_CFG_JOINTS = 160


def read_char_cfg_joints(path: str | Path, image_shape: tuple[int, ...], mask: np.ndarray | None = None,
                         hair: np.ndarray | None = None, snap_px: float = SNAP_PX, extra_joints: str = "extend",
                         image: np.ndarray | None = None, body_plan: str = "auto") -> CharCfgJoints:
    """Read an AnimatedDrawings char_cfg.yaml (keys width, height, skeleton: [{loc, name, parent}]).

    image_shape: (H, W, ...) of the drawing the joints belong to; mask: (H, W) bool silhouette (joints
    outside it are snapped when within ``snap_px`` px, refused beyond); hair: (H, W) bool front hair
    mask (improves the neck/head estimate); image: (H, W, 3) uint8 drawing (drawn eyes place the face
    points). Any joint tree AnimatedDrawings accepts is read (:mod:`rig2wave.drawing.body_plan`:
    numbered/tagged limb copies, quadrupeds, missing limbs, extra heads, tails). ``extra_joints``:
    joints beyond AD's 16 are, with "extend", all rigged; "error" refuses them, "ignore" drops them
    (their parts then follow the nearest bones through skinning). ``body_plan``: 'auto' (from the
    joints), 'biped' or 'quadruped'.
    """
    from rig2wave.config import read_yaml_file

    path = Path(path)
    fix = "see the AnimatedDrawings char_cfg.yaml format (width, height, skeleton: [{loc: [x, y], name, parent}])"
    if not path.exists():
        raise InputError(f"joints file '{path}' does not exist; check the --joints path")
    data = read_yaml_file(path, "joints file", InputError, fix)
    if not isinstance(data, dict) or not isinstance(data.get("skeleton"), list):
        raise InputError(f"joints file '{path}' has no 'skeleton' list; {fix}")
    H, W = int(image_shape[0]), int(image_shape[1])
    for key, size in (("width", W), ("height", H)):
        if key in data and data[key] != size:
            raise InputError(f"joints file '{path}' is for an image with {key} {shorten(data[key])}, but the drawing "
                             f"is {W}x{H} pixels; give the char_cfg.yaml made for this drawing (or rescale "
                             f"its joints)")
    joints: dict[str, np.ndarray] = {}
    parents: dict[str, object] = {}
    if len(data["skeleton"]) > MAX_CHAR_CFG_JOINTS:  # skinning's work and memory grow with every joint
        raise InputError(f"joints file '{path}' has {len(data['skeleton'])} joints, more than the "
                         f"{MAX_CHAR_CFG_JOINTS} rig2wave rigs; drop or merge extra limbs")
    for k, entry in enumerate(data["skeleton"]):
        if not isinstance(entry, dict) or "name" not in entry or "loc" not in entry:
            raise InputError(f"joints file '{path}': skeleton entry {k} ({shorten(entry)}) needs 'name' and 'loc'; {fix}")
        if not isinstance(entry["name"], (str, int)) or not isinstance(entry.get("parent"), (str, int, type(None))):
            raise InputError(f"joints file '{path}': skeleton entry {k} has name {shorten(entry['name'])} and parent "
                             f"{shorten(entry.get('parent'))}; both must be joint names (the root's parent null)")
        name = str(entry["name"])
        if "parent" not in entry:
            raise InputError(f"joints file '{path}': joint '{name}' has no 'parent' key; give its parent's "
                             f"name (or null for the root)")
        loc = entry["loc"]
        try:
            xy = np.array(loc, dtype=np.float64)
        except (TypeError, ValueError):
            xy = np.zeros(0)
        if xy.shape != (2,) or not np.isfinite(xy).all():
            raise InputError(f"joints file '{path}': joint '{name}' has loc {shorten(loc)}; give two pixel numbers [x, y]")
        if name in joints:
            raise InputError(f"joints file '{path}': joint '{name}' appears twice; keep one")
        joints[name] = xy
        parents[name] = None if entry["parent"] is None else str(entry["parent"])
    data_names = list(joints)
    for name, parent in parents.items():
        if parent is not None and parent not in joints:
            raise InputError(f"joints file '{path}': joint '{name}' has parent '{parent}', which is not a joint "
                             f"of the file; fix the parent name (joints: {', '.join(joints)})")
    if extra_joints not in EXTRA_JOINTS_MODES:
        raise InputError(f"extra_joints must be one of {', '.join(EXTRA_JOINTS_MODES)}, not {extra_joints!r}")
    extra = [n for n in joints if n not in AD_JOINTS]
    if extra and extra_joints == "error":
        raise InputError(
            f"joints file '{path}' has joints beyond the AnimatedDrawings humanoid (two arms, two legs): "
            f"{', '.join(extra)}; remove them, or set drawing.extra_joints to 'extend' (rig them as extra "
            f"limbs) or 'ignore' (they then move with the nearest body bones)")
    _check_loops(parents, path)
    bones = [np.linalg.norm(joints[n] - joints[p]) for n, p in parents.items() if p is not None]
    if bones and sum(b < 1.0 for b in bones) > len(bones) / 2:  # a collapsed rig: every bone of zero length
        c = np.mean(list(joints.values()), axis=0)
        raise InputError(f"joints file '{path}': {sum(b < 1.0 for b in bones)} of its {len(bones)} bones are shorter "
                         f"than a pixel (joints piled up near ({c[0]:.0f}, {c[1]:.0f})); place each joint on the "
                         f"body in the drawing")
    for name, xy in joints.items():
        if not (-0.5 <= xy[0] <= W - 0.5 and -0.5 <= xy[1] <= H - 0.5):
            raise InputError(f"joints file '{path}': joint '{name}' at ({xy[0]:g}, {xy[1]:g}) lies outside the "
                             f"{W}x{H} drawing; fix its loc")
    return layout_joints(joints, parents, path, W, H, mask, hair, image, snap_px, extra_joints, body_plan, data_names)


def layout_joints(joints: dict[str, np.ndarray], parents: dict[str, str | None], path, W: int, H: int,
                  mask: np.ndarray | None = None, hair: np.ndarray | None = None, image: np.ndarray | None = None,
                  snap_px: float = SNAP_PX, extra_joints: str = "extend", body_plan: str = "auto",
                  data_names: list[str] | None = None) -> CharCfgJoints:
    """AnimatedDrawings-named joints (name -> (2,) float64 pixel, inside the W x H drawing) and their
    parents -> the rig's joints (see :func:`read_char_cfg_joints`); ``path`` names their source in messages."""
    data_names = list(joints) if data_names is None else data_names
    norm = normalize_skeleton(joints, parents, path, body_plan)
    J, P = norm.joints, norm.parents
    if extra_joints == "ignore":
        J = {n: v for n, v in J.items() if n in AD_JOINTS}
    if mask is not None:  # the file's joints that are rigged, under their file names (for the message)
        kept = {f: joints[f] for f in joints if norm.renamed.get(f) in J}
        J.update({norm.renamed[f]: v for f, v in _snap_to_mask(kept, mask, snap_px, path).items()})
        if "root" not in joints:
            J["root"] = J["hip"]
    for n in norm.virtual:  # stubs stay inside the image and on the character
        J[n] = np.clip(J[n], 0.0, [W - 1.0, H - 1.0])
    if mask is not None and norm.virtual:
        J.update(nearest_inside(mask, {n: J[n] for n in norm.virtual}))
    free = [n for n in norm.free if n in J]
    limbs = [n for n in J if n not in AD_JOINTS and n not in free]
    out = ad_to_canonical({n: J[n] for n in AD_JOINTS}, mask, hair, image)
    names = extra_limb_names({n: J[n] for n in (*AD_JOINTS, *limbs)}, P, path) if limbs else {}
    if limbs:
        out.update(extend_limbs(out, {n: J[n] for n in limbs}, names, mask))
    rig_name = {n: AD_TO_CANONICAL.get(n, n) for n in AD_JOINTS}
    rig_name.update({"root": "hips", "hip": "hips", "torso": "chest", "neck": "head"})
    rig_name.update(names)
    rig_name.update({n: n for n in free})
    free_parents = {}
    for n in free:  # parents precede children in the file's tree order
        out[n] = np.asarray(J[n], np.float32)
        free_parents[n] = rig_name[str(P[n])]
    virtual = sorted({AD_TO_CANONICAL[n] for n in norm.virtual} |
                     {f"{AD_TO_CANONICAL[n][:-4]}_shoulder" for n in norm.virtual if n.endswith("_shoulder")})
    ren = norm.renamed
    roles = {}
    for f in data_names:
        if f not in ren or ren[f] not in rig_name or (extra_joints == "ignore" and ren[f] not in AD_JOINTS):
            roles[f] = {"joint": "", "moves": "ignored (follows the nearest bones through skinning)"}
            continue
        r = rig_name[ren[f]]
        if ren[f] in free:
            moves = f"keeps its rest pose on {free_parents[r]}"
        elif r in names.values():
            moves = f"like {base_name_of(r)}"
        else:
            moves = "driven by the motion"
        roles[f] = {"joint": r, "moves": moves}
    for n in virtual:
        roles[f"({n})"] = {"joint": n, "moves": "virtual: the drawing has no such limb; no vertex follows it"}
    return CharCfgJoints(out, free_parents, virtual, norm.body_plan, roles)


def describe_roles(meta: dict) -> list[str]:
    """One line per joint of a char_cfg that is not simply driven by the motion (extra limbs, extra
    heads, free and virtual joints), from ``Drawing.meta`` as :meth:`CharCfgJoints.meta` wrote it."""
    roles = meta.get("joint_roles") or {}
    lines = [f"{f} -> {r['joint'] or '(none)'}: {r['moves']}" for f, r in roles.items()
             if r["moves"] != "driven by the motion"]
    if meta.get("body_plan", "biped") != "biped":
        lines.insert(0, f"body plan: {meta['body_plan']}")
    return lines


def base_name_of(name: str) -> str:
    """``right_arm_2`` -> ``right_arm`` (the canonical twin of an extra-limb joint)."""
    m = AD_COPY.match(name)
    return m.group("base") if m else name


def _check_loops(parents: dict[str, object], path) -> None:
    """InputError naming the joints when the parents form a loop (or no joint is the root)."""
    for start in parents:
        seen, n = [], start
        while n is not None:
            if n in seen:
                raise InputError(f"joints file '{path}': the parents of joint '{n}' form a loop "
                                 f"({' -> '.join((*seen[seen.index(n):], n))}); fix the parent names")
            seen.append(n)
            n = parents[n]


def extra_limb_names(joints: dict[str, np.ndarray], parents: dict[str, object], path) -> dict[str, str]:
    """Extended canonical name (``<canonical>_<k>``, k >= 2) for every joint of a char_cfg.yaml that
    AD does not define (see the module doc). joints: name -> (2,) pixel (x, y); parents: name ->
    parent name (None for the root). Raises InputError naming the joint when it fits no limb."""
    extra = [n for n in joints if n not in AD_JOINTS]
    depth: dict[str, int] = {n: 0 for n in AD_JOINTS}

    def depth_of(n: str, seen=()) -> int:
        if n not in depth:
            if n in seen:
                raise InputError(f"joints file '{path}': the parents of joint '{n}' form a loop "
                                 f"({' -> '.join((*seen, n))}); fix the parent names")
            depth[n] = depth_of(str(parents[n]), (*seen, n)) + 1 if parents[n] is not None else 0
        return depth[n]

    for n in extra:
        if parents[n] is None:
            raise InputError(f"joints file '{path}': extra joint '{n}' has no parent; an extra limb hangs "
                             f"from 'torso' (an arm) or 'root' (a leg)")
        depth_of(n)
    fix = ("extra limbs are chains like the AD ones: shoulder -> elbow -> hand hanging from 'torso', "
           "hip -> knee -> foot hanging from 'root' (e.g. right_shoulder2, right_elbow2, right_hand2)")
    twin: dict[str, str] = {n: n for n in AD_JOINTS}
    k_of: dict[str, int] = {}
    names: dict[str, str] = {}
    used = set(AD_TO_CANONICAL.values())
    centre_x = float(joints["torso"][0])
    for n in sorted(extra, key=lambda n: (depth[n], n)):
        p = str(parents[n])
        m = AD_COPY.match(n)
        if m and m.group("base") in ("head", "neck"):  # an extra head: a copy of the head, on the neck
            k = max(int(m.group("k")), 2)
            while f"head_{k}" in used:
                k += 1
            twin[n], k_of[n], names[n] = "neck", k, f"head_{k}"
            used.add(names[n])
            continue
        pt = twin.get(p, p)
        if m and m.group("base") in AD_LIMB_CHILD:
            t = m.group("base")
            if AD_JOINTS[t] != pt:
                raise InputError(f"joints file '{path}': joint '{n}' is named as a copy of '{t}', but its "
                                 f"parent '{p}' is not '{AD_JOINTS[t]}' or a copy of it; fix its parent "
                                 f"({fix})")
        elif pt in ("torso", "root", "hip"):
            side = "right" if float(joints[n][0]) < centre_x else "left"  # the character's right: image left
            t = f"{side}_shoulder" if pt == "torso" else f"{side}_hip"
        elif AD_LIMB_CHILD.get(pt):
            t = AD_LIMB_CHILD[pt]
        else:
            raise InputError(f"joints file '{path}': extra joint '{n}' (parent '{p}') belongs to no arm or "
                             f"leg, so it cannot be rigged; remove it, or rename and re-parent it ({fix})")
        base = AD_TO_CANONICAL[t]
        if p in k_of:
            k = k_of[p]
        else:  # a new limb: the first free copy number (its canonical parent must have no copy k either)
            parent_base = AD_TO_CANONICAL.get(AD_JOINTS[t])
            k = int(m.group("k")) if m and int(m.group("k")) >= 2 else 2
            while f"{base}_{k}" in used or (parent_base and f"{parent_base}_{k}" in used):
                k += 1
        if f"{base}_{k}" in used:
            raise InputError(f"joints file '{path}': joint '{n}' is a second '{t}' on one extra limb; {fix}")
        twin[n], k_of[n], names[n] = t, k, f"{base}_{k}"
        used.add(names[n])
    return names


def extend_limbs(canonical: dict[str, np.ndarray], extra: dict[str, np.ndarray], names: dict[str, str],
                 mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Extended-limb joints (name -> (2,) float32 pixel) from the extra AD joints ``extra`` renamed by
    ``names`` (:func:`extra_limb_names`), plus a clavicle ``*_shoulder_<k>`` for each extra arm, 40% of
    the way from the spine axis to its shoulder joint (as for the canonical arms)."""
    chest = canonical["chest"].astype(np.float64)
    u = unit(canonical["head"].astype(np.float64) - chest)
    out = {names[n]: np.asarray(xy, np.float64) for n, xy in extra.items()}
    clavicles = {}
    for name, arm in out.items():
        m = AD_COPY.match(name)
        if m.group("base").endswith("_arm"):
            anchor = chest + float(np.dot(arm - chest, u)) * u
            clavicles[f"{m.group('base')[:-4]}_shoulder_{m.group('k')}"] = anchor + 0.4 * (arm - anchor)
    if mask is not None:
        clavicles = nearest_inside(mask, clavicles)
    out.update(clavicles)
    return {n: np.asarray(v, np.float32) for n, v in sorted(out.items())}


def _snap_to_mask(joints: dict[str, np.ndarray], mask: np.ndarray, snap_px: float, path) -> dict[str, np.ndarray]:
    """Move joints within ``snap_px`` of the silhouette onto its nearest pixel; refuse farther ones."""
    H, W = mask.shape
    dist, labels = cv2.distanceTransformWithLabels((~mask).astype(np.uint8), cv2.DIST_L2, 5,
                                                   labelType=cv2.DIST_LABEL_PIXEL)
    # label -> coordinates of the zero (foreground) pixel it names
    fy, fx = np.nonzero(mask)
    lut = np.zeros((labels.max() + 1, 2), np.float64)
    lut[labels[fy, fx]] = np.stack([fx, fy], axis=1)
    out = {}
    for name, xy in joints.items():
        j, i = int(np.clip(round(xy[0]), 0, W - 1)), int(np.clip(round(xy[1]), 0, H - 1))
        if mask[i, j]:
            out[name] = xy
            continue
        d = float(dist[i, j])
        if d > snap_px:
            raise InputError(f"joints file '{path}': joint '{name}' at ({xy[0]:g}, {xy[1]:g}) is {d:.0f} px outside "
                             f"the character's silhouette (tolerance {snap_px:g} px); move it onto the character "
                             f"or check that the mask belongs to this drawing")
        out[name] = lut[labels[i, j]].copy()
    return out



def write_char_cfg(path: str | Path, joints: dict[str, np.ndarray], image_shape: tuple[int, ...]) -> Path:
    """Write canonical joints as an AnimatedDrawings char_cfg.yaml (atomic)."""
    import yaml

    from rig2wave.io.files import write_text

    ad = canonical_to_ad(joints)
    skel = [{"loc": [int(round(float(ad[n][0]))), int(round(float(ad[n][1])))], "name": n, "parent": p}
            for n, p in AD_JOINTS.items()]
    data = {"height": int(image_shape[0]), "skeleton": skel, "width": int(image_shape[1])}
    return write_text(path, yaml.safe_dump(data, sort_keys=True))
