"""Motion: BVH reading/writing, joint mapping, built-in clips and 3D retargeting (pure numpy).

>>> from rig2wave.motion import MotionConfig, load_source, retarget
>>> motion = retarget(load_source("walk"), character.skeleton, MotionConfig(fps=30))
"""

from rig2wave.motion.config import MotionConfig
from rig2wave.motion.library import export_builtin, list_motions, reference_skeleton
from rig2wave.motion.load import load_source
from rig2wave.motion.retarget import retarget
from rig2wave.motion.source import SourceMotion

__all__ = ["MotionConfig", "SourceMotion", "load_source", "retarget", "list_motions", "export_builtin",
           "reference_skeleton"]
