"""Deformation and headless rendering: skinning, cameras, the rasterizer, OpenPose-18 poses,
guidance sequences and video files. Imports without torch; moderngl is loaded lazily."""
