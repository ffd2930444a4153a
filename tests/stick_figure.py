"""The 1.7 m A-pose stick figure shared by the synthetic test characters (tests/render, tests/dynamics)."""

#: Rest joint positions (metres) of a 1.7 m stick figure in an A-pose.
REST = {
    "hips": (0, 0.95, 0), "spine": (0, 1.1, 0), "chest": (0, 1.3, 0), "neck": (0, 1.45, 0),
    "head": (0, 1.52, 0), "head_top": (0, 1.7, 0), "nose": (0, 1.58, 0.1), "right_eye": (-0.04, 1.62, 0.08),
    "left_eye": (0.04, 1.62, 0.08), "right_ear": (-0.09, 1.6, 0), "left_ear": (0.09, 1.6, 0),
    "right_shoulder": (-0.05, 1.4, 0), "right_arm": (-0.18, 1.4, 0), "right_forearm": (-0.35, 1.2, 0),
    "right_hand": (-0.5, 1.0, 0), "left_shoulder": (0.05, 1.4, 0), "left_arm": (0.18, 1.4, 0),
    "left_forearm": (0.35, 1.2, 0), "left_hand": (0.5, 1.0, 0), "right_up_leg": (-0.1, 0.92, 0),
    "right_leg": (-0.12, 0.5, 0), "right_foot": (-0.13, 0.06, 0), "left_up_leg": (0.1, 0.92, 0),
    "left_leg": (0.12, 0.5, 0), "left_foot": (0.13, 0.06, 0),
}
