"""Drawing stage: foreground, contour-free image I_nc, line style and 2D joints -> ``domain.Drawing``."""

from rig2wave.drawing.contours import detect_contours, line_style, remove_contours
from rig2wave.drawing.foreground import check_mask, segment_paper
from rig2wave.drawing.ad_canonical import AD_JOINTS, ad_to_canonical, canonical_to_ad
from rig2wave.drawing.char_cfg import read_char_cfg, write_char_cfg
from rig2wave.drawing.detect_joints import auto_joints
from rig2wave.drawing.prepare import DrawingConfig, prepare_drawing
from rig2wave.drawing.preview import drawing_preview

__all__ = ["DrawingConfig", "prepare_drawing", "read_char_cfg", "auto_joints", "ad_to_canonical",
           "canonical_to_ad", "write_char_cfg", "AD_JOINTS", "segment_paper", "check_mask",
           "detect_contours", "remove_contours", "line_style", "drawing_preview"]
