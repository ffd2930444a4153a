"""Bone names for exported rigs: rig2wave's canonical names, or the names Mixamo / Unity Humanoid
auto-mappers recognise (``mixamorig:Hips`` ...).

Extra limbs keep their copy number (``right_arm_2`` -> ``mixamorig:RightArm_2``); free joints (tails)
keep their names; face points become ``mixamorig:Nose`` / ``LeftEye`` ... (Unity maps the eyes).
"""

from __future__ import annotations

import re

#: choices of --bone-names
BONE_NAME_STYLES = ("rig2wave", "mixamo")
#: canonical joint -> Mixamo bone name (without the "mixamorig:" prefix)
MIXAMO = {
    "hips": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck", "head": "Head", "head_top": "HeadTop_End",
    "nose": "Nose", "right_eye": "RightEye", "left_eye": "LeftEye", "right_ear": "RightEar", "left_ear": "LeftEar",
    **{f"{s}_{c}": f"{S}{m}" for s, S in (("right", "Right"), ("left", "Left"))
       for c, m in (("shoulder", "Shoulder"), ("arm", "Arm"), ("forearm", "ForeArm"), ("hand", "Hand"),
                    ("up_leg", "UpLeg"), ("leg", "Leg"), ("foot", "Foot"))},
}
_COPY = re.compile(r"^(?P<base>[a-z_]+?)_(?P<k>\d+)$")


def bone_names(names: list[str], style: str = "rig2wave") -> list[str]:
    """Exported names of joints ``names`` in ``style`` (one of BONE_NAME_STYLES); unique and in order."""
    if style not in BONE_NAME_STYLES:
        raise ValueError(f"bone name style {style!r}; use one of {', '.join(BONE_NAME_STYLES)}")
    if style == "rig2wave":
        return list(names)
    out = []
    for n in names:
        m = _COPY.match(n)
        if n in MIXAMO:
            out.append(f"mixamorig:{MIXAMO[n]}")
        elif m and m.group("base") in MIXAMO:
            out.append(f"mixamorig:{MIXAMO[m.group('base')]}_{m.group('k')}")
        else:
            out.append(n)
    seen: dict[str, int] = {}
    for i, n in enumerate(out):  # a free joint named like a Mixamo bone stays distinct
        if n in seen:
            out[i] = f"{n}_{i}"
        seen[out[i]] = i
    return out
