"""MotionConfig: how a source motion is read, mapped and retargeted (one config, CLI/YAML/Python)."""

from __future__ import annotations

from dataclasses import dataclass

from rig2wave.config import check_range
from rig2wave.errors import ConfigError

#: Metres per source unit for the named units of ``MotionConfig.unit``.
UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "ft": 0.3048}
#: With ``unit="auto"`` the source is scaled so that its rest hip height is this (metres).
REFERENCE_HIP_HEIGHT_M = 0.9
#: ... and a source without legs (an upper-body capture) so that its rest hips -> head is this (metres).
REFERENCE_TRUNK_M = 0.6


@dataclass
class MotionConfig:
    """Reading, mapping and retargeting settings.

    fps: output frames per second; None keeps the source's rate (resampling is explicit:
      slerp for rotations, linear for the root).
    start, end: trim in *output* frames (after resampling), ``end`` exclusive, None = to the end.
    mapping: YAML file ``canonical_name: source_joint`` overriding/completing the automatic map.
    up_axis: the source's up axis, "auto" (hips -> head in the frames, else in the rest pose: works when
      an exporter lays the rest pose along +X), "y" (CMU, Mixamo), "z" (the AnimatedDrawings fair1
      files), "x", "-y", "-z" or "-x". A Z-up source is turned by -90 deg about X.
    unit: metres per source unit, a name in UNITS_M, a number, or "auto" (rest hip height
      scaled to REFERENCE_HIP_HEIGHT_M; without legs, hips -> head scaled to REFERENCE_TRUNK_M). Only absolute thresholds depend on it; retargeting
      scales the root by the target/source leg-length ratio either way.
    heading: "first_frame" turns the whole motion about the vertical so the character faces
      the camera (+Z) at the first output frame (later turns are kept); "source" keeps the
      file's heading.
    foot_cleanup: detect foot contacts and pin planted feet with two-bone IK.
    contact_speed (m/s) and contact_height (m above the clip's ground): an ankle is planted
      while both are below these (exit at ``contact_hysteresis`` times them) for at least
      ``contact_min_frames`` frames; corrections blend in/out over ``contact_blend_frames``.
    max_frames: refuse longer outputs (trim with start/end).
    body_plan: the character's, "auto" (a spine closer to horizontal than vertical is a quadruped's),
      "biped" or "quadruped". A quadruped's trunk only turns about the vertical with the source's hips (its
      spine stays horizontal) and it walks where it faces; its front legs (its arm chains) follow the source's legs.
    front_legs: which source leg drives a quadruped's front leg: "diagonal" (the opposite one, a trot) or
      "same_side" (as AnimatedDrawings' four_legs retarget config).
    """

    fps: float | None = None
    start: int = 0
    end: int | None = None
    mapping: str | None = None
    up_axis: str = "auto"
    unit: str | float = "auto"
    heading: str = "first_frame"
    foot_cleanup: bool = True
    contact_speed: float = 0.15
    contact_height: float = 0.05
    contact_hysteresis: float = 1.5
    contact_min_frames: int = 3
    contact_blend_frames: int = 3
    max_frames: int = 10_000
    body_plan: str = "auto"
    front_legs: str = "diagonal"

    def validate(self) -> "MotionConfig":
        w = "motion"
        if self.fps is not None:
            check_range(w, "fps", float(self.fps), 1.0, 240.0)
        check_range(w, "start", self.start, 0)
        if self.end is not None and self.end <= self.start:
            raise ConfigError(f"motion.end = {self.end} must be greater than motion.start = {self.start}")
        if isinstance(self.up_axis, str) and self.up_axis.startswith("+"):
            self.up_axis = self.up_axis[1:]  # AnimatedDrawings writes '+y' / '+z'
        if self.up_axis not in ("auto", "y", "z", "x", "-y", "-z", "-x"):
            raise ConfigError(f"motion.up_axis = {self.up_axis!r}; use 'auto' or the axis the character's head "
                              f"points along in the file: y, z, x, -y, -z or -x")
        if isinstance(self.unit, str) and self.unit != "auto" and self.unit not in UNITS_M:
            raise ConfigError(f"motion.unit = {self.unit!r}; use 'auto', a number of metres per unit, "
                              f"or one of {sorted(UNITS_M)}")
        if not isinstance(self.unit, str):
            check_range(w, "unit", float(self.unit), 1e-6, 1e3)
        if self.heading not in ("first_frame", "source"):
            raise ConfigError(f"motion.heading = {self.heading!r}; use 'first_frame' or 'source'")
        check_range(w, "contact_speed", self.contact_speed, 0.0, 10.0)
        check_range(w, "contact_height", self.contact_height, 0.0, 1.0)
        check_range(w, "contact_hysteresis", self.contact_hysteresis, 1.0, 10.0)
        check_range(w, "contact_min_frames", self.contact_min_frames, 1, 1000)
        check_range(w, "contact_blend_frames", self.contact_blend_frames, 0, 1000)
        check_range(w, "max_frames", self.max_frames, 1, 10_000_000)
        if self.body_plan not in ("auto", "biped", "quadruped"):
            raise ConfigError(f"motion.body_plan = {self.body_plan!r}; use 'auto', 'biped' or 'quadruped'")
        if self.front_legs not in ("diagonal", "same_side"):
            raise ConfigError(f"motion.front_legs = {self.front_legs!r}; use 'diagonal' or 'same_side'")
        return self
