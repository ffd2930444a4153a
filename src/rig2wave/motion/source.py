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
from rig2wave.motion.config import REFERENCE_HIP_HEIGHT_M, UNITS_M, MotionConfig

#: Basis change from a source's axes to world axes (+Y up), per up axis.
UP_BASIS = {
    "y": np.eye(3),
    # Z-up, -Y forward (fair1): world (x, y, z) = (x, z, -y)
    "z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
}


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


def _detect_up(rest: np.ndarray, hips: int, head: int, path: str, quiet: bool = False) -> str:
    """'y' or 'z' from the rest pose's hips -> head direction (``quiet``: 'none' instead of raising)."""
    v = rest[head] - rest[hips]
    axis = int(np.argmax(np.abs(v)))
    if axis == 1 and v[1] > 0:
        return "y"
    if axis == 2 and v[2] > 0:
        return "z"
    if quiet:
        return "none"
    raise InputError(f"BVH file '{path}': cannot tell its up axis (hips -> head points along "
                     f"{'-' if v[axis] < 0 else '+'}{'XYZ'[axis]}); set motion.up_axis to 'y' or 'z'")


def read_settings(cfg: MotionConfig) -> dict[str, Any]:
    """The MotionConfig fields that decide how a BVH file is read (see ``retarget``)."""
    return {"mapping": cfg.mapping, "up_axis": cfg.up_axis, "unit": cfg.unit}


def source_from_bvh(path: str | Path, cfg: MotionConfig | None = None) -> SourceMotion:
    """Read a BVH file into a SourceMotion (mapped, Y-up, metres)."""
    from rig2wave.motion.bvh import parse_bvh
    from rig2wave.motion.mapping import load_mapping_file, map_joints

    cfg = cfg or MotionConfig()
    data = parse_bvh(path)
    R, T = data.local_transforms()
    rest_file = np.zeros_like(data.offsets)
    for j, p in enumerate(data.parents):
        rest_file[j] = data.offsets[j] + (rest_file[p] if p >= 0 else 0.0)
    user = load_mapping_file(cfg.mapping) if cfg.mapping else None
    jmap, profile = map_joints(data.names, data.parents, rest_file, f"BVH file '{path}'", user, cfg.mapping or "")
    idx = {n: i for i, n in enumerate(data.names)}
    up = cfg.up_axis if cfg.up_axis != "auto" else _detect_up(rest_file, idx[jmap["hips"]], idx[jmap["head"]], str(path))
    B = UP_BASIS[up]
    rest = rest_file @ B.T
    if _detect_up(rest, idx[jmap["hips"]], idx[jmap["head"]], str(path), quiet=True) != "y":
        v = rest_file[idx[jmap["head"]]] - rest_file[idx[jmap["hips"]]]
        raise InputError(f"BVH file '{path}': with up_axis '{up}' the character would not stand upright "
                         f"(hips -> head points along {'XYZ'[int(np.argmax(np.abs(v)))]} in the file); "
                         f"use up_axis 'auto' (--up-axis auto)")
    if cfg.unit == "auto":
        hip_height = rest[idx[jmap["hips"]], 1] - rest[:, 1].min()
        if hip_height <= 1e-9:
            raise InputError(f"BVH file '{path}': the rest pose has the hips at the lowest point; cannot "
                             f"infer the unit (set motion.unit, e.g. 'cm')")
        unit = REFERENCE_HIP_HEIGHT_M / hip_height
    else:
        unit = UNITS_M[cfg.unit] if isinstance(cfg.unit, str) else float(cfg.unit)
    Rw = B @ R @ B.T
    Tw = (T @ B.T) * unit
    meta = {"source": str(path), "format": "bvh", "read_with": read_settings(cfg), "up_axis": up,
            "metres_per_unit": unit,
            "mapping_profile": profile, "fps_in_file": data.fps,
            "rotation_orders": {n: "".join(c[0] for c in ch if c.endswith("rotation"))
                                for n, ch in zip(data.names, data.channels)}}
    return SourceMotion(list(data.names), data.parents, (data.offsets @ B.T) * unit, Rw, Tw,
                        _snap_fps(data.frame_time), jmap, data.end_site.copy(), meta)
