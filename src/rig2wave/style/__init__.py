"""Drawing-style rendering: contour lines from the geometry in the drawing's line colour and width."""

from rig2wave.style.stylize import StyleConfig, edge_map, stylize

__all__ = ["StyleConfig", "stylize", "edge_map"]
