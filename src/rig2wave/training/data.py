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

from collections import OrderedDict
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
    """num_frames: frames per sample (a clip shorter than the span holds its last frame);
    frame_stride: take every n-th frame (the released code samples every 2nd)."""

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


def check_consistent(root: Path, rec: dict[str, Any]) -> None:
    """The manifest record agrees with its clip folder: as many frames (listed and on disk) as
    ``num_frames`` and, when the record has a size, frames of that size (first frame checked)."""
    clip = root / rec["path"]
    listed = [k for k in rec["files"] if Path(k).parent == Path(rec["path"]) / "frames"]
    on_disk = sorted((clip / "frames").glob("*.png"))
    n = int(rec["num_frames"])
    if not (len(listed) == len(on_disk) == n):
        raise InputError(f"the manifest does not match clip '{rec['clip']}': num_frames {n}, {len(listed)} frames "
                         f"listed, {len(on_disk)} in {clip / 'frames'}; rebuild the manifest with "
                         f"'rig2wave dataset merge {root}' (or rebuild the clip)")
    if rec.get("size") and on_disk:
        from PIL import Image, UnidentifiedImageError

        try:
            with Image.open(on_disk[0]) as im:
                wh = list(im.size)
        except (OSError, UnidentifiedImageError) as exc:
            raise InputError(f"dataset clip '{rec['clip']}' is corrupt: '{on_disk[0]}' cannot be read ({exc}); "
                             f"delete {clip} and rebuild it with 'rig2wave dataset build'") from None
        if wh != list(rec["size"]):
            raise InputError(f"the manifest says clip '{rec['clip']}' is {rec['size'][0]}x{rec['size'][1]} but "
                             f"'{on_disk[0]}' is {wh[0]}x{wh[1]}; rebuild the manifest with "
                             f"'rig2wave dataset merge {root}'")


def _frame_names(folder: Path) -> list[str]:
    names = sorted(p.name for p in folder.glob("*.png"))
    if not names:
        raise InputError(f"dataset folder '{folder}' holds no PNG frames; the clip is incomplete: rebuild it")
    return names


class ClipDataset:
    """Clips of one split of a dataset folder; ``sample(i, rng)`` draws one augmented sample.

    verify: "exists" (every file of the manifest is there), "checksums" (and matches its sha256) or
    "none"; the manifest must also agree with the clip folders (frame counts, frame size), else an
    InputError names the clip and the fix. Decoded clips are kept in memory (least recently used
    first out) up to ``cache_mb`` megabytes, so a clip's PNGs are read once, not once per step.
    """

    def __init__(self, root: str | Path, split: str, cfg: DataConfig = DataConfig(), verify: str | bool = "exists",
                 cache_mb: float = 1024.0):
        self.root = Path(root)
        self.cfg = cfg
        self.split = split
        self.records = [r for r in read_manifest(self.root) if r["split"] == split]
        if not self.records:
            raise InputError(f"dataset '{root}' has no clips in split '{split}'; add characters or change "
                             f"the eval fraction when building it")
        verify = {True: "exists", False: "none"}.get(verify, verify)
        if verify not in ("exists", "checksums", "none"):
            raise InputError(f"ClipDataset verify = {verify!r}; use 'exists', 'checksums' or 'none'")
        if verify != "none":
            for rec in self.records:
                verify_record(self.root, rec, full=verify == "checksums")
                check_consistent(self.root, rec)
        self.cache_bytes = int(cache_mb * 2**20)
        self._cache: OrderedDict[str, dict[str, np.ndarray]] = OrderedDict()

    def __len__(self) -> int:
        return len(self.records)

    def _load(self, rec: dict[str, Any], names: list[str]) -> dict[str, np.ndarray]:
        """Frames ``names`` of a clip: gt, coarse, pose (n, H, W, 3) uint8; sil, sdi (n, H, W) bool; refs."""
        clip = self.root / rec["path"]
        try:
            arrays = {
                "gt": np.stack([_read_rgb(clip / "frames" / n) for n in names]),
                "coarse": np.stack([_read_rgb(clip / "guidance" / "coarse" / n) for n in names]),
                "pose": np.stack([_read_rgb(clip / "guidance" / "pose" / n) for n in names]),
                "sil": np.stack([_read_gray(clip / "guidance" / "silhouette" / n) for n in names]),
                "sdi": np.stack([_read_gray(clip / "guidance" / "mask" / n) for n in names]),
                "ref_image": _read_rgb(clip / "guidance" / "ref" / "image.png"),
                "ref_pose": _read_rgb(clip / "guidance" / "ref" / "pose.png"),
            }
        except (InputError, ValueError) as exc:
            raise InputError(f"dataset clip '{rec['clip']}' is corrupt: {exc}; delete {clip} and rebuild it with "
                             f"'rig2wave dataset build' (finished clips are skipped)") from None
        shapes = {arrays[k].shape[1:3] for k in ("gt", "coarse", "pose", "sil", "sdi")}
        if len(shapes) != 1:
            raise InputError(f"dataset clip '{rec['clip']}' has frames of different sizes {sorted(shapes)}; rebuild it")
        return arrays

    def _clip(self, rec: dict[str, Any], pick) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """(arrays, frame indices into them) for the frames ``pick(n_frames)`` chooses: the whole clip
        from the cache (loaded once) when it fits in ``cache_mb``, else only the picked frames."""
        key = rec["clip"]
        if key in self._cache:
            self._cache.move_to_end(key)
            arrays = self._cache[key]
            return arrays, pick(len(arrays["gt"]))
        names = _frame_names(self.root / rec["path"] / "frames")
        idx = pick(len(names))
        W, H = rec.get("size") or (0, 0)
        if len(names) * W * H * 11 > self.cache_bytes or not W:  # 3 RGB + 2 mask bytes per pixel
            return self._load(rec, [names[i] for i in idx]), np.arange(len(idx))
        arrays = self._load(rec, names)
        self._cache[key] = arrays
        while sum(a.nbytes for v in self._cache.values() for a in v.values()) > self.cache_bytes:
            self._cache.popitem(last=False)
        return arrays, idx

    def sample(self, index: int, rng: np.random.Generator) -> dict[str, Any]:
        rec = self.records[index % len(self.records)]
        F, stride = self.cfg.num_frames, self.cfg.frame_stride
        span = (F - 1) * stride + 1

        def pick(n_frames: int) -> np.ndarray:
            if n_frames < span:  # short clip: hold the last frame (see DataConfig)
                return np.minimum(np.arange(F) * stride, n_frames - 1)
            start = int(rng.integers(0, n_frames - span + 1))
            return start + np.arange(F) * stride

        clip, idx = self._clip(rec, pick)
        gt, coarse, pose, sil, sdi = (clip[k][idx] for k in ("gt", "coarse", "pose", "sil", "sdi"))
        ref_image, ref_pose = clip["ref_image"], clip["ref_pose"]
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
