"""Configuration of the secondary dynamics (spring-bone chains), metric units.

The spring model (details in ``springbone.py``): each chain is a string of particles joined by
inextensible segments; its root is rigid with the anchor bone, and every free particle j is
pulled towards its rigid position by a spring K_j = stiffness / R_j (R_j its rest distance from
the root), feels ``gravity`` and is damped relative to the root:

    x_j'' = K_j (x^_j - x_j) + g (- R_anchor g, with hold_shape) - drag (x_j' - x_root')

Hence ``stiffness`` is an acceleration (m/s^2): a strand deflected rigidly by a small angle is
pulled back like a pendulum in a field of strength ``stiffness`` (angular frequency
sqrt(stiffness / L) for one segment of length L), and a horizontal one-segment chain without
shape holding droops by exactly atan(|gravity| / stiffness).  ``drag`` (1/s) damps the motion
relative to the root by exp(-drag * dt) per internal step, so a swing's envelope decays like
exp(-drag * t / 2) whatever the output frame rate; a steady translation drags nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rig2wave.config import check_range
from rig2wave.errors import ConfigError

MODES = ("auto", "on", "off")

#: Lateral links between neighbouring chains per region kind: the allowed [min, max] ratio of a link's
#: length to its rest length (cloth folds but hardly stretches; a hair sheet may part more).
LINK_RANGE = {"hair": (0.5, 1.1), "skirt": (0.5, 1.15)}
#: Least distance between every other joint of a chain per region kind, as a fraction of its rest value
#: (0: free). A hair strand bends (0.85: up to 63 degrees per joint from straight) but does not fold
#: into a zigzag when the head's downward acceleration compresses it (its shape-holding springs carry
#: no tension): the zigzag is what made strands look torn, with sawtooth outlines.
BEND_MIN = {"hair": 0.85, "skirt": 0.0}
#: Least distance of every chain joint from its root per region kind, as a fraction of its rest value
#: (0: free): a strand pushed towards its root swings away as a whole instead of crumpling.
REACH_MIN = {"hair": 0.8, "skirt": 0.0}
#: The links' spring constant times the squared time step (dimensionless; stable below 0.5).
LINK_STIFFNESS = 0.1
REGION_SOURCES = ("auto", "sdi", "suggested")
#: How hair chains move (DynamicsConfig.hair_model): "springs" (the default: every joint pulled towards its rigid
#: position, gravity cancelled in the anchor's frame; springbone.step, as for cloth), "hang" (opt-in: spring chains
#: whose drawn shape is held partly by gravity, HANG_PRESETS) or "strands" (springbone.strand_step).
HAIR_MODELS = ("springs", "hang", "strands")


@dataclass
class RegionParams:
    """Overrides of the preset for one region kind; ``None`` keeps the preset's value.

    stiffness: m/s^2 (restoring acceleration towards the rest direction); drag: 1/s;
    gravity: (3,) m/s^2 world vector; radius: hit radius of the chain joints in metres;
    hold_shape: gravity is cancelled in the rest pose, so the drawn shape is the equilibrium;
    taper: the restoring acceleration at the chain's tip over the one at its root (1 = uniform;
    below 1 the strand is softer towards the tip, so the tip lags its root and follows through).
    """

    stiffness: float | None = None
    drag: float | None = None
    gravity: tuple[float, float, float] | None = None
    radius: float | None = None
    hold_shape: bool | None = None
    taper: float | None = None

    def validate(self, where: str = "dynamics.region") -> None:
        if self.stiffness is not None:
            check_range(where, "stiffness", self.stiffness, 0.0, 1e4)
        if self.drag is not None:
            check_range(where, "drag", self.drag, 0.0, 1e3)
        if self.radius is not None:
            check_range(where, "radius", self.radius, 0.0, 0.5)
        if self.taper is not None:
            check_range(where, "taper", self.taper, 0.05, 1.0)
        if self.gravity is not None and len(self.gravity) != 3:
            raise ConfigError(f"{where}.gravity must be 3 numbers (m/s^2), got {self.gravity!r}")


@dataclass(frozen=True)
class ResolvedParams:
    stiffness: float
    drag: float
    gravity: tuple[float, float, float]
    radius: float
    hold_shape: bool
    taper: float = 1.0


_G = (0.0, -9.81, 0.0)
#: Presets per region kind ("hair" chains hang from the head, "skirt" chains from the hips).
PRESETS: dict[str, dict[str, ResolvedParams]] = {
    "soft": {"hair": ResolvedParams(12.0, 2.0, _G, 0.015, True, 0.8),
             "skirt": ResolvedParams(18.0, 4.0, _G, 0.02, True)},
    "bouncy": {"hair": ResolvedParams(20.0, 1.2, _G, 0.015, True),
               "skirt": ResolvedParams(25.0, 1.8, _G, 0.02, True)},
    "stiff": {"hair": ResolvedParams(60.0, 8.0, _G, 0.015, True),
              "skirt": ResolvedParams(80.0, 10.0, _G, 0.02, True)},
}

#: Hair presets of hair_model "hang" (PRESETS' hair entries serve "springs" and "strands", unchanged), softer than
#: the springs' hair: a joint's gravity is cancelled in the anchor's frame only by the share s_j / |g| its spring
#: can carry (s_j = K_j R_j, the restoring acceleration, springbone.hang_share) and in the world frame for the
#: rest, so a tilted head's hair hangs straight down again in a held pose instead of being pushed past vertical.
#: Known limit (why it is opt-in): the world-frame share takes gravity's pendulum restoring away from a moving
#: strand as well, so a swinging strand is pulled back by s_j (2 m/s^2) instead of ~|g|: in jumping jacks the
#: bundled example's side locks fly 14-24 cm up and 15-21 cm back, out of sight behind the body. Real gravity
#: on the hanging part (tension) instead keeps hanging hair taut: less amplitude and lag than "springs".
HANG_PRESETS: dict[str, ResolvedParams] = {
    "soft": ResolvedParams(2.0, 0.8, _G, 0.015, True, 0.4),
    "bouncy": ResolvedParams(3.0, 0.5, _G, 0.015, True, 0.5),
    "stiff": ResolvedParams(20.0, 6.0, _G, 0.015, True),
}


@dataclass
class DynamicsConfig:
    """Secondary dynamics of hair/skirt regions.

    mode: "auto" simulates when regions exist (given or suggested), "on" requires a region
    (error otherwise), "off" returns the skinned vertices unchanged.
    regions: "auto" = the SDI masks when given, else suggested regions (hair layer, skirt);
    "sdi" = only the SDI masks; "suggested" = only the suggestions.
    time_step: fixed internal step in seconds (frame-rate independent simulation).
    preroll_s: seconds simulated holding the first pose before frame 0.
    chains_hair / chains_skirt: chains per region; segments: segments per chain.
    fade_m: width (metres, along the mesh) over which a region fades into the rigid parts.
    max_speed: clamp of the tail speed relative to the world (m/s), for violent root motion.
    collide: collide chains and region vertices with the body capsules.
    spacing_m / spacing_hair_m: metres of arc per skirt chain / per hair strand (a narrow region gets fewer
    chains, a pigtail one strand; 0: always the chain count).
    links: tie neighbouring chains of a region (LINK_RANGE), so a sheet stays connected.
    smooth_binding: mesh-smoothing iterations of the vertex-to-chain weights (0: nearest segments only).
    cloth_smooth_m: radius (metres) over which a cloth region's displacement and its collision push-out are
    diffused along the mesh, so the sheet moves as one piece (0: per vertex).
    hair_model: "springs" (default; every hair joint pulled towards its rigid position, gravity cancelled in the
    anchor's frame, as the cloth chains), "hang" (opt-in; the same spring chains with the softer HANG_PRESETS,
    gravity cancelled in the anchor's frame only by the share each joint's spring can carry and in the world
    frame for the rest, so held tilted hair hangs straight down again; moving strands are floaty, pulled back by
    2 m/s^2 instead of ~|g|: on the bundled example its long locks fly up and back behind the body in jumping
    jacks, which is why it is not the default) or "strands" (full gravity with tension along each strand,
    bending springs in the parent segment's frame falling off towards the tip by ``taper``, follow-the-leader
    inextensibility with DFTL's velocity correction; the drawn shape is the equilibrium under gravity;
    springbone.strand_step).
    """

    mode: str = "auto"
    preset: str = "soft"
    hair: RegionParams = field(default_factory=RegionParams)
    skirt: RegionParams = field(default_factory=RegionParams)
    regions: str = "auto"
    time_step: float = 1.0 / 120.0
    preroll_s: float = 1.0
    chains_hair: int = 12
    chains_skirt: int = 12
    segments: int = 5
    fade_m: float = 0.08
    max_speed: float = 15.0
    collide: bool = True
    spacing_m: float = 0.04
    spacing_hair_m: float = 0.08
    links: bool = True
    smooth_binding: int = 4
    cloth_smooth_m: float = 0.05
    hair_model: str = "springs"

    def validate(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"dynamics.mode = {self.mode!r}; use one of {list(MODES)}")
        if self.preset not in PRESETS:
            raise ConfigError(f"dynamics.preset = {self.preset!r}; use one of {sorted(PRESETS)} "
                              "(override single values with dynamics.hair / dynamics.skirt)")
        if self.regions not in REGION_SOURCES:
            raise ConfigError(f"dynamics.regions = {self.regions!r}; use one of {list(REGION_SOURCES)}")
        if self.hair_model not in HAIR_MODELS:
            raise ConfigError(f"dynamics.hair_model = {self.hair_model!r}; use one of {list(HAIR_MODELS)}")
        check_range("dynamics", "time_step", self.time_step, 1e-4, 1.0 / 30.0)
        check_range("dynamics", "preroll_s", self.preroll_s, 0.0, 10.0)
        check_range("dynamics", "chains_hair", self.chains_hair, 1, 256)
        check_range("dynamics", "chains_skirt", self.chains_skirt, 1, 256)
        check_range("dynamics", "segments", self.segments, 1, 32)
        check_range("dynamics", "fade_m", self.fade_m, 0.0, 1.0)
        check_range("dynamics", "max_speed", self.max_speed, 0.1, 1e3)
        check_range("dynamics", "spacing_m", self.spacing_m, 0.0, 1.0)
        check_range("dynamics", "spacing_hair_m", self.spacing_hair_m, 0.0, 1.0)
        check_range("dynamics", "smooth_binding", self.smooth_binding, 0, 64)
        check_range("dynamics", "cloth_smooth_m", self.cloth_smooth_m, 0.0, 0.5)
        self.hair.validate("dynamics.hair")
        self.skirt.validate("dynamics.skirt")

    def params(self, kind: str) -> ResolvedParams:
        """The preset's parameters for a region kind ("hair" | "skirt") with this config's overrides."""
        base = HANG_PRESETS[self.preset] if kind == "hair" and self.hair_model == "hang" else PRESETS[self.preset][kind]
        over = getattr(self, kind)
        vals = {k: getattr(over, k) if getattr(over, k) is not None else getattr(base, k)
                for k in ResolvedParams.__dataclass_fields__}
        vals["gravity"] = tuple(float(g) for g in vals["gravity"])
        return ResolvedParams(**vals)
