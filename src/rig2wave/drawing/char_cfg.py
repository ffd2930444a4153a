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

from pathlib import Path

import cv2
import numpy as np

from rig2wave.drawing.ad_canonical import (AD_COPY, AD_JOINTS, AD_LIMB_CHILD, AD_TO_CANONICAL, ad_to_canonical,
                                           canonical_to_ad, nearest_inside, unit)
from rig2wave.errors import InputError

#: Distance (px) within which a given joint outside the silhouette is snapped onto it.
SNAP_PX = 6.0
#: choices of DrawingConfig.extra_joints
EXTRA_JOINTS_MODES = ("extend", "error", "ignore")


def read_char_cfg(path: str | Path, image_shape: tuple[int, ...], mask: np.ndarray | None = None,
                  hair: np.ndarray | None = None, snap_px: float = SNAP_PX,
                  extra_joints: str = "extend", image: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Read an AnimatedDrawings char_cfg.yaml (keys width, height, skeleton: [{loc, name, parent}]).

    image_shape: (H, W, ...) of the drawing the joints belong to; mask: (H, W) bool silhouette (joints
    outside it are snapped when within ``snap_px`` px, refused beyond); hair: (H, W) bool front hair
    mask (improves the neck/head estimate); image: (H, W, 3) uint8 drawing (drawn eyes place the face
    points). ``extra_joints``: joints AD does not define (extra limbs) are, with "extend", rigged as
    extra canonical limbs (:func:`extra_limb_names`); "error" refuses them, "ignore" drops them
    (their limbs then follow the nearest bones through skinning).
    Returns canonical joint name -> (2,) float32 pixel (x, y), extra limbs after the canonical joints.
    """
    import yaml

    path = Path(path)
    fix = "see the AnimatedDrawings char_cfg.yaml format (width, height, skeleton: [{loc: [x, y], name, parent}])"
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise InputError(f"joints file '{path}' does not exist; check the --joints path") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"joints file '{path}' cannot be read as YAML ({exc}); {fix}") from None
    if not isinstance(data, dict) or not isinstance(data.get("skeleton"), list):
        raise InputError(f"joints file '{path}' has no 'skeleton' list; {fix}")
    H, W = int(image_shape[0]), int(image_shape[1])
    for key, size in (("width", W), ("height", H)):
        if key in data and data[key] != size:
            raise InputError(f"joints file '{path}' is for an image with {key} {data[key]!r}, but the drawing "
                             f"is {W}x{H} pixels; give the char_cfg.yaml made for this drawing (or rescale "
                             f"its joints)")
    joints: dict[str, np.ndarray] = {}
    parents: dict[str, object] = {}
    for k, entry in enumerate(data["skeleton"]):
        if not isinstance(entry, dict) or "name" not in entry or "loc" not in entry:
            raise InputError(f"joints file '{path}': skeleton entry {k} ({entry!r}) needs 'name' and 'loc'; {fix}")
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
            raise InputError(f"joints file '{path}': joint '{name}' has loc {loc!r}; give two pixel numbers [x, y]")
        if name in joints:
            raise InputError(f"joints file '{path}': joint '{name}' appears twice; keep one")
        joints[name] = xy
        parents[name] = entry["parent"]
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
    if extra_joints == "ignore":
        joints = {n: v for n, v in joints.items() if n in AD_JOINTS}
        extra = []
    if "root" not in joints and "hip" in joints:
        joints["root"] = joints["hip"]
    joints.setdefault("hip", joints.get("root"))
    missing = [n for n in AD_JOINTS if joints.get(n) is None]
    if missing:
        raise InputError(f"joints file '{path}' lacks the joint(s) {', '.join(missing)}; all of "
                         f"{', '.join(AD_JOINTS)} are needed")
    for name, xy in joints.items():
        if not (-0.5 <= xy[0] <= W - 0.5 and -0.5 <= xy[1] <= H - 0.5):
            raise InputError(f"joints file '{path}': joint '{name}' at ({xy[0]:g}, {xy[1]:g}) lies outside the "
                             f"{W}x{H} drawing; fix its loc")
    if mask is not None:
        joints = _snap_to_mask(joints, mask, snap_px, path)
    out = ad_to_canonical({n: joints[n] for n in AD_JOINTS}, mask, hair, image)
    if extra:
        out.update(extend_limbs(out, {n: joints[n] for n in extra},
                                extra_limb_names(joints, parents, path), mask))
    return out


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
        pt = twin[p]
        m = AD_COPY.match(n)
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
