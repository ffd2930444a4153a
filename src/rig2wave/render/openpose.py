"""OpenPose-18 pose images, drawn as UniAnimate / the paper's code draw them (paper-code-notes §1.7).

* Keypoints (order): 0 nose, 1 neck, 2 R-shoulder, 3 R-elbow, 4 R-wrist, 5 L-shoulder, 6 L-elbow,
  7 L-wrist, 8 R-hip, 9 R-knee, 10 R-ankle, 11 L-hip, 12 L-knee, 13 L-ankle, 14 R-eye, 15 L-eye,
  16 R-ear, 17 L-ear — taken from the canonical skeleton (:data:`OPENPOSE_JOINTS`); the face points are
  children of ``head``, so forward kinematics moves them rigidly with the head.
* 17 limbs (:data:`LIMBS`, the two ear-shoulder links of full OpenPose dropped); limb i and joint i use
  palette entry i (:data:`PALETTE`, nominal RGB).
* Limbs: filled ellipse polygons (``cv2.ellipse2Poly``, half-length = length / 2, half-width
  ``stickwidth`` = 4, 1-degree steps) drawn far-to-near (descending camera depth of the limb's mean
  endpoint depth, stable), then the whole canvas x 0.6; joints: filled circles of radius 4 at full
  intensity, also far-to-near.
* Channel order: ``"unianimate"`` (default) stores the image with red and blue swapped relative to the
  nominal palette, as UniAnimate's training poses are stored (the model was trained on it);
  ``"rgb"`` stores the nominal palette.
"""

from __future__ import annotations

import numpy as np

#: OpenPose-18 index -> canonical joint name (rig2wave.domain.CANONICAL_JOINTS).
OPENPOSE_JOINTS: tuple[str, ...] = (
    "nose", "neck", "right_arm", "right_forearm", "right_hand", "left_arm", "left_forearm", "left_hand",
    "right_up_leg", "right_leg", "right_foot", "left_up_leg", "left_leg", "left_foot",
    "right_eye", "left_eye", "right_ear", "left_ear",
)

#: 17 limbs as 0-based keypoint pairs.
LIMBS: tuple[tuple[int, int], ...] = (
    (1, 2), (1, 5), (2, 3), (3, 4), (5, 6), (6, 7), (1, 8), (8, 9), (9, 10), (1, 11), (11, 12),
    (12, 13), (1, 0), (0, 14), (14, 16), (0, 15), (15, 17),
)

#: The standard 18-colour OpenPose palette, nominal RGB.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (255, 0, 0), (255, 85, 0), (255, 170, 0), (255, 255, 0), (170, 255, 0), (85, 255, 0), (0, 255, 0),
    (0, 255, 85), (0, 255, 170), (0, 255, 255), (0, 170, 255), (0, 85, 255), (0, 0, 255), (85, 0, 255),
    (170, 0, 255), (255, 0, 255), (255, 0, 170), (255, 0, 85),
)

#: Stored channel order -> permutation applied to the nominal RGB canvas.
CHANNEL_ORDERS = {"unianimate": (2, 1, 0), "rgb": (0, 1, 2)}

STICKWIDTH = 4
JOINT_RADIUS = 4
LIMB_INTENSITY = 0.6
_LIMB_LUT = (np.arange(256) * LIMB_INTENSITY).astype(np.uint8)


#: OpenPose indices of the face points (nose, eyes, ears).
FACE_POINTS = (0, 14, 15, 16, 17)
#: A face point farther from the camera than the head joint by more than this (metres) is hidden
#: behind the head, as a keypoint detector would miss it (back and side views).
FACE_OCCLUSION_M = 0.02


def keypoints_from_world(skeleton_names: list[str], joint_positions: np.ndarray, camera, frame: int = 0,
                         hide_occluded_face: bool = True):
    """Project the 3D joints of one frame. joint_positions (J, 3) world metres ->
    keypoints (18, 2) float32 pixels, depth (18,) float32 metres, valid (18,) bool: False where the
    skeleton lacks the joint, and (``hide_occluded_face``) for face points behind the head joint
    (depth > head depth + FACE_OCCLUSION_M: the face seen from behind, the far ear from the side)."""
    idx = [skeleton_names.index(n) if n in skeleton_names else -1 for n in OPENPOSE_JOINTS]
    valid = np.array([i >= 0 for i in idx])
    pts = np.zeros((18, 3), np.float32)
    pts[valid] = np.asarray(joint_positions, np.float32)[[i for i in idx if i >= 0]]
    kp, depth = camera.project(pts, frame)
    if hide_occluded_face and "head" in skeleton_names:
        _, head_depth = camera.project(np.asarray(joint_positions)[skeleton_names.index("head")][None], frame)
        face = np.array(FACE_POINTS)
        valid[face] &= depth[face] <= head_depth[0] + FACE_OCCLUSION_M
    return kp, depth, valid


def draw_openpose(keypoints: np.ndarray, depth: np.ndarray, valid: np.ndarray, size: tuple[int, int],
                  channel_order: str = "unianimate", stickwidth: int = STICKWIDTH,
                  radius: int = JOINT_RADIUS) -> np.ndarray:
    """One OpenPose-18 image. keypoints (18, 2) pixel (x, y); depth (18,) camera distance (larger =
    farther; drawn first); valid (18,) bool; size (W, H) -> (H, W, 3) uint8 in ``channel_order``."""
    import cv2

    if channel_order not in CHANNEL_ORDERS:
        raise ValueError(f"channel_order {channel_order!r}; choose one of {sorted(CHANNEL_ORDERS)}")
    W, H = size
    kp = np.asarray(keypoints, np.float64)
    depth = np.asarray(depth, np.float64)
    valid = np.asarray(valid, bool) & np.isfinite(kp).all(1)
    canvas = np.zeros((H, W, 3), np.uint8)
    limbs = [i for i, (a, b) in enumerate(LIMBS) if valid[a] and valid[b]]
    limb_depth = np.array([(depth[LIMBS[i][0]] + depth[LIMBS[i][1]]) / 2 for i in limbs])
    for i in np.asarray(limbs, int)[np.argsort(-limb_depth, kind="stable")] if limbs else []:
        a, b = LIMBS[i]
        (xa, ya), (xb, yb) = kp[a], kp[b]
        length = float(np.hypot(xa - xb, ya - yb))
        angle = float(np.degrees(np.arctan2(ya - yb, xa - xb)))
        poly = cv2.ellipse2Poly((int((xa + xb) / 2), int((ya + yb) / 2)), (int(length / 2), stickwidth),
                                int(angle), 0, 360, 1)
        cv2.fillConvexPoly(canvas, poly, PALETTE[i])
    canvas = cv2.LUT(canvas, _LIMB_LUT)  # == (canvas * 0.6).astype(uint8), as a table look-up
    joints = np.nonzero(valid)[0]
    for i in joints[np.argsort(-depth[joints], kind="stable")]:
        cv2.circle(canvas, (int(kp[i, 0]), int(kp[i, 1])), radius, PALETTE[i], thickness=-1)
    # the two orders of CHANNEL_ORDERS: identity, or the R/B swap (cv2 avoids numpy's gather)
    return cv2.cvtColor(canvas, cv2.COLOR_RGB2BGR) if CHANNEL_ORDERS[channel_order] == (2, 1, 0) else canvas
