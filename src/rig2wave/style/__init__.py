"""Drawing-style rendering: contour lines from the geometry in the drawing's line colour and width."""

from rig2wave.drawing.contours import interior_lines
from rig2wave.style.stylize import GPU_STYLE_BUFFERS, STYLE_BUFFERS, StyleConfig, edge_map, edge_params, stylize

__all__ = ["STYLE_BUFFERS", "GPU_STYLE_BUFFERS", "StyleConfig", "stylize", "edge_map", "edge_params", "interior_lines"]
