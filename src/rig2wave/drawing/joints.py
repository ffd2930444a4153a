"""2D joints of a drawing (compatibility module): the names that used to live here, re-exported from

* :mod:`rig2wave.drawing.char_cfg` — AnimatedDrawings ``char_cfg.yaml`` reading and writing, extra limbs;
* :mod:`rig2wave.drawing.ad_canonical` — AnimatedDrawings <-> canonical joint conversion;
* :mod:`rig2wave.drawing.detect_joints` — automatic detection from the silhouette;
* :mod:`rig2wave.drawing.joint_metrics` — the PCK metric.
"""

from rig2wave.drawing.ad_canonical import (AD_JOINTS, AD_LIMB_CHILD, AD_TO_CANONICAL, ad_to_canonical,
                                           canonical_to_ad, find_eyes)
from rig2wave.drawing.char_cfg import (EXTRA_JOINTS_MODES, SNAP_PX, extend_limbs, extra_limb_names, read_char_cfg,
                                       write_char_cfg)
from rig2wave.drawing.detect_joints import (AUTO_HEIGHT_PX, CROTCH_RAISE, SHOULDER_WIDENING, auto_ad_joints,
                                            auto_joints)
from rig2wave.drawing.joint_metrics import pck

__all__ = ["AD_JOINTS", "AD_LIMB_CHILD", "AD_TO_CANONICAL", "ad_to_canonical", "canonical_to_ad", "find_eyes",
           "EXTRA_JOINTS_MODES", "SNAP_PX", "extend_limbs", "extra_limb_names", "read_char_cfg", "write_char_cfg",
           "AUTO_HEIGHT_PX", "CROTCH_RAISE", "SHOULDER_WIDENING", "auto_ad_joints", "auto_joints", "pck"]
