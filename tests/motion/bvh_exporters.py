"""BVH files written the way real exporters write them, generated from the built-in walk (tests/motion).

Each exporter re-expresses the same posed motion: its own joint names (``mixamorig:``, ``Bip01 L Thigh``,
``thigh_l``, ``lShldrBend``, ...), extra joints (a ``Reference`` root above the hips, zero-length hip joints,
extra spine and neck joints, twist joints, fingers, toe ends), its own rest pose (T- or A-pose), up axis,
unit, rotation order (per joint where the exporter does that), channels (position channels on every joint)
and text layout (tabs, CRLF, scientific notation, trailing blanks). Joints inserted into a bone are rigid
with their parent, so the world positions of the original joints never change: a reader that understands
the file gets the original motion back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bvh_conventions import t_pose
from rig2wave.motion import rotations as rot
from rig2wave.motion.library import builtin_source
from rig2wave.motion.mapping import _ancestors
from rig2wave.motion.source import UP_BASIS, SourceMotion

BASE = ["Hips", "Spine", "Spine1", "Neck", "Head", "Head_End", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
        "LeftHand_End", "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightHand_End", "LeftUpLeg",
        "LeftLeg", "LeftFoot", "LeftToeBase", "LeftToeBase_End", "RightUpLeg", "RightLeg", "RightFoot",
        "RightToeBase", "RightToeBase_End"]


def _walk(frames: int, clip: str = "walk") -> SourceMotion:
    s = builtin_source(clip)
    assert s.names == BASE
    return SourceMotion(list(s.names), s.parents, s.offsets, s.rotations[:frames], s.translations[:frames], s.fps,
                        dict(s.joint_map), s.end_site, dict(s.meta))


def _with(s: SourceMotion, names, parents, offsets, R, T, end) -> SourceMotion:
    return SourceMotion(list(names), np.asarray(parents), np.asarray(offsets), R, T, s.fps, s.joint_map,
                        np.asarray(end, bool), dict(s.meta))


def insert_above(s: SourceMotion, child: str, name: str, frac: float) -> SourceMotion:
    """A joint ``name`` on the bone parent -> ``child`` at ``frac`` of its length (0: zero-length at the
    parent), rigid with the parent (identity rotation): the child's world motion is unchanged."""
    c = s.index(child)
    names, parents = list(s.names), s.parents.tolist()
    off, R, T, end = s.offsets, s.rotations, s.translations, s.end_site
    k_off = frac * off[c]
    names.insert(c, name)
    parents = [p + (p >= c) for p in parents]  # indices shift by one from c on
    parents.insert(c, parents[c])
    parents[c + 1] = c
    off = np.insert(off, c, k_off, axis=0)
    off[c + 1] = off[c + 1] - k_off
    R = np.insert(R, c, np.eye(3), axis=1)
    T = np.insert(T, c, k_off, axis=1)
    T[:, c + 1] = T[:, c + 1] - k_off
    end = np.insert(end, c, False)
    return _with(s, names, parents, off, R, T, end)


def add_root(s: SourceMotion, name: str, lift: float = 0.0) -> SourceMotion:
    """A new root ``name`` (e.g. Rokoko's/Truebones' ``Reference``) that carries the hips' ground track
    (its position channels); the hips become its child with a position relative to it."""
    names = [name] + list(s.names)
    parents = [-1] + [p + 1 for p in s.parents.tolist()]
    parents[1] = 0
    track = s.translations[:, 0].copy()
    track[:, 1] = lift
    off = np.concatenate([[[0.0, lift, 0.0]], s.offsets])
    off[1] = s.offsets[0] - off[0]
    R = np.concatenate([np.broadcast_to(np.eye(3), (s.num_frames, 1, 3, 3)), s.rotations], axis=1)
    T = np.concatenate([track[:, None], s.translations], axis=1)
    T[:, 1] = s.translations[:, 0] - track
    return _with(s, names, parents, off, R, T, np.concatenate([[False], s.end_site]))


def add_leaf(s: SourceMotion, parent: str, name: str, offset, curl_deg: float = 0.0, end: bool = False
             ) -> SourceMotion:
    """A leaf joint (a finger, a toe end) below ``parent``; non-end leaves bend by ``curl_deg`` x a slow sine
    about their local X (fingers that move, which nothing may follow)."""
    names = list(s.names) + [name]
    parents = s.parents.tolist() + [s.index(parent)]
    off = np.concatenate([s.offsets, [offset]])
    F = s.num_frames
    ang = np.radians(curl_deg) * np.sin(np.linspace(0, np.pi, F))
    R = np.concatenate([s.rotations, rot.axis_rotation("X", ang)[:, None]], axis=1)
    T = np.concatenate([s.translations, np.broadcast_to(np.asarray(offset, float), (F, 1, 3))], axis=1)
    return _with(s, names, parents, off, R, T, np.concatenate([s.end_site, [end]]))


def fingers(s: SourceMotion, hand: str, fmt: str, n: int, curl: float = 20.0) -> SourceMotion:
    """Five fingers of ``n`` joints below ``hand``, along the hand's direction; ``fmt.format(f=finger, k=1..n)``."""
    h = s.index(hand)
    P = s.rest_positions()
    d = P[h] - P[s.parents[h]]
    d = 0.03 * d / np.linalg.norm(d)
    for fi, f in enumerate(("Thumb", "Index", "Middle", "Ring", "Pinky")):
        parent = hand
        for k in range(1, n + 1):
            name = fmt.format(f=f, k=k)
            spread = np.array([0.0, 0.0, 0.008 * (fi - 2)]) if k == 1 else np.zeros(3)
            s = add_leaf(s, parent, name, d + spread, curl if k > 1 else 0.0, end=False)
            parent = name
    return s


@dataclass
class Exporter:
    """How one exporter writes a file. ``names``: BASE name -> the exporter's (None drops an End Site);
    ``orders``: rotation order per exporter joint name (default ``order``); ``all_positions``: position
    channels on every joint (3ds Max, OptiTrack, Blender without 'root translation only')."""

    names: dict[str, str | None] = field(default_factory=dict)
    order: str = "ZXY"
    orders: dict[str, str] = field(default_factory=dict)
    up: str = "y"
    facing_turn_deg: float = 0.0  # the body faces +Z turned by this about the file's up (Y before the up change)
    unit_per_m: float = 1.0
    fps: float = 30.0
    frame_time_text: str | None = None
    all_positions: bool = False
    root_position_order: str = "XYZ"
    number: str = "{:.6f}"
    newline: str = "\n"
    indent: str = "\t"
    trailing: str = ""
    frames: int = 40


def write_exporter_bvh(path: Path, s: SourceMotion, ex: Exporter) -> Path:
    """Write ``s`` (world axes, metres; names already the exporter's) as ``ex`` writes BVH files."""
    turn = rot.axis_rotation("Y", np.radians(ex.facing_turn_deg))
    M = UP_BASIS[ex.up].T @ turn  # world -> file axes
    J = len(s.names)
    R = M @ s.rotations @ M.T
    T = (s.translations @ M.T) * ex.unit_per_m
    off = (s.offsets @ M.T) * ex.unit_per_m
    children = [[c for c in range(J) if s.parents[c] == j] for j in range(J)]
    lines: list[str] = ["HIERARCHY"]
    cols: list[np.ndarray] = []
    num = ex.number.format

    def emit(j: int, depth: int) -> None:
        ind = ex.indent * depth
        o = " ".join(num(v) for v in off[j])
        if s.end_site[j]:
            lines.extend([f"{ind}End Site", f"{ind}{{", f"{ind}{ex.indent}OFFSET {o}", f"{ind}}}"])
            return
        order = ex.orders.get(s.names[j], ex.order)
        rch = [f"{a}rotation" for a in order]
        pos = s.parents[j] < 0 or ex.all_positions or float(np.ptp(T[:, j], axis=0).max()) > 1e-9
        pch = [f"{a}position" for a in ex.root_position_order] if pos else []
        lines.append(f"{ind}{'ROOT' if s.parents[j] < 0 else 'JOINT'} {s.names[j]}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}{ex.indent}OFFSET {o}")
        lines.append(f"{ind}{ex.indent}CHANNELS {len(pch) + 3} {' '.join(pch + rch)}")
        if pos:
            cols.append(T[:, j][:, ["XYZ".index(a) for a in ex.root_position_order]])
        cols.append(np.degrees(rot.matrix_to_euler(R[:, j], order)))
        for c in children[j]:
            emit(c, depth + 1)
        lines.append(f"{ind}}}")

    emit(0, 0)
    table = np.concatenate(cols, axis=1)
    ft = ex.frame_time_text or f"{1.0 / ex.fps:.6f}"
    lines += ["MOTION", f"Frames: {len(table)}", f"Frame Time: {ft}"]
    lines += [" ".join(num(v) for v in row) for row in table]
    text = ex.newline.join(l + ex.trailing for l in lines) + ex.newline
    path.write_bytes(text.encode())
    return path


def _renamed(s: SourceMotion, names: dict[str, str | None]) -> SourceMotion:
    drop = [s.index(b) for b, n in names.items() if n is None]
    for j in sorted(drop, reverse=True):
        assert s.end_site[j]
        keep = [k for k in range(len(s.names)) if k != j]
        par = [int(s.parents[k]) - (s.parents[k] > j) for k in keep]
        s = _with(s, [s.names[k] for k in keep], par, s.offsets[keep], s.rotations[:, keep], s.translations[:, keep],
                  s.end_site[keep])
    return _with(s, [names.get(n, n) or n for n in s.names], s.parents, s.offsets, s.rotations, s.translations,
                 s.end_site)


def _side_names(fmt: dict[str, str]) -> dict[str, str]:
    """BASE limb names from a template per part, e.g. {'Arm': 'Bip01 {S} UpperArm'} with S = L / R."""
    out = {}
    for part, t in fmt.items():
        for side, (long, short, low) in (("Left", ("Left", "L", "l")), ("Right", ("Right", "R", "r"))):
            out[f"{side}{part}"] = t.format(S=short, Side=long, s=low)
    return out


def build(kind: str, frames: int = 40, clip: str = "walk") -> tuple[SourceMotion, Exporter]:
    """The walk (or another built-in ``clip``) as exporter ``kind`` structures it (world axes, metres) and
    how that exporter writes it."""
    s = _walk(frames, clip)
    if kind == "mixamo":  # mixamorig: names, T-pose, cm, Spine2, fingers, HeadTop_End, Toe_End
        s = t_pose(s)
        s = insert_above(s, "Neck", "Spine2", 0.5)
        for side in ("Left", "Right"):
            s = fingers(s, f"{side}Hand", f"{side}Hand{{f}}{{k}}", 3)
        # HeadTop_End is a joint with a zero-length End Site below it
        s = add_leaf(_with(s, s.names, s.parents, s.offsets, s.rotations, s.translations,
                           [e and n != "Head_End" for n, e in zip(s.names, s.end_site)]),
                     "Head_End", "HeadTop_End_End", np.zeros(3), end=True)
        names = {n: f"mixamorig:{n}" for n in s.names}
        names.update({"Head_End": "mixamorig:HeadTop_End", "LeftToeBase_End": "mixamorig:LeftToe_End",
                      "RightToeBase_End": "mixamorig:RightToe_End", "LeftHand_End": None, "RightHand_End": None})
        return _renamed(s, names), Exporter(order="ZXY", unit_per_m=100.0, fps=30.0, frames=frames)
    if kind == "cmu_cgspeed":  # CMU as converted by cgspeed / Motionbuilder: 120 fps, LHipJoint, LowerBack
        for side in ("Left", "Right"):
            s = insert_above(s, f"{side}UpLeg", f"{side[0]}HipJoint", 0.0)
            s = insert_above(s, f"{side}Hand_End", f"{side}FingerBase", 0.5)
        s = insert_above(s, "Spine", "LowerBack", 0.0)
        s = insert_above(s, "Head", "Neck1", 0.5)
        s = t_pose(s)
        return _renamed(s, {}), Exporter(order="ZYX", unit_per_m=100.0 / 5.6444, fps=120.0,
                                         frame_time_text="0.00833333", frames=frames)
    if kind == "motionbuilder":  # Character1_ prefixed, cm, 120 fps, rest hips at the origin (offset 0)
        s = t_pose(s)
        names = {n: f"Character1_{n}" for n in s.names}
        return _renamed(s, names), Exporter(order="ZXY", unit_per_m=100.0, fps=120.0, frames=frames)
    if kind == "max_biped":  # 3ds Max Biped: Bip01 root, zero-length Pelvis, Z-up, inches, positions everywhere
        s = insert_above(s, "Spine", "Bip01 Pelvis", 0.0)
        # Biped's legs hang from the pelvis: move them below it (rigid: the pelvis has no rotation of its own)
        pel = s.index("Bip01 Pelvis")
        par = s.parents.copy()
        for side in ("Left", "Right"):
            par[s.index(f"{side}UpLeg")] = pel
        s = _with(s, s.names, par, s.offsets, s.rotations, s.translations, s.end_site)
        s = insert_above(s, "Neck", "Spine2", 0.5)
        s = fingers(s, "LeftHand", "Bip01 L Finger{k}{f}", 2)
        names = {"Hips": "Bip01", "Spine": "Bip01 Spine", "Spine1": "Bip01 Spine1", "Spine2": "Bip01 Spine2",
                 "Neck": "Bip01 Neck", "Head": "Bip01 Head", "Head_End": "Bip01 HeadNub"}
        names.update(_side_names({"Shoulder": "Bip01 {S} Clavicle", "Arm": "Bip01 {S} UpperArm",
                                  "ForeArm": "Bip01 {S} Forearm", "Hand": "Bip01 {S} Hand",
                                  "Hand_End": "Bip01 {S} HandNub", "UpLeg": "Bip01 {S} Thigh",
                                  "Leg": "Bip01 {S} Calf", "Foot": "Bip01 {S} Foot", "ToeBase": "Bip01 {S} Toe0",
                                  "ToeBase_End": "Bip01 {S} Toe0Nub"}))
        return _renamed(s, names), Exporter(order="YXZ", up="z", unit_per_m=1 / 0.0254, all_positions=True,
                                            fps=30.0, frames=frames)
    if kind == "unreal":  # UE mannequin names with _l/_r suffixes, XYZ order, cm, 24 fps (Blender-exported)
        s = t_pose(s)
        s = insert_above(s, "Neck", "spine_03", 0.5)
        names = {"Hips": "pelvis", "Spine": "spine_01", "Spine1": "spine_02", "Neck": "neck_01", "Head": "head"}
        names.update(_side_names({"Shoulder": "clavicle_{s}", "Arm": "upperarm_{s}", "ForeArm": "lowerarm_{s}",
                                  "Hand": "hand_{s}", "UpLeg": "thigh_{s}", "Leg": "calf_{s}", "Foot": "foot_{s}",
                                  "ToeBase": "ball_{s}"}))
        return _renamed(s, names), Exporter(order="XYZ", unit_per_m=100.0, frame_time_text="0.0416667",
                                            fps=24.0, frames=frames)
    if kind == "blender_zup":  # Blender names (.L/.R), Z-up (-Y forward), XYZ and YXZ orders, 25 fps, all positions
        names = {"Hips": "hips", "Spine": "spine", "Spine1": "chest", "Neck": "neck", "Head": "head"}
        names.update(_side_names({"Shoulder": "shoulder.{S}", "Arm": "upper_arm.{S}", "ForeArm": "forearm.{S}",
                                  "Hand": "hand.{S}", "UpLeg": "thigh.{S}", "Leg": "shin.{S}", "Foot": "foot.{S}",
                                  "ToeBase": "toe.{S}"}))
        orders = {n: "YXZ" for n in names.values() if n.endswith(".L")}
        return _renamed(s, names), Exporter(order="XYZ", orders=orders, up="z", fps=25.0, frame_time_text="0.04",
                                            all_positions=True, frames=frames)
    if kind == "rokoko_reference":  # Reference root at the ground, Hips below it, extra spine, fingers, toe ends
        s = add_root(s, "Reference")
        s = insert_above(s, "Neck", "Spine2", 0.35)
        s = insert_above(s, "Neck", "Spine3", 0.5)
        s = insert_above(s, "Head", "Neck1", 0.5)
        for side in ("Left", "Right"):
            s = fingers(s, f"{side}Hand", f"{side}{{f}}Finger{{k}}", 3)
        names = _side_names({"UpLeg": "{Side}Thigh", "Leg": "{Side}Shin", "ToeBase": "{Side}Toe"})
        return _renamed(s, names), Exporter(order="ZXY", unit_per_m=100.0, facing_turn_deg=180.0, frames=frames)
    if kind == "truebones_root":  # lower-case 'root' above the hips, 6 channels on the hips too, -Z facing
        s = add_root(s, "root")
        s = insert_above(s, "Neck", "Spine2", 0.5)
        return _renamed(s, {}), Exporter(order="ZYX", unit_per_m=100.0, all_positions=False, facing_turn_deg=90.0,
                                         frames=frames)
    if kind == "xsens":  # MVN names (Chest..Chest4, Collar/Shoulder/Elbow/Wrist, Hip/Knee/Ankle/Toe), cm
        s = insert_above(s, "Neck", "Chest3", 0.35)
        s = insert_above(s, "Neck", "Chest4", 0.5)
        names = {"Spine": "Chest", "Spine1": "Chest2"}
        names.update(_side_names({"Shoulder": "{Side}Collar", "Arm": "{Side}Shoulder", "ForeArm": "{Side}Elbow",
                                  "Hand": "{Side}Wrist", "UpLeg": "{Side}Hip", "Leg": "{Side}Knee",
                                  "Foot": "{Side}Ankle", "ToeBase": "{Side}Toe"}))
        return _renamed(s, names), Exporter(order="ZXY", unit_per_m=100.0, fps=60.0, frames=frames)
    if kind == "daz":  # Genesis names with Bend/Twist joints, per-joint rotation orders, cm
        for side in ("Left", "Right"):
            s = insert_above(s, f"{side}ForeArm", f"{side}ShldrTwist", 0.5)
            s = insert_above(s, f"{side}Hand", f"{side}ForearmTwist", 0.5)
            s = insert_above(s, f"{side}Leg", f"{side}ThighTwist", 0.5)
            s = insert_above(s, f"{side}UpLeg", f"{side}Pelvis", 0.0)
        s = insert_above(s, "Spine1", "abdomenUpper", 0.5)
        s = insert_above(s, "Neck", "chestUpper", 0.5)
        s = insert_above(s, "Head", "neckUpper", 0.5)
        names = {"Hips": "hip", "Spine": "abdomenLower", "Spine1": "chestLower", "Neck": "neckLower", "Head": "head"}
        names.update(_side_names({"Shoulder": "{s}Collar", "Arm": "{s}ShldrBend", "ShldrTwist": "{s}ShldrTwist",
                                  "ForeArm": "{s}ForearmBend", "ForearmTwist": "{s}ForearmTwist", "Hand": "{s}Hand",
                                  "UpLeg": "{s}ThighBend", "ThighTwist": "{s}ThighTwist", "Leg": "{s}Shin",
                                  "Foot": "{s}Foot", "ToeBase": "{s}Toe", "Pelvis": "{s}Pelvis"}))
        arm = {n: "XYZ" for n in names.values() if any(k in n for k in ("Shldr", "Forearm", "Hand", "Collar"))}
        return _renamed(s, names), Exporter(order="ZYX", orders=arm, unit_per_m=100.0, fps=30.0, frames=frames)
    if kind == "optitrack":  # Motive: Skeleton_ prefix, 6 channels everywhere, mm, Ab/Chest/UArm/FArm
        names = {"Hips": "Skeleton_Hip", "Spine": "Skeleton_Ab", "Spine1": "Skeleton_Chest", "Neck": "Skeleton_Neck",
                 "Head": "Skeleton_Head"}
        names.update(_side_names({"Shoulder": "Skeleton_{S}Shoulder", "Arm": "Skeleton_{S}UArm",
                                  "ForeArm": "Skeleton_{S}FArm", "Hand": "Skeleton_{S}Hand",
                                  "UpLeg": "Skeleton_{S}Thigh", "Leg": "Skeleton_{S}Shin", "Foot": "Skeleton_{S}Foot",
                                  "ToeBase": "Skeleton_{S}Toe"}))
        return _renamed(s, names), Exporter(order="YXZ", unit_per_m=1000.0, fps=120.0, all_positions=True,
                                            frames=frames)
    if kind == "armature_zup":  # a Z-up body below an 'Armature' root that stands it up in every frame (FBX->BVH)
        M = UP_BASIS["z"].T  # world -> the body's own axes
        s = _with(s, s.names, s.parents, s.offsets @ M.T, M @ s.rotations @ M.T, s.translations @ M.T, s.end_site)
        hips = s.translations[:, 0].copy()
        s = add_root(s, "Armature")
        s.rotations[:, 0] = M.T  # world = M^T (body axes): the rest pose lies along the file's Z
        s.translations[:, 0] = 0.0
        s.translations[:, 1] = hips
        return _renamed(s, {}), Exporter(order="XYZ", unit_per_m=100.0, frames=frames)
    if kind == "kinect_v2":  # Kinect v2 names: SpineBase root, side after the part (ShoulderLeft = the arm joint)
        names = {"Hips": "SpineBase", "Spine": "SpineMid", "Spine1": "SpineShoulder", "Neck": "Neck", "Head": "Head"}
        names.update(_side_names({"Shoulder": "Collar{Side}", "Arm": "Shoulder{Side}", "ForeArm": "Elbow{Side}",
                                  "Hand": "Wrist{Side}", "UpLeg": "Hip{Side}", "Leg": "Knee{Side}", "Foot": "Ankle{Side}",
                                  "ToeBase": "Foot{Side}"}))
        return _renamed(s, names), Exporter(order="ZXY", unit_per_m=1.0, fps=30.0, frames=frames)
    if kind == "ipi":  # iPi Soft: Hip, LowerSpine, Chest; LClavicle, LShoulder (the arm), LForearm, LThigh, LShin
        names = {"Hips": "Hip", "Spine": "LowerSpine", "Spine1": "Chest", "Neck": "Neck", "Head": "Head"}
        names.update(_side_names({"Shoulder": "{S}Clavicle", "Arm": "{S}Shoulder", "ForeArm": "{S}Forearm",
                                  "Hand": "{S}Hand", "UpLeg": "{S}Thigh", "Leg": "{S}Shin", "Foot": "{S}Foot",
                                  "ToeBase": "{S}Toe"}))
        return _renamed(s, names), Exporter(order="ZXY", unit_per_m=100.0, fps=30.0, frames=frames)
    if kind == "mmd":  # MikuMikuDance bones (a VMD converted to BVH): センター above 上半身 and 下半身, Japanese names
        s = insert_above(s, "Spine", "下半身", 0.0)  # the lower body: the legs hang from it
        low = s.index("下半身")
        par = s.parents.copy()
        for side in ("Left", "Right"):
            par[s.index(f"{side}UpLeg")] = low
        s = _with(s, s.names, par, s.offsets, s.rotations, s.translations, s.end_site)
        names = {"Hips": "センター", "Spine": "上半身", "Spine1": "上半身2", "Neck": "首", "Head": "頭"}
        for side, k in (("Left", "左"), ("Right", "右")):
            names.update({f"{side}Shoulder": f"{k}肩", f"{side}Arm": f"{k}腕", f"{side}ForeArm": f"{k}ひじ",
                          f"{side}Hand": f"{k}手首", f"{side}UpLeg": f"{k}足", f"{side}Leg": f"{k}ひざ",
                          f"{side}Foot": f"{k}足首", f"{side}ToeBase": f"{k}つま先"})
        return _renamed(s, names), Exporter(order="YXZ", unit_per_m=12.5, fps=30.0, frames=frames)
    if kind == "unity_mirrored":  # a left-handed (Unity) export that did not flip an axis: the body is mirrored
        X = np.diag([-1.0, 1.0, 1.0])  # left limbs at -X while the body faces +Z
        s = _with(s, s.names, s.parents, s.offsets @ X, X @ s.rotations @ X, s.translations @ X, s.end_site)
        return _renamed(s, {}), Exporter(order="ZXY", unit_per_m=100.0, frames=frames)
    if kind == "upper_body":  # a seated / webcam capture: no legs below the hips
        for leg in ("RightUpLeg", "LeftUpLeg"):
            sub = [j for j in range(len(s.names)) if s.index(leg) in _ancestors(s.parents, j)]
            keep = [k for k in range(len(s.names)) if k not in sub]
            par = [int(s.parents[k]) - sum(1 for d in sub if d < s.parents[k]) if s.parents[k] >= 0 else -1
                   for k in keep]
            s = _with(s, [s.names[k] for k in keep], par, s.offsets[keep], s.rotations[:, keep],
                      s.translations[:, keep], s.end_site[keep])
        return _renamed(s, {}), Exporter(order="ZXY", unit_per_m=100.0, frames=frames)
    if kind == "text_oddities":  # tabs, CRLF, scientific notation, trailing blanks, odd frame time
        return _renamed(s, {}), Exporter(number="{:.9e}", newline="\r\n", indent="\t", trailing=" \t",
                                         frame_time_text="3.3333333e-02", frames=frames)
    if kind == "one_frame":
        return _renamed(_walk(1, clip), {}), Exporter(frames=1)
    raise KeyError(kind)


KINDS = ("mixamo", "cmu_cgspeed", "motionbuilder", "max_biped", "unreal", "blender_zup", "rokoko_reference",
         "truebones_root", "xsens", "daz", "optitrack", "armature_zup", "kinect_v2", "ipi", "mmd", "unity_mirrored", "text_oddities", "one_frame")


def write(kind: str, path: Path, frames: int = 40, clip: str = "walk") -> tuple[Path, SourceMotion]:
    """Write exporter ``kind``'s file; returns (path, the original walk it re-expresses)."""
    s, ex = build(kind, frames, clip)
    s = s.resampled(ex.fps)  # sampled at the exporter's rate: every (fps / 30)th frame is the walk's own
    return write_exporter_bvh(path, s, ex), _walk(1 if kind == "one_frame" else frames, clip)
