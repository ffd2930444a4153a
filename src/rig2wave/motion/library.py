"""Built-in motions authored by the project: procedural keyframes and sinusoids on a canonical
source skeleton (Mixamo-style names, +Y up, metres, facing +Z, rest pose with arms lowered
20 deg from vertical). Generated in code, deterministic; ``export_builtin(dir)`` writes them
as BVH files for other tools.

Angles are local rotations (radians) about world-aligned axes, composed yaw-pitch-roll
(``R = R_Y(yaw) R_X(pitch) R_Z(roll)``). Signs: +pitch swings a hanging limb backwards
(hip extension, knee flexion) and tips the trunk forwards; +roll moves a hanging limb
towards +X (the character's left).

Legs stay on the ground by construction: the root height is set each frame so the lower
ankle sits at its rest height (plus a ballistic arc in flight phases), and walk/run move
the root by the planted foot's backward motion, so the planted foot does not slide.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from rig2wave.motion import rotations as rot
from rig2wave.motion.source import SourceMotion

FPS = 30.0
_ARM_DOWN = np.array([np.sin(np.radians(20)), -np.cos(np.radians(20)), 0.0])

#: (name, parent, rest position in metres); "_End" joints are BVH End Sites.
SKELETON: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("Hips", None, (0.0, 0.95, 0.0)),
    ("Spine", "Hips", (0.0, 1.06, -0.01)),
    ("Spine1", "Spine", (0.0, 1.27, 0.0)),
    ("Neck", "Spine1", (0.0, 1.45, 0.0)),
    ("Head", "Neck", (0.0, 1.55, 0.01)),
    ("Head_End", "Head", (0.0, 1.72, 0.0)),
    *[(f"{S}{n}", p if p is None else (p if p == "Spine1" else f"{S}{p}"), pos)
      for S, sx in (("Left", 1.0), ("Right", -1.0))
      for n, p, pos in (
          ("Shoulder", "Spine1", (sx * 0.04, 1.42, 0.0)),
          ("Arm", "Shoulder", (sx * 0.17, 1.42, 0.0)),
          ("ForeArm", "Arm", tuple(np.array([sx * 0.17, 1.42, 0.0]) + 0.28 * _ARM_DOWN * [sx, 1, 1])),
          ("Hand", "ForeArm", tuple(np.array([sx * 0.17, 1.42, 0.0]) + 0.53 * _ARM_DOWN * [sx, 1, 1])),
          ("Hand_End", "Hand", tuple(np.array([sx * 0.17, 1.42, 0.0]) + 0.61 * _ARM_DOWN * [sx, 1, 1])),
      )],
    *[(f"{S}{n}", "Hips" if p == "Hips" else f"{S}{p}", pos)
      for S, sx in (("Left", 1.0), ("Right", -1.0))
      for n, p, pos in (
          ("UpLeg", "Hips", (sx * 0.09, 0.90, 0.0)),
          ("Leg", "UpLeg", (sx * 0.09, 0.49, 0.01)),
          ("Foot", "Leg", (sx * 0.09, 0.08, 0.0)),
          ("ToeBase", "Foot", (sx * 0.09, 0.02, 0.12)),
          ("ToeBase_End", "ToeBase", (sx * 0.09, 0.02, 0.19)),
      )],
)
NAMES = [n for n, _, _ in SKELETON]
PARENTS = np.array([-1 if p is None else NAMES.index(p) for _, p, _ in SKELETON], np.int32)
REST = np.array([pos for _, _, pos in SKELETON], np.float64)
END_SITE = np.array([n.endswith("_End") for n in NAMES])


class _Clip:
    """Per-joint yaw/pitch/roll curves (F,) and a root trajectory over F frames."""

    def __init__(self, seconds: float) -> None:
        self.F = int(round(seconds * FPS))
        self.t = np.arange(self.F) / FPS
        self.ang = {n: np.zeros((self.F, 3)) for n in NAMES}  # yaw, pitch, roll
        self.root = np.broadcast_to(REST[0], (self.F, 3)).copy()
        self.mats: dict[str, np.ndarray] = {}  # joint -> (F, 3, 3) local rotations replacing its angles

    def yaw(self, n: str, a) -> None:
        self.ang[n][:, 0] += a

    def pitch(self, n: str, a) -> None:
        self.ang[n][:, 1] += a

    def roll(self, n: str, a) -> None:
        self.ang[n][:, 2] += a

    def rotations(self) -> np.ndarray:
        R = np.broadcast_to(np.eye(3), (self.F, len(NAMES), 3, 3)).copy()
        for j, n in enumerate(NAMES):
            R[:, j] = self.mats[n] if n in self.mats else rot.euler_to_matrix(self.ang[n], "YXZ")
        return R

    def source(self, name: str, description: str, ground: np.ndarray | None = None,
               lift: np.ndarray | None = None) -> SourceMotion:
        """Ground the clip (lower ankle at rest height where ``ground`` is True), add ``lift``."""
        from rig2wave.motion.mapping import map_joints

        R = self.rotations()
        T = np.broadcast_to(REST - np.where(PARENTS[:, None] >= 0, REST[PARENTS], 0.0), (self.F, len(NAMES), 3)).copy()
        T[:, 0] = self.root
        offsets = T[0].copy()
        offsets[0] = REST[0]
        jmap, _ = map_joints(NAMES, PARENTS, REST, f"built-in motion '{name}'")
        src = SourceMotion(list(NAMES), PARENTS, offsets, R, T, FPS, jmap, END_SITE.copy(),
                           {"source": name, "format": "builtin", "description": description})
        feet = [NAMES.index("LeftFoot"), NAMES.index("RightFoot")]
        _, P = src.fk()
        clearance = (P[:, feet, 1] - REST[feet, 1]).min(axis=1)
        g = np.ones(self.F, bool) if ground is None else ground
        T[:, 0, 1] -= np.where(g, clearance, 0.0)
        if lift is not None:
            T[:, 0, 1] += lift
        src.translations = T
        return src

def _smooth(x: np.ndarray) -> np.ndarray:
    """Smoothstep of x clipped to [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _window(t: np.ndarray, t0: float, t1: float, ramp: float) -> np.ndarray:
    """0 -> 1 over [t0, t0 + ramp], 1 -> 0 over [t1 - ramp, t1]."""
    return _smooth((t - t0) / ramp) * _smooth((t1 - t) / ramp)


def _arms_relaxed(c: _Clip, amount: float = 1.0) -> None:
    for S in ("Left", "Right"):
        c.pitch(f"{S}ForeArm", -0.15 * amount)


def idle() -> SourceMotion:
    c = _Clip(4.0)
    t = c.t
    breath = np.sin(2 * np.pi * t / 2.0)  # two breaths in the loop
    sway = np.sin(2 * np.pi * t / 4.0)  # one weight shift
    c.pitch("Spine", -0.015 * breath)
    c.pitch("Spine1", -0.025 * breath)
    for S, sx in (("Left", 1), ("Right", -1)):
        c.roll(f"{S}Shoulder", sx * 0.03 * breath)
        c.roll(f"{S}Arm", -sx * 0.03 * breath)
        c.pitch(f"{S}Arm", 0.03 * sway * sx)
    c.pitch("Head", 0.02 * breath + 0.03 * np.sin(2 * np.pi * t / 4.0 + 1.0))
    c.roll("Head", 0.03 * sway)
    c.root[:, 0] += 0.015 * sway
    c.roll("Hips", -0.03 * sway)
    c.roll("Spine", 0.03 * sway)
    for S in ("Left", "Right"):
        c.roll(f"{S}UpLeg", 0.03 * sway)
    _arms_relaxed(c)
    return c.source("idle", DESCRIPTIONS["idle"])


def _gait(c: _Clip, period: float, speed: float, duty: float, lift: float, extension: float,
          arm: float, elbow: float, lean: float, twist: float, flight: float = 0.0) -> None:
    """Walk/run: feet follow explicit world trajectories (planted for ``duty`` of the cycle,
    then an arc of height ``lift``), the pelvis moves at ``speed`` (+Z) at the height where
    the planted leg is at ``extension`` of its length, and two-bone IK poses the legs.
    Arms and trunk swing sinusoidally against the legs."""
    from rig2wave.motion.ik import two_bone_ik

    t = c.t
    phi = 2 * np.pi * t / period
    S = speed * period  # stride length
    c.yaw("Hips", -twist * np.sin(phi))
    c.yaw("Spine1", 1.6 * twist * np.sin(phi))
    c.pitch("Spine", lean)
    c.pitch("Head", -0.6 * lean)
    for side, off in (("Left", 0.0), ("Right", 0.5)):
        p = phi / (2 * np.pi) + off
        c.pitch(f"{side}Arm", arm * np.sin(2 * np.pi * p))
        c.pitch(f"{side}ForeArm", -elbow - 0.3 * elbow * np.maximum(0.0, -np.sin(2 * np.pi * p)))
        c.roll(f"{side}Arm", (-1 if side == "Left" else 1) * -0.05)
    R_hips = rot.euler_to_matrix(c.ang["Hips"], "YXZ")
    feet, planted = {}, {}
    for side, off in (("Left", 0.25), ("Right", 0.75)):
        q = t / period + off
        n, ph = np.floor(q), q - np.floor(q)
        z_n = speed * (n - off + duty / 2) * period  # planted position of cycle n
        u = np.clip((ph - duty) / (1 - duty), 0.0, 1.0)
        j = NAMES.index(f"{side}Foot")
        A = np.broadcast_to(REST[j], (c.F, 3)).copy()
        A[:, 2] = z_n + S * _smooth(u)
        A[:, 1] += lift * np.sin(np.pi * u)
        feet[side], planted[side] = A, ph < duty
    legs = {s: (NAMES.index(f"{s}UpLeg"), NAMES.index(f"{s}Leg"), NAMES.index(f"{s}Foot")) for s in ("Left", "Right")}
    a = np.linalg.norm(REST[legs["Left"][1]] - REST[legs["Left"][0]])
    b = np.linalg.norm(REST[legs["Left"][2]] - REST[legs["Left"][1]])
    hip_off = {s: REST[legs[s][0]] - REST[0] for s in legs}
    # pelvis height: the planted leg at `extension` of its length; flight gaps interpolated + arc
    y = np.full(c.F, np.nan)
    root_z = speed * t
    for s in legs:
        dz = feet[s][:, 2] - (root_z + hip_off[s][2])
        h = np.sqrt(np.maximum((extension * (a + b)) ** 2 - dz ** 2, 0.0)) + feet[s][:, 1] - hip_off[s][1]
        y = np.where(planted[s], np.fmin(y, h), y)
    gap = np.isnan(y)
    idx = np.arange(c.F)
    y[gap] = np.interp(idx[gap], idx[~gap], y[~gap])
    if flight > 0:
        for lo, hi in _runs(gap):
            k = np.arange(lo, hi)
            w = (k - lo + 1) / (hi - lo + 1)
            y[k] += 4 * flight * w * (1 - w)
    # soften the drop at heel strike: a 5-frame minimum filter, then a 5-frame moving average
    pad = np.pad(y, 2, mode="edge")
    y = np.min(np.lib.stride_tricks.sliding_window_view(pad, 5), axis=-1)
    y = np.convolve(np.pad(y, 2, mode="edge"), np.ones(5) / 5, mode="valid")
    c.root[:, 1] = y
    c.root[:, 2] = root_z
    for s, (ul, lg, ft) in legs.items():
        H = c.root + np.einsum("fab,b->fa", R_hips, hip_off[s])
        fwd = R_hips @ np.array([0.0, 0.0, 1.0])
        # a swing foot out of reach behind the hips rises (the heel kicks up) instead of locking the knee
        T = feet[s].copy()
        dxz = np.linalg.norm((T - H)[:, [0, 2]], axis=-1)
        reach = 0.96 * (a + b)
        y_max = H[:, 1] - np.sqrt(np.maximum(reach ** 2 - dxz ** 2, 0.0))
        T[:, 1] = np.where(planted[s], T[:, 1], np.maximum(T[:, 1], y_max))
        K0 = H + np.einsum("fab,b->fa", R_hips, REST[lg] - REST[ul])
        A0 = H + np.einsum("fab,b->fa", R_hips, REST[ft] - REST[ul])
        K, A = two_bone_ik(H, K0, A0, T, fwd, pole_weight=10.0)  # knees bend forwards
        G_ul = rot.swing(np.einsum("fab,b->fa", R_hips, REST[lg] - REST[ul]), K - H) @ R_hips
        G_lg = rot.swing(np.einsum("fab,b->fa", G_ul, REST[ft] - REST[lg]), A - K) @ G_ul
        u = np.clip(((t / period + (0.25 if s == "Left" else 0.75)) % 1 - duty) / (1 - duty), 0, 1)
        toe = 0.5 * np.sin(np.pi * np.clip(u * 2, 0, 1)) - 0.25 * np.sin(np.pi * np.clip(u * 2 - 1, 0, 1))
        G_ft = R_hips @ rot.axis_rotation("X", toe)
        c.mats[f"{s}UpLeg"] = np.swapaxes(R_hips, -1, -2) @ G_ul
        c.mats[f"{s}Leg"] = np.swapaxes(G_ul, -1, -2) @ G_lg
        c.mats[f"{s}Foot"] = np.swapaxes(G_lg, -1, -2) @ G_ft


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist()))


def walk() -> SourceMotion:
    c = _Clip(4.2)  # 4 cycles of 1.05 s
    _gait(c, 1.05, speed=1.1, duty=0.62, lift=0.07, extension=0.985, arm=0.32, elbow=0.2, lean=0.04, twist=0.07)
    return c.source("walk", DESCRIPTIONS["walk"], ground=np.zeros(c.F, bool))


def run() -> SourceMotion:
    c = _Clip(2.8)  # 4 cycles of 0.7 s
    _gait(c, 0.7, speed=3.0, duty=0.4, lift=0.16, extension=0.92, arm=0.6, elbow=1.3, lean=0.14, twist=0.1,
          flight=0.05)
    return c.source("run", DESCRIPTIONS["run"], ground=np.zeros(c.F, bool))


def wave() -> SourceMotion:
    c = _Clip(4.0)
    t = c.t
    up = _window(t, 0.2, 3.8, 0.6)
    c.roll("RightArm", -2.0 * up)
    c.pitch("RightArm", 0.35 * up)  # the raised arm slightly in front of the body
    c.roll("RightShoulder", -0.12 * up)
    wav = np.sin(2 * np.pi * 1.6 * (t - 0.8)) * _window(t, 0.7, 3.3, 0.3)
    c.roll("RightForeArm", (-0.9 + 0.45 * wav) * up)
    c.roll("RightHand", 0.2 * wav * up)
    c.roll("Spine1", 0.05 * up)
    c.roll("Head", 0.08 * up + 0.02 * wav)
    c.yaw("Head", -0.1 * up)
    c.roll("Hips", -0.02 * up)
    c.root[:, 0] += 0.012 * up
    _arms_relaxed(c)
    return c.source("wave", DESCRIPTIONS["wave"])


def jump() -> SourceMotion:
    c = _Clip(3.0)
    t = c.t
    t_off, t_land, H = 1.0, 1.5, 0.28
    crouch = _smooth((t - 0.2) / 0.6) * (t < 0.8) + _smooth((t_off - t) / 0.2) * ((t >= 0.8) & (t < t_off))
    land = _smooth((t - t_land) / 0.12) * _smooth((2.6 - t) / 0.8) * 0.75 * (t >= t_land)
    tuck = np.sin(np.pi * np.clip((t - t_off) / (t_land - t_off), 0, 1)) * ((t > t_off) & (t < t_land))
    bend = crouch + land
    for S, sx in (("Left", 1), ("Right", -1)):
        c.pitch(f"{S}UpLeg", -0.95 * bend - 0.5 * tuck)
        c.pitch(f"{S}Leg", 1.75 * bend + 0.9 * tuck)
        c.pitch(f"{S}Foot", -0.8 * bend - 0.4 * tuck + 0.35 * (t > t_off - 0.05) * (t < t_land))
        # arms: back in the crouch, up through take-off and flight
        c.pitch(f"{S}Arm", 0.7 * crouch - 2.4 * tuck - 0.4 * land)
        c.roll(f"{S}Arm", sx * 0.3 * tuck)
        c.pitch(f"{S}ForeArm", -0.3 * bend - 0.2)
    c.pitch("Spine", 0.35 * bend)
    c.pitch("Spine1", 0.15 * bend)
    c.pitch("Head", -0.25 * bend)
    u = np.clip((t - t_off) / (t_land - t_off), 0, 1)
    flight = (t > t_off) & (t < t_land)
    return c.source("jump", DESCRIPTIONS["jump"], ground=~flight, lift=4 * H * u * (1 - u) * flight)


def spin() -> SourceMotion:
    c = _Clip(3.0)
    t = c.t
    u = _smooth((t - 0.3) / 2.4)
    c.yaw("Hips", 2 * np.pi * u)
    active = np.sin(np.pi * np.clip((t - 0.3) / 2.4, 0, 1))
    steps = np.sin(2 * np.pi * 4 * np.clip((t - 0.3) / 2.4, 0, 1))  # four small steps per turn
    for S, sx, sg in (("Left", 1, 1.0), ("Right", -1, -1.0)):
        lift = np.maximum(0.0, sg * steps) * active
        c.pitch(f"{S}UpLeg", -0.35 * lift)
        c.pitch(f"{S}Leg", 0.7 * lift)
        c.pitch(f"{S}Foot", -0.3 * lift)
        c.roll(f"{S}Arm", sx * 0.9 * active)
        c.pitch(f"{S}ForeArm", -0.4 * active)
    c.roll("Head", 0.05 * active)
    c.yaw("Head", 0.2 * active)
    _arms_relaxed(c)
    return c.source("spin", DESCRIPTIONS["spin"])


def dance() -> SourceMotion:
    c = _Clip(4.0)  # 120 bpm: 8 beats, a 2-bar loop
    t = c.t
    beat = 2 * np.pi * t / 0.5
    side = np.sin(2 * np.pi * t / 1.0)  # side step every two beats
    bounce = 0.5 * (1 - np.cos(beat))
    c.root[:, 0] += 0.07 * side
    c.roll("Hips", -0.12 * side)
    c.roll("Spine", 0.1 * side)
    c.roll("Spine1", 0.08 * side)
    c.yaw("Spine1", 0.15 * np.sin(2 * np.pi * t / 2.0))
    for S, sx in (("Left", 1), ("Right", -1)):
        c.roll(f"{S}UpLeg", 0.12 * side)
        c.pitch(f"{S}UpLeg", -0.25 * bounce)
        c.pitch(f"{S}Leg", 0.5 * bounce)
        c.pitch(f"{S}Foot", -0.25 * bounce)
    pump = np.sin(2 * np.pi * t / 1.0)
    c.roll("LeftArm", 1.5 + 0.5 * pump)
    c.roll("RightArm", -1.5 + 0.5 * pump)
    c.pitch("LeftForeArm", -1.2 + 0.5 * np.sin(beat))
    c.pitch("RightForeArm", -1.2 - 0.5 * np.sin(beat))
    c.roll("LeftForeArm", 0.3 * pump)
    c.roll("RightForeArm", 0.3 * pump)
    c.pitch("Head", -0.08 * np.sin(beat))
    c.roll("Head", -0.1 * side)
    return c.source("dance", DESCRIPTIONS["dance"])


def bow() -> SourceMotion:
    c = _Clip(3.0)
    t = c.t
    b = _window(t, 0.3, 2.7, 0.8)
    c.pitch("Hips", 0.35 * b)
    c.pitch("Spine", 0.3 * b)
    c.pitch("Spine1", 0.25 * b)
    c.pitch("Head", 0.2 * b)
    for S, sx in (("Left", 1), ("Right", -1)):
        c.pitch(f"{S}UpLeg", -0.35 * b)  # legs stay vertical while the pelvis tips
        c.pitch(f"{S}Arm", -0.2 * b)
        c.roll(f"{S}Arm", -sx * 0.25 * b)
        c.pitch(f"{S}ForeArm", -0.25 * b)
    c.root[:, 2] -= 0.06 * b
    _arms_relaxed(c)
    return c.source("bow", DESCRIPTIONS["bow"])


DESCRIPTIONS = {
    "idle": "standing still, breathing, with a slow weight shift (loops)",
    "walk": "walking forwards, four gait cycles (pose loops, moves +Z)",
    "run": "running forwards with a short flight phase (pose loops, moves +Z)",
    "wave": "waving the right hand above the head, then lowering it",
    "jump": "crouch, jump up with the arms raised, land softly",
    "spin": "turning once on the spot (360 degrees) with small steps",
    "dance": "side-step dance at 120 bpm with pumping arms (loops)",
    "bow": "a polite bow from the hips and back up",
}
BUILTIN: dict[str, Callable[[], SourceMotion]] = {
    "idle": idle, "walk": walk, "run": run, "wave": wave, "jump": jump, "spin": spin, "dance": dance, "bow": bow,
}


def builtin_source(name: str) -> SourceMotion:
    return BUILTIN[name]()


def list_motions() -> list[tuple[str, str]]:
    """(name, description) of every built-in motion."""
    return [(n, DESCRIPTIONS[n]) for n in BUILTIN]


def export_builtin(out_dir: str | Path, scale: float = 100.0) -> list[Path]:
    """Write every built-in motion as ``<name>.bvh`` (centimetres by default, Y-up)."""
    from rig2wave.motion.bvh import write_bvh

    out = []
    for name in BUILTIN:
        s = builtin_source(name)
        out.append(write_bvh(Path(out_dir) / f"{name}.bvh", s.names, s.parents, s.offsets, s.rotations,
                             s.translations[:, 0], s.fps, end_site=s.end_site, scale=scale))
    return out


#: A canonical character skeleton in A-pose (metres, 1.7 m, feet on y = 0, facing +Z), for
#: previews, tests and benchmarks before a real character is built.
A_POSE = {
    "hips": (0.0, 0.95, 0.0), "spine": (0.0, 1.08, -0.01), "chest": (0.0, 1.28, 0.0),
    "neck": (0.0, 1.45, 0.0), "head": (0.0, 1.55, 0.01), "head_top": (0.0, 1.70, 0.0),
    "nose": (0.0, 1.57, 0.10), "right_eye": (-0.035, 1.62, 0.08), "left_eye": (0.035, 1.62, 0.08),
    "right_ear": (-0.08, 1.59, 0.0), "left_ear": (0.08, 1.59, 0.0),
    "right_shoulder": (-0.04, 1.40, 0.0), "right_arm": (-0.18, 1.40, 0.0),
    "right_forearm": (-0.38, 1.20, 0.0), "right_hand": (-0.57, 1.01, 0.0),
    "left_shoulder": (0.04, 1.40, 0.0), "left_arm": (0.18, 1.40, 0.0),
    "left_forearm": (0.38, 1.20, 0.0), "left_hand": (0.57, 1.01, 0.0),
    "right_up_leg": (-0.10, 0.90, 0.0), "right_leg": (-0.11, 0.50, 0.01), "right_foot": (-0.12, 0.08, 0.0),
    "left_up_leg": (0.10, 0.90, 0.0), "left_leg": (0.11, 0.50, 0.01), "left_foot": (0.12, 0.08, 0.0),
}


def reference_skeleton():
    """domain.Skeleton with CANONICAL_JOINTS in the A-pose above."""
    from rig2wave.domain import Skeleton, canonical_parents, canonical_skeleton_names

    names = canonical_skeleton_names()
    return Skeleton(names, canonical_parents(names), np.array([A_POSE[n] for n in names]))
