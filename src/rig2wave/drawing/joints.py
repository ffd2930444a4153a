"""2D joints of a drawing: AnimatedDrawings ``char_cfg.yaml`` files and automatic detection.

Both paths first produce the 16 AnimatedDrawings (AD) joints, then :func:`ad_to_canonical` maps them to
the canonical set of :data:`rig2wave.domain.CANONICAL_JOINTS` and derives the joints AD lacks:

* hips = AD root/hip, chest = AD torso, spine = midway between them;
* arms: AD shoulder -> ``*_arm`` (the shoulder joint), elbow -> ``*_forearm``, hand -> ``*_hand``;
  legs: AD hip -> ``*_up_leg``, knee -> ``*_leg``, foot -> ``*_foot``;
* head region: AD annotators put "neck" at the centre of the head (all three AD examples do), so it is
  used as the direction of the head from the chest. ``head_top`` is where the ray chest -> AD neck leaves
  the silhouette; the neck is the narrowest cross-section of the body (hair removed) between chest and
  head top: ``head`` at its top (skull base / chin), ``neck`` at its base. Without a clear narrowing
  (a head-less candy-corn body) they are placed at fixed fractions of chest -> AD neck.
* clavicles ``*_shoulder`` 40% of the way from the spine axis to the arm joint;
* face points (OpenPose-18 nose, eyes, ears): on drawn eyes when the drawing shows a pair of dark
  dots on the head (:func:`find_eyes`), else at the head centre, scaled by the head's width.

Extra limbs (a six-armed or four-legged drawing): joints of a char_cfg.yaml beyond AD's 16 become
extended canonical limbs ``<canonical>_<k>`` (see :mod:`rig2wave.rig.skeleton`) by
:func:`extra_limb_names`: each extra joint copies a canonical "twin", taken from its name
(``right_shoulder2``, ``right_elbow_2``) or else from its place in the tree (a chain hanging from
the torso is an arm, from the root a leg, on the side of the image it lies on; below an arm joint
the next joint of the arm). An extra arm gets its own clavicle ``*_shoulder_<k>``, derived as for
the canonical ones.

:func:`canonical_to_ad` maps back (AD neck = head centre), e.g. to compare with AD annotations.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

from rig2wave.domain import CANONICAL_JOINTS
from rig2wave.errors import InputError

#: AnimatedDrawings joint name -> its parent (the layout of AD's char_cfg.yaml).
AD_JOINTS: dict[str, str | None] = {
    "root": None, "hip": "root", "torso": "hip", "neck": "torso",
    "right_shoulder": "torso", "right_elbow": "right_shoulder", "right_hand": "right_elbow",
    "left_shoulder": "torso", "left_elbow": "left_shoulder", "left_hand": "left_elbow",
    "right_hip": "root", "right_knee": "right_hip", "right_foot": "right_knee",
    "left_hip": "root", "left_knee": "left_hip", "left_foot": "left_knee",
}
#: AD name -> canonical name, for the joints that map one to one.
AD_TO_CANONICAL = {
    "torso": "chest",
    "right_shoulder": "right_arm", "right_elbow": "right_forearm", "right_hand": "right_hand",
    "left_shoulder": "left_arm", "left_elbow": "left_forearm", "left_hand": "left_hand",
    "right_hip": "right_up_leg", "right_knee": "right_leg", "right_foot": "right_foot",
    "left_hip": "left_up_leg", "left_knee": "left_leg", "left_foot": "left_foot",
}
#: AD limb joint -> the next joint of its limb (None at the hand/foot); the joints extra limbs copy.
AD_LIMB_CHILD: dict[str, str | None] = {
    f"{s}_{a}": (f"{s}_{b}" if b else None) for s in ("right", "left")
    for a, b in (("shoulder", "elbow"), ("elbow", "hand"), ("hand", None),
                 ("hip", "knee"), ("knee", "foot"), ("foot", None))}
#: Distance (px) within which a given joint outside the silhouette is snapped onto it.
SNAP_PX = 6.0
#: choices of DrawingConfig.extra_joints
EXTRA_JOINTS_MODES = ("extend", "error", "ignore")
_AD_COPY = re.compile(r"^(?P<base>[a-z_]+?)_?(?P<k>\d+)$")


# --------------------------------------------------------------------------------------
# Reading char_cfg.yaml
# --------------------------------------------------------------------------------------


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
        m = _AD_COPY.match(n)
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
    u = _unit(canonical["head"].astype(np.float64) - chest)
    out = {names[n]: np.asarray(xy, np.float64) for n, xy in extra.items()}
    clavicles = {}
    for name, arm in out.items():
        m = _AD_COPY.match(name)
        if m.group("base").endswith("_arm"):
            anchor = chest + float(np.dot(arm - chest, u)) * u
            clavicles[f"{m.group('base')[:-4]}_shoulder_{m.group('k')}"] = anchor + 0.4 * (arm - anchor)
    if mask is not None:
        clavicles = _nearest_inside(mask, clavicles)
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


# --------------------------------------------------------------------------------------
# AD joints -> canonical joints
# --------------------------------------------------------------------------------------


def _unit(v: np.ndarray, fallback=(0.0, -1.0)) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-6 else np.array(fallback, np.float64)


def _ray_exit(mask: np.ndarray, p: np.ndarray, d: np.ndarray, max_len: float) -> np.ndarray:
    """Last silhouette pixel on the ray p + t d (t >= 0, unit d) before it leaves ``mask`` for good
    (gaps shorter than 3 px are crossed)."""
    H, W = mask.shape
    t = np.arange(0.0, max_len, 0.5)
    q = p[None] + t[:, None] * d[None]
    j = np.round(q[:, 0]).astype(int)
    i = np.round(q[:, 1]).astype(int)
    inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    fg = np.zeros(len(t), bool)
    fg[inside] = mask[i[inside], j[inside]]
    if not fg.any():
        return p.copy()
    # stop at the first background run longer than 3 px (6 samples)
    bg_run = np.convolve(~fg, np.ones(6), mode="full")[: len(t)] >= 6
    stop = np.argmax(bg_run) if bg_run.any() else len(t)
    last = np.nonzero(fg[:stop])[0]
    return q[last[-1]] if len(last) else p.copy()


def _chord_widths(mask: np.ndarray, centres: np.ndarray, v: np.ndarray, reach: float) -> np.ndarray:
    """Width (px) of the silhouette run through each centre (S, 2) along the unit direction v."""
    H, W = mask.shape
    k = np.arange(-reach, reach + 0.5, 1.0)
    q = centres[:, None, :] + k[None, :, None] * v[None, None, :]
    j = np.round(q[..., 0]).astype(int)
    i = np.round(q[..., 1]).astype(int)
    inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    fg = np.zeros(q.shape[:2], bool)
    fg[inside] = mask[i[inside], j[inside]]
    c = len(k) // 2
    idx = np.arange(len(k))[None, :]
    left_bg = np.where(~fg[:, : c + 1], idx[:, : c + 1], -1).max(axis=1)
    right_bg = np.where(~fg[:, c:], idx[:, c:], len(k)).min(axis=1)
    width = (right_bg - left_bg - 1).astype(np.float64)
    width[~fg[:, c]] = 0.0
    return width


def ad_to_canonical(ad: dict[str, np.ndarray], mask: np.ndarray | None = None,
                    hair: np.ndarray | None = None, image: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Canonical joints (CANONICAL_JOINTS, with face points) from the 16 AD joints (see module doc).

    mask / hair: (H, W) bool silhouette and front hair mask; without a mask the head is placed by
    proportions only. image: (H, W, 3) uint8 drawing; when given, drawn eyes (a pair of dark blobs
    level with each other on the head) place the eyes, nose and ears (see :func:`find_eyes`).
    """
    P = {k: np.asarray(v, np.float64) for k, v in ad.items()}
    out: dict[str, np.ndarray] = {"hips": P.get("hip", P["root"])}
    for a, c in AD_TO_CANONICAL.items():
        out[c] = P[a]
    chest, hint = out["chest"], P["neck"]
    out["spine"] = 0.5 * (out["hips"] + chest)
    u = _unit(hint - chest)  # up the head axis
    v = np.array([-u[1], u[0]])  # towards image right (the character's left)
    L_hint = max(float(np.linalg.norm(hint - chest)), 1.0)
    if mask is not None:
        body = mask & ~hair if hair is not None else mask
        if body.sum() < 0.5 * mask.sum():
            body = mask
        head_top = _ray_exit(mask, hint, u, 4.0 * L_hint)
        L = float(np.dot(head_top - chest, u))
        s = np.linspace(0.0, 1.0, 65)
        centres = chest[None] + (s * L)[:, None] * u[None]
        width = _chord_widths(body, centres, v, reach=max(mask.shape))
        search = (s >= 0.1) & (s <= 0.8)
        k = int(np.argmin(np.where(search, width, np.inf)))
        w_min, w_above, w_below = width[k], width[k:].max(), width[: k + 1].max()
        if w_min > 0 and w_min < 0.7 * min(w_above, w_below):
            narrow = np.nonzero(width <= 1.25 * w_min)[0]
            runs = np.split(narrow, np.nonzero(np.diff(narrow) > 1)[0] + 1)
            run = next(r for r in runs if k in r)
            s_head, s_neck = s[run[-1]], s[run[0]]
            s_neck = max(s_neck, 0.35 * s_head)
        else:
            s_hint = float(np.dot(hint - chest, u)) / max(L, 1.0)
            s_head, s_neck = 0.5 * s_hint, 0.25 * s_hint
        out["head"] = chest + s_head * L * u
        out["neck"] = chest + s_neck * L * u
        centre = 0.5 * (out["head"] + head_top)
        r = 0.5 * float(_chord_widths(body, centre[None], v, reach=max(mask.shape))[0])
    else:
        head_top = hint + 0.7 * L_hint * u
        out["head"] = chest + 0.5 * L_hint * u
        out["neck"] = chest + 0.25 * L_hint * u
        centre = 0.5 * (out["head"] + head_top)
    L_head = float(np.linalg.norm(head_top - out["head"]))
    if mask is None or not 0.15 * L_head < r:
        r = 0.4 * L_head
    r = min(r, 0.6 * L_head)  # heads are about round; wider chords hold pigtails or hair
    out["head_top"] = head_top
    # kids draw eyes at about the head's centre height, the nose a little below, ears at eye level
    eyes = None
    if image is not None and mask is not None:
        eyes = find_eyes(image, body, centre, u, L_head, r)
    if eyes is not None:
        out["right_eye"], out["left_eye"] = eyes
        mid = 0.5 * (eyes[0] + eyes[1])
        d_eyes = float(np.linalg.norm(eyes[1] - eyes[0]))
        out["nose"] = mid - 0.4 * d_eyes * u
        out["right_ear"] = mid + float(np.dot(centre - 0.9 * r * v - mid, v)) * v
        out["left_ear"] = mid + float(np.dot(centre + 0.9 * r * v - mid, v)) * v
    else:
        out["nose"] = centre - 0.1 * L_head * u
        out["right_eye"] = centre - 0.35 * r * v
        out["left_eye"] = centre + 0.35 * r * v
        out["right_ear"] = centre - 0.9 * r * v
        out["left_ear"] = centre + 0.9 * r * v
    for side in ("right", "left"):
        arm = out[f"{side}_arm"]
        anchor = chest + float(np.dot(arm - chest, u)) * u  # the arm's level on the spine axis
        out[f"{side}_shoulder"] = anchor + 0.4 * (arm - anchor)
    if mask is not None:  # derived joints stay on the character
        derived = [n for n in out if n not in AD_TO_CANONICAL.values() and n != "hips"]
        out.update(_nearest_inside(mask, {n: out[n] for n in derived}))
    names = [n for n, _ in CANONICAL_JOINTS]
    return {n: np.asarray(out[n], np.float32) for n in names}


def find_eyes(image: np.ndarray, body: np.ndarray, centre: np.ndarray, u: np.ndarray, L_head: float,
              r: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Drawn eyes on the head: two dark blobs (luminance < 110 and 60 below the head's median) of
    similar size, level with each other along the head axis ``u`` (within 0.15 L_head), 0.25..1.4 r
    apart across it, their midpoint within 0.35 r of the axis, each an isolated dot (its 3-px ring at
    most 20% dark) and compact (bounding-box aspect <= 3, fill >= 40%), in the head box (centre +- r across, +- 0.3 L_head along). Returns (right_eye, left_eye) pixel (x, y) (right = image-left when the head is
    upright) or None when no such pair exists."""
    H, W = body.shape
    v = np.array([-u[1], u[0]])
    yy, xx = np.mgrid[0:H, 0:W]
    rel = np.stack([xx - centre[0], yy - centre[1]], axis=-1).astype(np.float32)
    a, b = rel @ v.astype(np.float32), rel @ u.astype(np.float32)
    box = body & (np.abs(a) < r) & (np.abs(b) < 0.3 * L_head)
    if box.sum() < 50:
        return None
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    dark = box & (gray < min(110.0, float(np.median(gray[box])) - 60.0))
    n, lab, stats, cents = cv2.connectedComponentsWithStats(dark.astype(np.uint8), connectivity=8)
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    ok = (area >= max(4.0, 2e-4 * box.sum())) & (area <= 0.06 * box.sum())
    # an eye is an isolated dot: the 3-px ring around it is light (not part of a dark scribble)
    gray_dark = gray < min(110.0, float(np.median(gray[box])) - 60.0)
    for k in np.nonzero(ok)[0]:
        x, y, w, h = stats[k + 1, :4]
        if max(w, h) > 3 * min(w, h) or area[k] < 0.4 * w * h:  # a stroke, not a dot
            ok[k] = False
            continue
        y0, y1, x0, x1 = max(y - 4, 0), min(y + h + 4, H), max(x - 4, 0), min(x + w + 4, W)
        blob = lab[y0:y1, x0:x1] == k + 1
        ring = cv2.dilate(blob.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool) & ~blob
        if gray_dark[y0:y1, x0:x1][ring].mean() > 0.2:
            ok[k] = False
    idx = np.nonzero(ok)[0] + 1
    if len(idx) < 2:
        return None
    P = cents[idx] - centre[None]
    A, B = P @ v, P @ u
    best, best_score = None, np.inf
    for i in range(len(idx)):
        for j in range(i + 1, len(idx)):
            da, db = abs(A[i] - A[j]), abs(B[i] - B[j])
            ratio = max(area[idx[i] - 1], area[idx[j] - 1]) / min(area[idx[i] - 1], area[idx[j] - 1])
            mid_a = 0.5 * (A[i] + A[j])
            if db > 0.15 * L_head or not 0.25 * r <= da <= 1.4 * r or abs(mid_a) > 0.35 * r or ratio > 3:
                continue
            score = db / L_head + abs(mid_a) / r + abs(0.5 * (B[i] + B[j])) / L_head
            if score < best_score:
                best, best_score = (i, j), score
    if best is None:
        return None
    i, j = best if A[best[0]] < A[best[1]] else best[::-1]
    return cents[idx[i]].astype(np.float64), cents[idx[j]].astype(np.float64)


def _nearest_inside(mask: np.ndarray, pts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    H, W = mask.shape
    fy, fx = np.nonzero(mask)
    out = {}
    for n, p in pts.items():
        j, i = int(np.clip(round(p[0]), 0, W - 1)), int(np.clip(round(p[1]), 0, H - 1))
        if mask[i, j]:
            out[n] = p
        else:
            k = int(np.argmin((fx - p[0]) ** 2 + (fy - p[1]) ** 2))
            out[n] = np.array([fx[k], fy[k]], np.float64)
    return out


def canonical_to_ad(joints: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The 16 AD joints from canonical ones (AD neck = head centre, as AD annotates it)."""
    out = {"root": joints["hips"], "hip": joints["hips"],
           "neck": 0.5 * (np.asarray(joints["head"]) + np.asarray(joints["head_top"]))}
    out.update({a: joints[c] for a, c in AD_TO_CANONICAL.items()})
    return {n: np.asarray(out[n], np.float32) for n in AD_JOINTS}


def write_char_cfg(path: str | Path, joints: dict[str, np.ndarray], image_shape: tuple[int, ...]) -> Path:
    """Write canonical joints as an AnimatedDrawings char_cfg.yaml (atomic)."""
    import yaml

    from rig2wave.io.files import write_text

    ad = canonical_to_ad(joints)
    skel = [{"loc": [int(round(float(ad[n][0]))), int(round(float(ad[n][1])))], "name": n, "parent": p}
            for n, p in AD_JOINTS.items()]
    data = {"height": int(image_shape[0]), "skeleton": skel, "width": int(image_shape[1])}
    return write_text(path, yaml.safe_dump(data, sort_keys=True))


# --------------------------------------------------------------------------------------
# Automatic joints from the silhouette
# --------------------------------------------------------------------------------------

#: Working height (px) of the silhouette for the skeleton graph.
AUTO_HEIGHT_PX = 256
#: The root sits this fraction of the character height above the top of the gap between the legs.
CROTCH_RAISE = 0.05
#: The shoulder is where the hand-to-body path's radius first exceeds this multiple of the arm's.
SHOULDER_WIDENING = 1.5


def auto_joints(mask: np.ndarray, image: np.ndarray | None = None,
                hair: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Canonical joints detected from a roughly frontal A/T-pose silhouette.

    mask: (H, W) bool; image: (H, W, 3) uint8 drawing, used to find drawn eyes (optional); hair: (H, W)
    bool front hair mask, removed from the silhouette so hair is not taken for limbs. Returns canonical joint
    name -> (2,) float32 pixel (x, y). Raises InputError when the silhouette has no humanoid layout.
    """
    body = mask
    if hair is not None:
        from rig2wave.drawing.foreground import largest_component

        b = largest_component(mask & ~hair)
        if b.sum() > 0.5 * mask.sum():
            body = b
    ad = auto_ad_joints(body)
    return ad_to_canonical(ad, mask, hair, image)


def _skeleton_graph(small: np.ndarray):
    """Pixel graph of the skeleton of ``small`` (h, w) bool: (ys, xs, csr adjacency, degree)."""
    from scipy.sparse import coo_matrix
    from skimage.morphology import skeletonize

    sk = skeletonize(small)
    n, lab = cv2.connectedComponents(sk.astype(np.uint8), connectivity=8)
    if n > 2:
        sizes = np.bincount(lab.ravel())[1:]
        sk = lab == 1 + int(np.argmax(sizes))
    ys, xs = np.nonzero(sk)
    h, w = sk.shape
    index = -np.ones((h + 2, w + 2), np.int64)
    index[ys + 1, xs + 1] = np.arange(len(ys))
    rows, cols, wts = [], [], []
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
        nb = index[ys + 1 + dy, xs + 1 + dx]
        ok = nb >= 0
        rows.append(np.arange(len(ys))[ok])
        cols.append(nb[ok])
        wts.append(np.full(ok.sum(), np.hypot(dy, dx)))
    r, c, wt = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
    A = coo_matrix((np.concatenate([wt, wt]), (np.concatenate([r, c]), np.concatenate([c, r]))),
                   shape=(len(ys), len(ys))).tocsr()
    degree = np.diff(A.indptr)
    return ys.astype(np.float64), xs.astype(np.float64), A, degree


def _path(pred: np.ndarray, src: int, dst: int) -> np.ndarray:
    """Node indices from src to dst along a dijkstra predecessor row."""
    out = [dst]
    while out[-1] != src:
        p = pred[out[-1]]
        if p < 0:
            return np.array([dst])
        out.append(int(p))
    return np.array(out[::-1])


def _arclen(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])


def auto_ad_joints(mask: np.ndarray) -> dict[str, np.ndarray]:
    """The 16 AD joints of a frontal A/T-pose silhouette (H, W) bool, as pixel (x, y) float64.

    On the skeleton graph of the silhouette (scaled to AUTO_HEIGHT_PX): feet are the lowest skeleton
    ends left and right of the centroid, hands the most lateral ends above the lower quarter, the
    head the top end nearest the centre line. The root sits CROTCH_RAISE * height above the top of the
    gap between the legs (or at the top of the foot-to-foot path when the legs touch), midway between
    the hips, which lie on the legs' centre lines; shoulders are where the hand-to-centre path widens
    beyond SHOULDER_WIDENING x the arm's radius; elbows halve the arm paths, knees sit halfway down from
    hip to foot; hands and feet are the widest points of their last 15%; the chest (AD torso) is on the
    spine path at the shoulders' height and the AD neck halfway from it to the head end.
    """
    from scipy.sparse.csgraph import dijkstra

    ys0, xs0 = np.nonzero(mask)
    if len(ys0) < 64:
        raise InputError("the silhouette is empty; automatic joints need a character mask")
    y0, y1, x0, x1 = ys0.min(), ys0.max() + 1, xs0.min(), xs0.max() + 1
    f = AUTO_HEIGHT_PX / float(y1 - y0)
    pad = 4
    crop = np.pad(mask[y0:y1, x0:x1], pad).astype(np.float32)
    size = (max(8, int(round(crop.shape[1] * f))), max(8, int(round(crop.shape[0] * f))))
    small = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), 1.5) > 0.5
    fx, fy = size[0] / crop.shape[1], size[1] / crop.shape[0]

    def to_image(p):  # small (x, y) -> image (x, y)
        return np.array([p[0] / fx - pad + x0, p[1] / fy - pad + y0], np.float64)

    dt = cv2.distanceTransform(np.pad(small, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
    ys, xs, A, degree = _skeleton_graph(small)
    if len(ys) < 10:
        raise InputError("the silhouette is too small or too thin for automatic joints; give --joints")
    XY = np.stack([xs, ys], axis=1)
    r = dt[ys.astype(int), xs.astype(int)]
    sy, sx = np.nonzero(small)
    cx, cy = sx.mean(), sy.mean()
    c = int(np.argmin((xs - cx) ** 2 + (ys - cy) ** 2))
    ends = np.nonzero(degree == 1)[0]
    h = float(sy.max() - sy.min())
    fail = ("automatic joints found no {} in the silhouette (they need a roughly frontal A/T pose with "
            "arms and legs apart); give the joints with --joints char_cfg.yaml")
    lhs, rhs = ends[xs[ends] < cx], ends[xs[ends] >= cx]
    if not len(lhs) or not len(rhs):
        raise InputError(fail.format("two separate legs"))
    RF, LF = int(lhs[np.argmax(ys[lhs])]), int(rhs[np.argmax(ys[rhs])])
    arm_zone = max(ys[RF], ys[LF]) - 0.25 * h
    cand_r = [e for e in lhs if e != RF and ys[e] < arm_zone]
    cand_l = [e for e in rhs if e != LF and ys[e] < arm_zone]
    if not cand_r or not cand_l:
        raise InputError(fail.format("two arms"))
    RH = int(cand_r[np.argmin(xs[cand_r])])
    LH = int(cand_l[np.argmax(xs[cand_l])])
    rest = [e for e in ends if e not in (RF, LF, RH, LH) and ys[e] < cy]
    if not rest:
        raise InputError(fail.format("head"))
    HT = int(rest[np.argmin(ys[rest] + 0.5 * np.abs(xs[rest] - cx))])

    _, pred = dijkstra(A, directed=False, indices=[c, RF], return_predecessors=True)
    legs = _path(pred[1], RF, LF)
    crotch = int(legs[np.argmin(ys[legs])])
    root = XY[crotch].copy()
    # the top of the gap between the legs (scanning up from between the legs, halfway down from the
    # skeleton junction to the feet) is a better crotch than the junction, which sits high in a wide body
    gy = int(round(0.5 * (root[1] + min(ys[RF], ys[LF]))))
    k_crotch = int(np.nonzero(legs == crotch)[0][0])
    xr = xs[legs[: k_crotch + 1]][np.argmin(np.abs(ys[legs[: k_crotch + 1]] - gy))]
    xl = xs[legs[k_crotch:]][np.argmin(np.abs(ys[legs[k_crotch:]] - gy))]
    gx = int(round(0.5 * (xr + xl)))
    col = small[: gy + 1, gx]
    if not col[gy]:
        fg_rows = np.nonzero(col)[0]
        if len(fg_rows):
            root[1] = max(root[1], fg_rows[-1] - CROTCH_RAISE * h)
    ad: dict[str, np.ndarray] = {}
    hip_x = []
    for side, path in (("right", legs[: k_crotch + 1][::-1]), ("left", legs[k_crotch:])):
        pts = XY[path]  # crotch -> foot
        yf = pts[-1, 1]
        span = max(yf - root[1], 1.0)
        upper = (pts[:, 1] >= root[1] + 0.15 * span) & (pts[:, 1] <= root[1] + 0.35 * span)
        hip = np.array([pts[upper, 0].mean() if upper.any() else pts[len(pts) // 4, 0], root[1]])
        s = _arclen(pts)
        tail = s >= 0.85 * s[-1]
        foot = pts[np.nonzero(tail)[0][np.argmax(r[path][tail])]]
        below = pts[:, 1] > hip[1]
        y_knee = 0.5 * (hip[1] + foot[1])
        cand = np.nonzero(below)[0] if below.any() else np.arange(len(pts))
        knee = pts[cand[np.argmin(np.abs(pts[cand, 1] - y_knee))]]
        ad[f"{side}_hip"], ad[f"{side}_knee"], ad[f"{side}_foot"] = to_image(hip), to_image(knee), to_image(foot)
        hip_x.append(hip[0])
    ad["root"] = ad["hip"] = to_image(np.array([np.mean(hip_x), root[1]]))
    shoulder_y = []
    for side, end in (("right", RH), ("left", LH)):
        path = _path(pred[0], c, end)[::-1]  # hand -> centre
        pts, rad = XY[path], r[path]
        s = _arclen(pts)
        if s[-1] <= 0:
            raise InputError(fail.format(f"{side} arm"))
        hand_zone = s <= 0.15 * s[-1]
        hand = pts[np.nonzero(hand_zone)[0][np.argmax(rad[hand_zone])]]
        arm_zone_k = (s > 0.15 * s[-1]) & (s <= 0.5 * s[-1])
        r_arm = float(np.median(rad[arm_zone_k])) if arm_zone_k.any() else float(np.median(rad))
        wide = np.nonzero((s > 0.15 * s[-1]) & (rad > SHOULDER_WIDENING * r_arm + 1.0))[0]
        k = int(wide[0]) if len(wide) else int(np.searchsorted(s, 0.6 * s[-1]))
        shoulder = pts[min(k, len(pts) - 1)]
        k_el = int(np.argmin(np.abs(s - 0.5 * (s[0] + s[min(k, len(s) - 1)]))))
        ad[f"{side}_shoulder"], ad[f"{side}_elbow"], ad[f"{side}_hand"] = (
            to_image(shoulder), to_image(pts[k_el]), to_image(hand))
        shoulder_y.append(shoulder[1])
    # spine: root -> centre -> head end; chest at the shoulders' mean height, neck hint halfway to the head end
    spine = np.concatenate([_path(pred[0], c, crotch)[::-1], _path(pred[0], c, HT)[1:]])
    pts = XY[spine]
    s = _arclen(pts)
    above = pts[:, 1] <= root[1]
    cand = np.nonzero(above)[0] if above.any() else np.arange(len(pts))
    k_chest = int(cand[np.argmin(np.abs(pts[cand, 1] - np.mean(shoulder_y)))])
    k_hint = int(np.argmin(np.abs(s - 0.5 * (s[k_chest] + s[-1]))))
    ad["torso"], ad["neck"] = to_image(pts[k_chest]), to_image(pts[k_hint])
    return {n: ad[n] for n in AD_JOINTS}


def pck(pred: dict[str, np.ndarray], truth: dict[str, np.ndarray], height: float, alpha: float = 0.1) -> float:
    """Fraction of the joints of ``truth`` that ``pred`` places within alpha * height px."""
    d = [float(np.linalg.norm(np.asarray(pred[n], np.float64) - np.asarray(truth[n], np.float64))) for n in truth]
    return float(np.mean(np.array(d) <= alpha * height))
