"""rig2wave: one hand-drawn character + one 3D motion -> a natural animation.

The geometric half (drawing, reconstruct, rig, motion, render, dynamics) imports
without torch; the diffusion and training halves need the ``[diffusion]`` extra.
"""

__version__ = "0.1.0"
FORMAT_VERSION = 1

__all__ = ["__version__", "FORMAT_VERSION"]
