"""Secondary dynamics for hair and skirts: spring-bone chains driving the masked vertices (pure numpy)."""

from rig2wave.dynamics.config import PRESETS, DynamicsConfig, RegionParams
from rig2wave.dynamics.simulate import DynamicsResult, simulate, simulate_detailed

__all__ = ["DynamicsConfig", "RegionParams", "PRESETS", "simulate", "simulate_detailed", "DynamicsResult"]
