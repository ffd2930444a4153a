"""Drawing-style rendering: contour lines from the geometry in the drawing's line colour and width."""

from rig2wave.drawing.contours import interior_lines
from rig2wave.style.stylize import STYLE_BUFFERS, StyleConfig, edge_map, stylize

__all__ = ["STYLE_BUFFERS", "StyleConfig", "stylize", "edge_map", "interior_lines"]
