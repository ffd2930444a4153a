"""Secondary dynamics for hair and skirts: spring-bone chains driving the masked vertices (pure numpy).

``simulate`` is the module ``rig2wave.dynamics.simulate`` made callable (rig2wave._entry): calling it runs
``rig2wave.dynamics.simulate.simulate``, and ``import rig2wave.dynamics.simulate`` gives the module."""

from rig2wave.dynamics import simulate
from rig2wave.dynamics.config import PRESETS, DynamicsConfig, RegionParams
from rig2wave.dynamics.simulate import DynamicsResult, simulate_detailed

__all__ = ["DynamicsConfig", "RegionParams", "PRESETS", "simulate", "simulate_detailed", "DynamicsResult"]
