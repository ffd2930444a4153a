"""Rigging: a 3D rest skeleton lifted from the drawing's 2D joints, and bone-heat skinning weights."""

from rig2wave.rig.skeleton import lift_skeleton, skeleton_layout
from rig2wave.rig.weights import RigConfig, compute_skin_weights

__all__ = ["RigConfig", "compute_skin_weights", "lift_skeleton", "skeleton_layout"]
