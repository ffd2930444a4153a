"""Retargeting a SourceMotion onto a character's skeleton in 3D (world-delta with rest alignment).

For every target joint j with a mapped source joint m(j), in world space:

* rest alignment O_j: the smallest rotation taking the target's rest bone direction onto the
  source's rest bone direction (bones j -> child); for hips and chest a full frame (up vector
  plus the right -> left hip/arm vector) so that twist is defined: O_j = F_s,rest F_t,rest^T;
* world delta Delta_j(t) = R^s_m(j)(t) (R^s_m(j),rest)^-1 (the BVH rest is the identity);
* target world rotation G_j(t) = C_j(t) Delta_j(t) O_j, where the swing C_j(t) corrects the bone
  direction onto the source chain's actual direction (identity when the source joints are
  parent and child; exact directions when a source chain collapses several joints);
  frame joints use G_j(t) = F_s(t) F_t,rest^T; leaves (hands, feet) use Delta_j(t) O_parent;
* local rotations L_j = G_parent^T G_j in the target's world-aligned rest convention.

The root moves by the source displacement times s = target leg length / source leg length;
the clip is grounded and, with foot cleanup, planted ankles are pinned with two-bone IK and no
ankle goes below its rest height. Landmark joints (face points, head_top) follow the head.
"""

from __future__ import annotations

import re

import numpy as np

from rig2wave.domain import LANDMARK_JOINTS, Motion, Skeleton
from rig2wave.errors import InputError
from rig2wave.motion import rotations as rot
from rig2wave.motion.config import MotionConfig
from rig2wave.motion.ik import two_bone_ik
from rig2wave.motion.mapping import LEG_JOINTS
from rig2wave.motion.source import SourceMotion, read_settings, source_from_ad_motion, source_from_bvh

#: joint -> the child that defines its bone direction
BONE_CHILD = {"spine": "chest", "neck": "head", "head": "head_top",
              **{f"{s}_{a}": f"{s}_{b}" for s in ("left", "right")
                 for a, b in (("shoulder", "arm"), ("arm", "forearm"), ("forearm", "hand"),
                              ("up_leg", "leg"), ("leg", "foot"))}}
#: frame joints: (up candidates in order, (left, right) lateral pair)
FRAME_JOINTS = {"hips": (("spine", "chest", "neck", "head"), ("left_up_leg", "right_up_leg")),
                "chest": (("neck", "head"), ("left_arm", "right_arm"))}
SIDES = ("left", "right")
#: trunk joints of a quadruped (turned only about the vertical, with the source's hips; never stood up)
TRUNK = ("hips", "spine", "chest", "neck", "head")
#: (hip, knee, ankle) of the legs foot cleanup pins; a quadruped's front legs are its arm chains
LEG_CHAINS = (("up_leg", "leg", "foot"),)
ARM_AS_LEG = (("arm", "forearm", "hand"),)


def body_plan(Q: np.ndarray, tj: dict[str, int], declared: str = "auto") -> tuple[str, float]:
    """('biped' | 'quadruped', facing) of a rest skeleton Q (J, 3): a quadruped's spine (hips -> chest)
    runs closer to horizontal than vertical; facing is +1 when its chest is towards +X, else -1."""
    d = Q[tj["chest"]] - Q[tj["hips"]]
    facing = 1.0 if d[0] >= 0 else -1.0
    if declared != "auto":
        return declared, facing
    return ("quadruped" if abs(d[0]) > abs(d[1]) else "biped"), facing


def _front_legs_from_legs(sj: dict[str, int], front_legs: str) -> dict[str, int]:
    """Source joints for a quadruped's front legs (its arm chains): the source's legs, the opposite one
    ('diagonal', a trot) or the same side ('same_side', as AnimatedDrawings' four_legs config)."""
    out = {k: v for k, v in sj.items() if not k.endswith(("_shoulder", "_arm", "_forearm", "_hand"))}
    for side in SIDES:
        src_side = side if front_legs == "same_side" else ("left" if side == "right" else "right")
        for arm, leg in (("arm", "up_leg"), ("forearm", "leg"), ("hand", "foot")):
            if f"{src_side}_{leg}" in sj:
                out[f"{side}_{arm}"] = sj[f"{src_side}_{leg}"]
    return out


def _trunk_turn(name: str, P: np.ndarray, sj: dict[str, int], yaw: np.ndarray) -> np.ndarray:
    """(F, 3, 3) turn about +Y of the source's hips (or chest) lateral vector away from its facing after
    ``yaw``: a quadruped's trunk turns where the source turns, but never leans or rolls with it (the
    spine stays horizontal, as AnimatedDrawings' four_legs keeps it)."""
    _, (lft, rgt) = FRAME_JOINTS[name]
    if lft not in sj or rgt not in sj:
        return np.broadcast_to(np.eye(3), (len(P), 3, 3)).copy()
    lat = P[:, sj[lft]] - P[:, sj[rgt]]
    ref = yaw @ np.array([1.0, 0.0, 0.0])
    theta = np.arctan2(lat[:, 2], lat[:, 0]) - np.arctan2(ref[2], ref[0])
    return rot.axis_rotation("Y", -theta)


def _count_output_frames(source: SourceMotion, fps: float) -> int:
    return int(np.floor((source.num_frames - 1) * fps / source.fps + 1e-9)) + 1


def prepare_source(source: SourceMotion, cfg: MotionConfig) -> SourceMotion:
    """Resample to cfg.fps and trim to [start, end) output frames, refusing over-long results."""
    fps = float(cfg.fps or source.fps)
    n = _count_output_frames(source, fps)
    end = n if cfg.end is None else min(cfg.end, n)
    if end - cfg.start > cfg.max_frames:
        raise InputError(f"motion '{source.meta.get('source', '?')}' has {end - cfg.start} frames at "
                         f"{fps:g} fps, more than the limit of {cfg.max_frames}; pick a part with "
                         f"--start/--end (output frames), e.g. --start 0 --end {cfg.max_frames}")
    return source.resampled(fps).trimmed(cfg.start, cfg.end)


def _lateral(P: np.ndarray, jidx: dict[str, int]) -> np.ndarray:
    """(3,) sum of the unit right -> left hip and arm vectors of P (J, 3) (the arms alone without legs)."""
    lat = np.zeros(3)
    for l, r in (("left_up_leg", "right_up_leg"), ("left_arm", "right_arm")):
        if l in jidx and r in jidx:
            v = P[jidx[l]] - P[jidx[r]]
            lat += v / max(np.linalg.norm(v), 1e-12)
    return lat


def heading_rotation(P: np.ndarray, jidx: dict[str, int]) -> np.ndarray:
    """Yaw (3, 3) about +Y turning the frame's right -> left hip and arm vectors onto +X."""
    lat = _lateral(P, jidx)
    theta = np.arctan2(lat[2], lat[0])
    return rot.axis_rotation("Y", theta)


def rest_facing(Prest: np.ndarray, sj: dict[str, int]) -> np.ndarray:
    """(3, 3) rotation Q turning a source rest pose Prest (J, 3) to stand up (+Y) and face +Z (its right -> left
    hips and arms onto +X): Prest @ Q.T is the rest pose the retargeting aligns bones with. An upright rest
    (hips -> head mostly +Y) is only turned about +Y (exactly the identity when it already faces +Z); a rest
    lying down (an FBX-converted 'Armature' that stands the body up in its frames) is turned by its whole
    body frame; identity when its lateral vectors run along its up vector. Exporters that face -Z or +-X in
    the rest pose (Rokoko, Truebones, Blender's -Y forward) or lie it down would otherwise leave bones' twist
    turned by that angle: the rest alignment O_j only swings bone directions (a head facing backwards,
    elbows bending sideways)."""
    up = Prest[sj["head"]] - Prest[sj["hips"]]
    lat = _lateral(Prest, sj)
    n_up, n_lat = np.linalg.norm(up), np.linalg.norm(lat)
    if n_up < 1e-12 or n_lat < 1e-12 or abs(np.dot(up, lat)) > 0.7 * n_up * n_lat:
        return np.eye(3)
    if up[1] >= 0.7 * n_up:  # standing: turn about the vertical only
        if np.hypot(lat[0], lat[2]) < 0.7 * n_lat:
            return np.eye(3)
        return heading_rotation(Prest, sj)
    return rot.frame_from_axes(up, lat).T  # F maps (lateral, up, forward) onto the body's axes


def _leg_length(P: np.ndarray, j: dict[str, int]) -> float:
    legs = [np.linalg.norm(P[j[f"{s}_up_leg"]] - P[j[f"{s}_leg"]]) + np.linalg.norm(P[j[f"{s}_leg"]] - P[j[f"{s}_foot"]])
            for s in SIDES]
    pelvis = P[j["hips"], 1] - 0.5 * (P[j["left_up_leg"], 1] + P[j["right_up_leg"], 1])
    return float(np.mean(legs) + max(pelvis, 0.0))


def target_fk(parents: np.ndarray, offsets: np.ndarray, L: np.ndarray, root: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """float64 FK: world rotations (F, J, 3, 3), positions (F, J, 3) (same maths as domain.forward_kinematics)."""
    F, J = L.shape[:2]
    G = np.empty_like(L)
    P = np.empty((F, J, 3))
    for j, p in enumerate(parents):
        if p < 0:
            G[:, j], P[:, j] = L[:, j], root
        else:
            G[:, j] = G[:, p] @ L[:, j]
            P[:, j] = P[:, p] + G[:, p] @ offsets[j]
    return G, P


def retarget(source: SourceMotion, skeleton: Skeleton, cfg: MotionConfig | None = None) -> Motion:
    """Retarget ``source`` onto ``skeleton`` -> domain.Motion at cfg.fps, trimmed to [start, end).

    Target joints with no source joint keep their rest orientation relative to their parent,
    except extra limbs (``right_arm_2`` ..., see rig.skeleton): they take the local rotations of
    their canonical twin (``right_arm``), after foot cleanup, so an extra arm or leg moves like it.
    """
    cfg = (cfg or MotionConfig()).validate()
    if source.meta.get("format") in ("bvh", "ad_motion") and source.meta.get("read_with") != read_settings(cfg):
        reread = source_from_bvh if source.meta["format"] == "bvh" else source_from_ad_motion
        source = reread(source.meta["source"], cfg)  # cfg's mapping/up axis/unit decide the reading
    src = prepare_source(source, cfg)
    F = src.num_frames
    names = list(skeleton.names)
    tj = {n: i for i, n in enumerate(names)}
    if "hips" not in tj or skeleton.parents[tj["hips"]] >= 0:
        raise InputError("retarget: the character's skeleton must have 'hips' as its root joint")
    needed = [n for n in ("left_up_leg", "right_up_leg", "left_leg", "right_leg", "left_foot", "right_foot",
                          "left_arm", "right_arm") if n not in tj]
    if needed:
        raise InputError(f"retarget: the character's skeleton lacks the joints {needed}")
    sj = {k: src.index(v) for k, v in src.joint_map.items()}
    Q = skeleton.rest_positions.astype(np.float64)
    plan, facing = body_plan(Q, tj, cfg.body_plan)

    W, P = src.fk()
    Prest = src.rest_positions()
    Y_rest = rest_facing(Prest, sj)
    W = W @ Y_rest.T  # the same posed motion on a rest pose that faces +Z (left towards +X)
    Prest = Prest @ Y_rest.T
    yaw = heading_rotation(P[0], sj) if cfg.heading == "first_frame" else np.eye(3)
    if plan == "quadruped":  # the source walks where the animal faces (+X or -X in the drawing)
        yaw = rot.axis_rotation("Y", facing * np.pi / 2) @ yaw
    W = yaw @ W
    P = P @ yaw.T
    sj_body = dict(sj)  # the source's own joints, for its trunk frames
    if plan == "quadruped":
        from rig2wave.motion.ad_config import front_legs_mode

        sj = _front_legs_from_legs(sj, front_legs_mode(cfg.mapping) or cfg.front_legs)

    J = len(names)
    G = np.empty((F, J, 3, 3))
    O = np.empty((J, 3, 3))
    kinds: dict[str, str] = {}
    scale_len = float(np.ptp(Q, axis=0).max())
    src_len = float(np.ptp(Prest, axis=0).max())

    def mapped(n: str) -> bool:
        return n in tj and n in sj

    for j, name in enumerate(names):
        p = int(skeleton.parents[j])
        O_parent = O[p] if p >= 0 else np.eye(3)
        G_parent = G[:, p] if p >= 0 else np.broadcast_to(np.eye(3), (F, 3, 3))
        kind = "follow"
        if plan == "quadruped" and name in TRUNK:
            # a horizontal body turns where the source turns; it never leans or is stood up like the source
            G[:, j] = _trunk_turn(name, P, sj_body, yaw) if name == "hips" else G_parent
            O[j] = np.eye(3)
            kinds[name] = "trunk" if name == "hips" else "follow"
            continue
        if name in FRAME_JOINTS and name in sj:
            ups, (lft, rgt) = FRAME_JOINTS[name]
            up = next((u for u in ups if mapped(u) and np.linalg.norm(Q[tj[u]] - Q[j]) > 1e-3 * scale_len
                       and np.linalg.norm(Prest[sj[u]] - Prest[sj[name]]) > 1e-3 * src_len), None)
            if up is not None and mapped(lft) and mapped(rgt):
                Ft = rot.frame_from_axes(Q[tj[up]] - Q[j], Q[tj[lft]] - Q[tj[rgt]])
                Fs_rest = rot.frame_from_axes(Prest[sj[up]] - Prest[sj[name]], Prest[sj[lft]] - Prest[sj[rgt]])
                Fs = rot.frame_from_axes(P[:, sj[up]] - P[:, sj[name]], P[:, sj[lft]] - P[:, sj[rgt]])
                O[j] = Fs_rest @ Ft.T
                G[:, j] = Fs @ Ft.T
                kind = "frame"
        if kind == "follow" and name in sj and name not in LANDMARK_JOINTS:
            c = BONE_CHILD.get(name)
            Delta = W[:, sj[name]]
            if (c is not None and mapped(c) and sj[c] != sj[name]
                    and np.linalg.norm(Q[tj[c]] - Q[j]) > 1e-3 * scale_len
                    and np.linalg.norm(Prest[sj[c]] - Prest[sj[name]]) > 1e-3 * src_len):
                d_t = Q[tj[c]] - Q[j]
                O[j] = rot.swing(d_t, Prest[sj[c]] - Prest[sj[name]])
                G0 = Delta @ O[j]
                C = rot.swing(G0 @ d_t, P[:, sj[c]] - P[:, sj[name]])
                G[:, j] = C @ G0
                kind = "bone"
            else:
                O[j] = O_parent
                G[:, j] = Delta @ O_parent
                kind = "leaf"
        if kind == "follow":
            O[j] = O_parent
            G[:, j] = G_parent
        kinds[name] = kind

    L = np.empty_like(G)
    for j, p in enumerate(skeleton.parents):
        L[:, j] = G[:, j] if p < 0 else np.swapaxes(G[:, p], -1, -2) @ G[:, j]

    # ------------------------------------------------------------------ root translation
    if all(k in sj_body for k in LEG_JOINTS):
        s = _leg_length(Q, tj) / _leg_length(Prest, sj_body)
    else:  # an upper-body capture: the trunk's length (hips -> head) gives the scale; the legs stand at rest
        s = float(np.linalg.norm(Q[tj["head"]] - Q[tj["hips"]])
                  / max(np.linalg.norm(Prest[sj_body["head"]] - Prest[sj_body["hips"]]), 1e-9))
    hips_src = P[:, sj["hips"]]
    root = Q[tj["hips"]] + s * (hips_src - hips_src[0])  # horizontal: displacement from frame 0
    root[:, 1] = s * hips_src[:, 1]  # vertical: grounded below
    if plan == "quadruped":  # the body keeps its own height: only the source's bob moves it
        root[:, 1] = Q[tj["hips"], 1] + s * (hips_src[:, 1] - np.percentile(hips_src[:, 1], 90))
    offsets = skeleton.offsets().astype(np.float64)
    feet = [tj["left_foot"], tj["right_foot"]] + ([tj["left_hand"], tj["right_hand"]] if plan == "quadruped" else [])
    _, Pt = target_fk(skeleton.parents, offsets, L, root)
    clearance = Pt[:, feet, 1] - Q[feet, 1]
    ground = float(np.percentile(clearance.min(axis=1), 2))
    root[:, 1] -= ground

    meta = {"source": src.meta.get("source", ""), "joint_map": dict(src.joint_map), "scale": s, "body_plan": plan,
            "heading_yaw_rad": float(np.arctan2(yaw[0, 2], yaw[0, 0])), "fps": src.fps, "kinds": kinds,
            "source_meta": {k: v for k, v in src.meta.items() if k != "rotation_orders"}}
    if cfg.foot_cleanup:
        chains = LEG_CHAINS + (ARM_AS_LEG if plan == "quadruped" else ())
        pole = np.array([facing, 0.0, 0.0]) if plan == "quadruped" else np.array([0.0, 0.0, 1.0])
        L, root, meta["contacts"], meta["root_lift_frames"] = _foot_cleanup(skeleton, tj, offsets, L, root, src.fps,
                                                                            cfg, chains, pole)
    L = _drive_extra_limbs(names, skeleton.parents, tj, sj, Q, L, kinds)
    return Motion(L.astype(np.float32), root.astype(np.float32), float(src.fps), meta)


def _drive_extra_limbs(names: list[str], parents: np.ndarray, tj: dict[str, int], sj: dict[str, int], Q: np.ndarray,
                       L: np.ndarray, kinds: dict[str, str]) -> np.ndarray:
    """Extra limbs (rig.skeleton's ``<canonical>_<k>`` joints, no source joint) move like their twins.

    L_e = R_e L_t R_e^T, with R_e the rest swing from the twin's bone direction onto the extra bone's
    (a leaf takes its parent's R): the extra limb turns as its twin does, seen from its own rest
    direction. (Copying L_t itself would turn the twin's twist into a swing of a differently
    directed bone.) Q: (J, 3) rest positions; L: (F, J, 3, 3) local rotations, updated in place."""
    R_of: dict[int, np.ndarray] = {}
    for j, name in enumerate(names):
        m = re.match(r"^(?P<twin>.+)_(?P<k>\d+)$", name)  # rig.skeleton's naming of extra limbs
        if not m or m.group("twin") not in tj or name in sj:
            continue
        t = m.group("twin")
        child = BONE_CHILD.get(t)
        ce = f"{child}_{m.group('k')}" if child else None
        if child in tj and ce in tj:
            R = rot.swing(Q[tj[child]] - Q[tj[t]], Q[tj[ce]] - Q[j])
        else:  # a hand or foot: its forearm's / shin's turn
            R = R_of.get(int(parents[j]), np.eye(3))
        R_of[j] = R
        L[:, j] = R @ L[:, tj[t]] @ R.T
        kinds[name] = "twin"
    return L


def detect_contacts(A: np.ndarray, rest_y: float, fps: float, cfg: MotionConfig) -> np.ndarray:
    """(F,) bool planted frames of one ankle trajectory A (F, 3): speed and height below the
    thresholds (with hysteresis: stay planted until 1.5x), at least cfg.contact_min_frames long."""
    F = len(A)
    vel = np.gradient(A, axis=0) * fps if F > 1 else np.zeros_like(A)
    speed = np.linalg.norm(vel, axis=-1)
    h = A[:, 1] - rest_y
    enter = (speed < cfg.contact_speed) & (h < cfg.contact_height)
    stay = (speed < cfg.contact_speed * cfg.contact_hysteresis) & (h < cfg.contact_height * cfg.contact_hysteresis)
    planted = np.zeros(F, bool)
    on = False
    for f in range(F):  # one pass of a two-state machine over frames
        on = stay[f] if on else enter[f]
        planted[f] = on
    for a, b in _segments(planted):
        if b - a < cfg.contact_min_frames:
            planted[a:b] = False
    return planted


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist()))


def _foot_cleanup(skeleton: Skeleton, tj: dict[str, int], offsets: np.ndarray, L: np.ndarray, root: np.ndarray,
                  fps: float, cfg: MotionConfig, chains=None, pole_dir=None):
    """Pin planted ankles (Kovar et al. 2002 style) and keep ankles above their rest height.

    chains: (hip, knee, ankle) joint-name suffixes of the legs (default LEG_CHAINS; a quadruped adds its
    front legs); pole_dir: (3,) the way knees bend in the rest pose (default +Z, forwards)."""
    chains = chains or LEG_CHAINS
    pole_dir = np.array([0.0, 0.0, 1.0]) if pole_dir is None else np.asarray(pole_dir, np.float64)
    F = len(L)
    L = L.copy()
    root = root.copy()
    parents = skeleton.parents
    Q = skeleton.rest_positions.astype(np.float64)
    Gw, Pt = target_fk(parents, offsets, L, root)
    contacts = {}
    for side, (c_ul, c_lg, c_ft) in ((side, c) for c in chains for side in SIDES):
        ul, lg, ft = tj[f"{side}_{c_ul}"], tj[f"{side}_{c_lg}"], tj[f"{side}_{c_ft}"]
        rest_y = Q[ft, 1]
        A = Pt[:, ft]
        planted = detect_contacts(A, rest_y, fps, cfg)
        target = A.copy()
        weight = np.zeros(F)
        segs = _segments(planted)
        nb = cfg.contact_blend_frames
        for a, b in segs:
            anchor = A[a:b].mean(axis=0)
            anchor[1] = rest_y + max(float(np.min(A[a:b, 1] - rest_y)), 0.0)  # on the ground
            lo, hi = max(a - nb, 0), min(b + nb, F)
            w = np.ones(hi - lo)
            f = np.arange(lo, hi)
            w[f < a] = (f[f < a] - (a - nb - 1)) / (nb + 1)
            w[f >= b] = ((b + nb) - f[f >= b]) / (nb + 1)
            upd = w > weight[lo:hi]
            target[lo:hi][upd] = (1 - w[upd, None]) * A[lo:hi][upd] + w[upd, None] * anchor
            weight[lo:hi] = np.maximum(weight[lo:hi], w)
        target[:, 1] = np.maximum(target[:, 1], rest_y)
        contacts[side if c_ft == "foot" else f"{side}_{c_ft}"] = [[int(a), int(b)] for a, b in segs]
        todo = np.nonzero(np.linalg.norm(target - A, axis=-1) > 1e-7)[0]
        if len(todo) == 0:
            continue
        H, K = Pt[todo, ul], Pt[todo, lg]
        pole = Gw[todo, ul] @ pole_dir  # knees bend forward
        K2, A2 = two_bone_ik(H, K, A[todo], target[todo], pole)
        G_ul, G_lg, G_ft = Gw[todo, ul], Gw[todo, lg], Gw[todo, ft]
        S1 = rot.swing(K - H, K2 - H)
        G_ul2 = S1 @ G_ul
        G_lg1 = S1 @ G_lg
        d_leg = Q[ft] - Q[lg]
        G_lg2 = rot.swing(G_lg1 @ d_leg, A2 - K2) @ G_lg1
        G_hip_parent = Gw[todo, parents[ul]]
        L[todo, ul] = np.swapaxes(G_hip_parent, -1, -2) @ G_ul2
        L[todo, lg] = np.swapaxes(G_ul2, -1, -2) @ G_lg2
        L[todo, ft] = np.swapaxes(G_lg2, -1, -2) @ G_ft  # the foot keeps its world orientation
    # last resort: lift the root where a leg could not reach above the ground
    _, Pt = target_fk(parents, offsets, L, root)
    feet = [tj[f"{side}_{c[2]}"] for c in chains for side in SIDES]
    deficit = np.maximum(Q[feet, 1] - Pt[:, feet, 1], 0.0).max(axis=1)
    lift = deficit > 1e-6
    root[:, 1] += deficit
    return L, root, contacts, int(lift.sum())

