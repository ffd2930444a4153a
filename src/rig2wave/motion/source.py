"""SourceMotion: a motion on its own (source) skeleton, in world axes and metres.

``load_source`` reads a BVH file (or generates a built-in clip), maps its joints onto the
canonical set, converts the up axis (Z-up sources are turned by -90 deg about X) and units,
and returns a SourceMotion. Resampling and trimming are explicit methods.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rig2wave.errors import InputError
from rig2wave.motion import rotations as rot
from rig2wave.motion.config import REFERENCE_HIP_HEIGHT_M, REFERENCE_TRUNK_M, UNITS_M, MotionConfig

def _up_basis(axis: str) -> np.ndarray:
    """(3, 3) rotation taking the file's ``axis`` (e.g. "y", "-x") onto world +Y, keeping the frame
    right-handed: Y-up is the identity; Z-up (-Y forward, fair1) maps (x, y, z) -> (x, z, -y)."""
    R = {"y": np.eye(3), "-y": rot.axis_rotation("X", np.pi),
         "z": rot.axis_rotation("X", -np.pi / 2), "-z": rot.axis_rotation("X", np.pi / 2),
         "x": rot.axis_rotation("Z", np.pi / 2), "-x": rot.axis_rotation("Z", -np.pi / 2)}[axis]
    return np.round(R, 12)


#: Up axes a source may have (MotionConfig.up_axis, besides "auto").
UP_AXES = ("y", "z", "x", "-y", "-z", "-x")
#: Basis change from a source's axes to world axes (+Y up), per up axis.
UP_BASIS = {a: _up_basis(a) for a in UP_AXES}
#: A direction is "along" an axis when that component holds this fraction of its length.
AXIS_DOMINANCE = 0.7


@dataclass
class SourceMotion:
    """A motion on its source skeleton. World axes (+Y up), metres.

    names: J joint names; parents: (J,) int32; offsets: (J, 3) float64 rest offsets
    (the root's is its rest position); rotations: (F, J, 3, 3) float64 local rotations
    (rest = identity); translations: (F, J, 3) float64 local translations (the offsets, or
    per-frame values for joints with position channels; the root's is its position);
    end_site: (J,) bool; joint_map: canonical name -> source joint name.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    fps: float
    joint_map: dict[str, str]
    end_site: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, np.int32)
        J = len(self.names)
        if self.end_site is None:
            self.end_site = np.zeros(J, bool)
        if self.rotations.shape[1:] != (J, 3, 3) or self.translations.shape != self.rotations.shape[:2] + (3,):
            raise ValueError(f"SourceMotion: {J} joints, rotations {self.rotations.shape}, "
                             f"translations {self.translations.shape}")

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    def index(self, name: str) -> int:
        return self.names.index(name)

    def rest_positions(self) -> np.ndarray:
        """(J, 3) float64 world rest positions."""
        P = np.zeros((len(self.names), 3))
        for j, p in enumerate(self.parents):
            P[j] = self.offsets[j] + (P[p] if p >= 0 else 0.0)
        return P

    def fk(self) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (F, J, 3, 3) and positions (F, J, 3), float64, vectorised over frames."""
        F, J = self.rotations.shape[:2]
        W = np.empty((F, J, 3, 3))
        P = np.empty((F, J, 3))
        for j, p in enumerate(self.parents):
            if p < 0:
                W[:, j] = self.rotations[:, j]
                P[:, j] = self.translations[:, j]
            else:
                W[:, j] = W[:, p] @ self.rotations[:, j]
                P[:, j] = P[:, p] + np.einsum("fab,fb->fa", W[:, p], self.translations[:, j])
        return W, P

    def resampled(self, fps: float) -> "SourceMotion":
        """Resample to ``fps``: slerp of local rotations, linear translations. Output frame n is
        at time n / fps; frames cover [0, (F - 1) / source_fps]."""
        if abs(fps - self.fps) < 1e-9:
            return self
        F = self.num_frames
        n_out = int(np.floor((F - 1) * fps / self.fps + 1e-9)) + 1
        t = np.arange(n_out) * (self.fps / fps)
        i0 = np.minimum(np.floor(t).astype(int), F - 1)
        i1 = np.minimum(i0 + 1, F - 1)
        w = t - i0
        q = rot.quat_continuous(rot.matrix_to_quat(self.rotations), axis=0)
        qi = rot.slerp(q[i0], q[i1], np.broadcast_to(w[:, None], q[i0].shape[:-1]))
        T = self.translations[i0] * (1 - w)[:, None, None] + self.translations[i1] * w[:, None, None]
        meta = dict(self.meta, resampled_from_fps=self.fps)
        return replace(self, rotations=rot.quat_to_matrix(qi), translations=T, fps=float(fps), meta=meta)

    def trimmed(self, start: int = 0, end: int | None = None) -> "SourceMotion":
        F = self.num_frames
        end = F if end is None else end
        if start >= F:
            raise InputError(f"motion '{self.meta.get('source', '?')}' has {F} frames at {self.fps:g} fps; "
                             f"--start {start} is past its end")
        end = min(end, F)
        return replace(self, rotations=self.rotations[start:end], translations=self.translations[start:end],
                       meta=dict(self.meta, trimmed=[start, end]))


def _snap_fps(frame_time: float) -> float:
    """1/frame_time, snapped to an integer rate when the file's rounding explains the difference."""
    fps = 1.0 / frame_time
    r = round(fps)
    return float(r) if r > 0 and abs(1.0 / r - frame_time) < 5e-5 else fps


def _axis_of(v: np.ndarray) -> tuple[str, float, tuple[float, ...]]:
    """The signed axis ('y', '-x', ...) a (3,) vector points along most, how dominant it is
    (|component| / length, 1 = exactly along it) and the unit direction (3 decimals)."""
    n = float(np.linalg.norm(v))
    if n <= 1e-12:
        return "none", 0.0, (0.0, 0.0, 0.0)
    k = int(np.argmax(np.abs(v)))
    return ("-" if v[k] < 0 else "") + "xyz"[k], float(abs(v[k]) / n), tuple(round(float(c) / n, 3) for c in v)


def body_up(rest: np.ndarray, P: np.ndarray | None, hips: int, head: int) -> dict[str, tuple]:
    """Where the body's hips -> head points: in the rest pose and in the frames (the median direction
    over frames of P (F, J, 3)), each as (signed axis, dominance, direction) in the file's axes."""
    out = {"rest": _axis_of(rest[head] - rest[hips])}
    if P is not None and len(P):
        d = P[:, head] - P[:, hips]
        d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
        out["frames"] = _axis_of(np.median(d, axis=0))
    return out


def detect_up(seen: dict[str, tuple]) -> str | None:
    """The up axis of a source from :func:`body_up`: where the body stands in its frames when that is
    clear (exporters such as Rokoko lay the *rest* pose along +X and stand it up in the frames), else
    where its rest pose stands; None when neither is clear."""
    for key in ("frames", "rest"):
        axis, dom, _ = seen.get(key, ("none", 0.0, ()))
        if axis != "none" and dom >= AXIS_DOMINANCE:
            return axis
    return None


def _seen_text(seen: dict[str, tuple]) -> str:
    def one(a, dom, v):
        axis = f"{'+' if not a.startswith('-') else ''}{a.upper()}"
        return axis if dom >= AXIS_DOMINANCE else f"({v[0]:g}, {v[1]:g}, {v[2]:g}), nearest {axis}"
    return " and ".join(f"{one(*t)} in its {k}" for k, t in seen.items())


def mirror_plane(P: np.ndarray, parents: np.ndarray, sj: dict[str, int]) -> np.ndarray | None:
    """The reflection (3, 3) across the body's sagittal plane when the frames P (F, J, 3) (world axes, +Y up)
    are mirrored, else None: the toes (each foot's first child) point against lateral x up, where the right
    -> left hips and arms vector is lateral (a left-handed export, e.g. from Unity, whose 'Left' limbs are on
    the body's right). None too without toes below the feet or when the sign is not clear."""
    toes = {}
    for side in ("left", "right"):
        f = sj.get(f"{side}_foot")
        kids = [c for c in range(len(parents)) if f is not None and parents[c] == f]
        if not kids:
            return None
        toes[side] = kids[0]
    up = np.array([0.0, 1.0, 0.0])
    lat = sum(P[:, sj[f"left_{k}"]] - P[:, sj[f"right_{k}"]] for k in ("up_leg", "arm"))
    fwd = sum(P[:, toes[s]] - P[:, sj[f"{s}_foot"]] for s in ("left", "right"))
    lat[:, 1] = 0.0
    fwd[:, 1] = 0.0
    n = np.linalg.norm(lat, axis=-1) * np.linalg.norm(fwd, axis=-1)
    c = np.einsum("fa,fa->f", np.cross(lat, up), fwd) / np.maximum(n, 1e-12)
    if np.median(c) > -0.5:
        return None
    l = np.median(lat / np.maximum(np.linalg.norm(lat, axis=-1, keepdims=True), 1e-12), axis=0)
    l /= max(np.linalg.norm(l), 1e-12)
    return np.eye(3) - 2.0 * np.outer(l, l)


def read_settings(cfg: MotionConfig) -> dict[str, Any]:
    """The MotionConfig fields that decide how a BVH file is read (see ``retarget``)."""
    return {"mapping": cfg.mapping, "up_axis": cfg.up_axis, "unit": cfg.unit,
            "frames": [cfg.start, cfg.end, cfg.fps, cfg.max_frames]}


def frames_wanted(cfg: MotionConfig, path: str | Path, cut: tuple[int, int | None] = (0, None),
                  what: str | None = None):
    """For parse_bvh: from the MOTION header alone, refuse a clip whose output (cfg.fps, [start, end))
    exceeds cfg.max_frames, and read only the source frames that output needs. ``cut``: the clip is
    the file's source frames [first, last) (an AnimatedDrawings motion config's start/end_frame_idx;
    last None = to the end); ``what``: the file named in messages (default ``path``)."""
    import math

    first, last = cut
    what = what or f"motion '{path}'"

    def wanted(declared: int, frame_time: float) -> int | None:
        if first >= declared:
            raise InputError(f"{what}: start_frame_idx {first} is past the end of '{path}' ({declared} "
                             f"frames); lower it")
        clip = (declared if last is None else min(last, declared)) - first  # source frames of the clip
        src_fps = _snap_fps(frame_time)
        fps = float(cfg.fps or src_fps)
        n_out = int(math.floor((clip - 1) * fps / src_fps + 1e-9)) + 1  # retarget's _count_output_frames
        end = n_out if cfg.end is None else min(cfg.end, n_out)
        if end - cfg.start > cfg.max_frames:
            raise InputError(f"{what} has {end - cfg.start} frames at {fps:g} fps ({declared} in the "
                             f"file), more than the limit of {cfg.max_frames}; pick a part with --start/--end "
                             f"(output frames), e.g. --start 0 --end {cfg.max_frames}")
        if cfg.end is None:
            return None if last is None else first + clip
        # the last output frame interpolates two source frames
        return first + min(clip, int(math.ceil((end - 1) * src_fps / fps)) + 2)

    return wanted


def source_from_bvh(path: str | Path, cfg: MotionConfig | None = None, wanted=None) -> SourceMotion:
    """Read a BVH file into a SourceMotion (mapped, Y-up, metres); ``wanted``: parse_bvh's frames_wanted
    callback (default ``frames_wanted(cfg, path)``: the output window of ``cfg``)."""
    from rig2wave.motion.bvh import parse_bvh
    from rig2wave.motion.mapping import load_mapping_file, map_joints

    cfg = cfg or MotionConfig()
    data = parse_bvh(path, wanted or frames_wanted(cfg, path))
    R, T = data.local_transforms()
    rest_file = np.zeros_like(data.offsets)
    for j, p in enumerate(data.parents):
        rest_file[j] = data.offsets[j] + (rest_file[p] if p >= 0 else 0.0)
    user = load_mapping_file(cfg.mapping) if cfg.mapping else None
    jmap, profile = map_joints(data.names, data.parents, rest_file, f"BVH file '{path}'", user, cfg.mapping or "")
    idx = {n: i for i, n in enumerate(data.names)}
    hips, head = idx[jmap["hips"]], idx[jmap["head"]]
    stride = max(1, data.num_frames // 64)  # the direction over at most ~64 frames
    probe = SourceMotion(list(data.names), data.parents, data.offsets, R[::stride], T[::stride], 1.0, jmap)
    _, P_file = probe.fk()
    seen = body_up(rest_file, P_file, hips, head)
    found = detect_up(seen)
    options = ", ".join(UP_AXES)
    if cfg.up_axis == "auto":
        if found is None:
            raise InputError(f"BVH file '{path}': cannot tell its up axis (hips -> head points along "
                             f"{_seen_text(seen)}: along no axis clearly); set --up-axis (motion.up_axis) to "
                             f"the axis its head points along: one of {options}")
        up = found
    else:
        up = cfg.up_axis
    B = UP_BASIS[up]
    standing = _axis_of(np.median((P_file[:, head] - P_file[:, hips]) @ B.T, axis=0))[0] == "y" \
        or _axis_of((rest_file[head] - rest_file[hips]) @ B.T)[0] == "y"
    if not standing:
        hint = (f"the file's up axis looks like '{found}': pass --up-axis {found} (or auto)" if found
                else f"pass the axis its head points along: one of {options}")
        raise InputError(f"BVH file '{path}': with up_axis '{up}' the character would not stand upright "
                         f"(hips -> head points along {_seen_text(seen)}); {hint}")
    mirror = mirror_plane(P_file @ B.T, data.parents, {k: idx[v] for k, v in jmap.items()})
    if mirror is not None:  # a left-handed export: its left limbs on the body's right
        from rig2wave.runtime import info

        info(f"note: BVH file '{path}' is mirrored (its left limbs are on the body's right: a left-handed "
             f"export); it is read mirrored back")
        B = mirror @ B  # a reflection: B R B^T stays a rotation
    rest = rest_file @ B.T
    if cfg.unit == "auto" and "left_foot" not in jmap:  # an upper-body capture: its trunk's length
        unit = REFERENCE_TRUNK_M / max(float(np.linalg.norm(rest_file[head] - rest_file[hips])), 1e-9)
    elif cfg.unit == "auto":
        # hip height of the rest pose, or of the frames when the rest pose does not stand on its feet
        P_world = P_file @ B.T
        rest_hip = rest[hips, 1] - rest[:, 1].min()
        pose_hip = float(np.percentile(P_world[:, hips, 1] - P_world[:, :, 1].min(axis=1), 95))  # legs straight
        hip_height = rest_hip if _axis_of(rest[head] - rest[hips])[0] == "y" else pose_hip
        if hip_height <= 1e-9:
            raise InputError(f"BVH file '{path}': the rest pose has the hips at the lowest point; cannot "
                             f"infer the unit (set motion.unit, e.g. 'cm')")
        unit = REFERENCE_HIP_HEIGHT_M / hip_height
    else:
        unit = UNITS_M[cfg.unit] if isinstance(cfg.unit, str) else float(cfg.unit)
    Rw = B @ R @ B.T
    Tw = (T @ B.T) * unit
    meta = {"source": str(path), "format": "bvh", "read_with": read_settings(cfg), "up_axis": up,
            "mirrored": mirror is not None,
            "up_seen": {k: v[0] for k, v in seen.items()},
            "metres_per_unit": unit,
            "mapping_profile": profile, "fps_in_file": data.fps,
            "frames_in_file": data.meta.get("frames_in_file", data.num_frames), "frames_read": data.num_frames,
            "rotation_orders": {n: "".join(c[0] for c in ch if c.endswith("rotation"))
                                for n, ch in zip(data.names, data.channels)}}
    return SourceMotion(list(data.names), data.parents, (data.offsets @ B.T) * unit, Rw, Tw,
                        _snap_fps(data.frame_time), jmap, data.end_site.copy(), meta)


def source_from_ad_motion(path: str | Path, cfg: MotionConfig | None = None) -> SourceMotion:
    """The BVH of an AnimatedDrawings motion config (:mod:`rig2wave.motion.ad_config`), read with its up
    axis (unless ``cfg.up_axis`` is set) and cut to its source frames [start_frame_idx, end_frame_idx)."""
    from dataclasses import replace as dc_replace

    from rig2wave.motion.ad_config import is_motion_config, is_retarget_config, load_ad_yaml, read_motion_config

    cfg = cfg or MotionConfig()
    path = Path(path)
    data = load_ad_yaml(path, "motion config")
    if is_retarget_config(data):
        raise InputError(f"'{path}' is an AnimatedDrawings retarget config, not a motion; pass it with --mapping "
                         f"and give the motion (a BVH file or an AnimatedDrawings motion config) with --motion")
    if not is_motion_config(data):
        raise InputError(f"motion '{path}' is a YAML file but not an AnimatedDrawings motion config (keys "
                         f"filepath, start_frame_idx, end_frame_idx, up, scale); give that or a .bvh file")
    ad = read_motion_config(path)
    read_cfg = cfg if cfg.up_axis != "auto" else dc_replace(cfg, up_axis=ad.up)
    # the output window applies after the AD cut: from the BVH's header, refuse a clip over the frame limit and
    # read only the frames up to the output window's end inside the cut (header-first, like a plain BVH)
    src = source_from_bvh(ad.bvh, read_cfg, frames_wanted(cfg, ad.bvh, (ad.start, ad.end), f"motion config '{path}'"))
    src = src.trimmed(ad.start, ad.end)
    src.meta.update({"source": str(path), "format": "ad_motion", "bvh": str(ad.bvh), "read_with": read_settings(cfg),
                     "ad_frames": [ad.start, ad.end], "ad_recorded": ad.recorded})
    return src
