"""Training samples from a dataset folder (numpy only; the trainer turns them into tensors).

One sample = ``num_frames`` consecutive frames (every ``frame_stride``-th) of one clip, with one
random crop/rotation/flip shared by all frames (augment.py) and one training mask (masks.py):

    gt          (F, H, W, 3) uint8   stylised ground truth (clip frames/)
    coarse      (F, H, W, 3) uint8   coarse colour C (guidance/coarse)
    mask        (F, H, W)    bool    training mask M (1 = regenerate, background included)
    pose        (F, H, W, 3) uint8   pose images P_1..F (guidance/pose)
    ref_image   (H, W, 3)    uint8   reference I_ref with contours (guidance/ref/image.png)
    ref_pose    (H, W, 3)    uint8   reference pose P_ref (guidance/ref/pose.png)

(H, W) is the model size from AugmentConfig.size = (W, H). The reference is resized, not
cropped: at inference it is the drawing itself, in its own framing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rig2wave.errors import InputError
from rig2wave.training.augment import AugmentConfig, apply_transform, sample_transform
from rig2wave.training.manifest import read_manifest, verify_record
from rig2wave.training.masks import MaskConfig, sample_mask


@dataclass
class DataConfig:
    num_frames: int = 16
    frame_stride: int = 1
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    masks: MaskConfig = field(default_factory=MaskConfig)

    def validate(self) -> None:
        from rig2wave.config import check_range

        check_range("data", "num_frames", self.num_frames, 1, 256)
        check_range("data", "frame_stride", self.frame_stride, 1, 16)


def _read_rgb(path: Path) -> np.ndarray:
    from rig2wave.io.files import read_image

    img = read_image(path, what="dataset frame")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.shape[2] == 4:  # composite on white
        a = img[..., 3:4].astype(np.float32) / 255.0
        img = (img[..., :3] * a + 255.0 * (1 - a)).round().astype(np.uint8)
    return img


def _read_gray(path: Path) -> np.ndarray:
    from rig2wave.io.files import read_image

    img = read_image(path, mode="L", what="dataset mask")
    return img > 127


def _frame_names(folder: Path) -> list[str]:
    names = sorted(p.name for p in folder.glob("*.png"))
    if not names:
        raise InputError(f"dataset folder '{folder}' holds no PNG frames; the clip is incomplete: rebuild it")
    return names


class ClipDataset:
    """Clips of one split of a dataset folder; ``sample(i, rng)`` draws one augmented sample."""

    def __init__(self, root: str | Path, split: str, cfg: DataConfig = DataConfig(), verify: bool = True):
        self.root = Path(root)
        self.cfg = cfg
        self.records = [r for r in read_manifest(self.root) if r["split"] == split]
        if not self.records:
            raise InputError(f"dataset '{root}' has no clips in split '{split}'; add characters or change "
                             f"the eval fraction when building it")
        if verify:
            for rec in self.records:
                verify_record(self.root, rec)

    def __len__(self) -> int:
        return len(self.records)

    def sample(self, index: int, rng: np.random.Generator) -> dict[str, Any]:
        rec = self.records[index % len(self.records)]
        clip = self.root / rec["path"]
        names = _frame_names(clip / "frames")
        F, stride = self.cfg.num_frames, self.cfg.frame_stride
        span = (F - 1) * stride + 1
        if len(names) < span:  # short clip: hold the last frame (stated, not silent: see docstring of DataConfig)
            idx = np.minimum(np.arange(F) * stride, len(names) - 1)
        else:
            start = int(rng.integers(0, len(names) - span + 1))
            idx = start + np.arange(F) * stride
        picked = [names[i] for i in idx]
        try:
            gt = np.stack([_read_rgb(clip / "frames" / n) for n in picked])
            coarse = np.stack([_read_rgb(clip / "guidance" / "coarse" / n) for n in picked])
            pose = np.stack([_read_rgb(clip / "guidance" / "pose" / n) for n in picked])
            sil = np.stack([_read_gray(clip / "guidance" / "silhouette" / n) for n in picked])
            sdi = np.stack([_read_gray(clip / "guidance" / "mask" / n) for n in picked])
            ref_image = _read_rgb(clip / "guidance" / "ref" / "image.png")
            ref_pose = _read_rgb(clip / "guidance" / "ref" / "pose.png")
        except InputError as exc:
            raise InputError(f"dataset clip '{rec['clip']}' is corrupt: {exc}") from None
        shapes = {a.shape[1:3] for a in (gt, coarse, pose, sil, sdi)}
        if len(shapes) != 1:
            raise InputError(f"dataset clip '{rec['clip']}' has frames of different sizes {sorted(shapes)}; rebuild it")
        mask, kind = sample_mask(sil, sdi, rng, self.cfg.masks)
        tf = sample_transform(gt.shape[1:3], rng, self.cfg.augment)
        aug = self.cfg.augment
        W, H = aug.size
        return {
            "clip": rec["clip"],
            "mask_kind": kind,
            "gt": apply_transform(gt, tf, aug, "image"),
            "coarse": apply_transform(coarse, tf, aug, "image"),
            "pose": apply_transform(pose, tf, aug, "pose"),
            # outside the warped frame there is no character: regenerate (as background)
            "mask": apply_transform(mask, tf, aug, "mask") | ~apply_transform(np.ones_like(mask), tf, aug, "mask"),
            "ref_image": cv2.resize(ref_image, (W, H), interpolation=cv2.INTER_AREA),
            "ref_pose": cv2.resize(ref_pose, (W, H), interpolation=cv2.INTER_LINEAR),
        }
