"""3D reconstruction of a drawn character: silhouette inflation into an implicit field with
Hair Layering Modeling, marching cubes, textures and SDI weights; and visual-hull
reconstruction from Wonder3D-style orthographic views.

Public API: ReconstructConfig, Reconstruction, reconstruct(drawing, cfg),
reconstruct_multiview(views, cfg), View, WONDER3D_AZIMUTHS_DEG.
"""

from rig2wave.reconstruct.config import ReconstructConfig
from rig2wave.reconstruct.multiview import WONDER3D_AZIMUTHS_DEG, View, reconstruct_multiview
from rig2wave.reconstruct.single_view import Reconstruction, framing_from_mask, reconstruct

__all__ = ["ReconstructConfig", "Reconstruction", "reconstruct", "framing_from_mask", "reconstruct_multiview",
           "View", "WONDER3D_AZIMUTHS_DEG"]
