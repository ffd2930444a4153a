"""What the web app does for one browser session, without any web library (testable on its own).

:class:`Workspace` owns one session's work folder and the state that can be re-used between runs:

* ``set_drawing`` checks an upload (bytes, image size) and prepares it (foreground, I_nc, joints);
* ``build`` turns the page's edits (mask, joints, hair and SDI masks) into a character, re-using what
  is still valid: the reconstruction is kept when the drawing, silhouette, hair masks and the joints
  it depends on (head, head top, ears, shoulders: rig2wave.reconstruct uses them for Hair Layering
  Modeling and the back texture) are unchanged, so moving an elbow, hand, knee, foot or the hips only
  re-lifts the skeleton and the skin weights; changed SDI masks only re-project sdi_weight; nothing
  changed: nothing is redone;
* ``animate`` animates the current character (no rebuild for a new motion, size, fps or preset);
* ``edit`` propagates a repainted reference to the last animation (rig2wave.edit).

Every user-facing failure is a Rig2WaveError with a one-line message; the web layer shows it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import shutil
import threading
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rig2wave.errors import InputError, Rig2WaveError

#: Joints whose position shapes the reconstruction (HLM body completion, head region, chin row).
RECONSTRUCTION_JOINTS = ("head", "head_top", "left_ear", "right_ear", "right_arm", "left_arm")

#: Mask layers the page paints (255 = set), in the drawing's pixels.
LAYERS = ("mask", "hair_front", "sdi_front", "sdi_back")

#: Files of an animation the page offers for download -> (path in the animation folder, MIME type).
DOWNLOADS = {"video.mp4": "video/mp4", "video.gif": "image/gif", "character.glb": "model/gltf-binary",
             "guidance.zip": "application/zip", "character.zip": "application/zip"}

#: Dynamics choices of the page: preset name, or "off".
DYNAMICS = ("soft", "bouncy", "stiff", "off")


@dataclass
class Limits:
    """max_upload_bytes: largest accepted upload; max_side_px: largest drawing side; max_frames:
    longest clip the app renders; max_size_px: largest output side."""

    max_upload_bytes: int = 16 * 1024 * 1024
    max_side_px: int = 2048
    max_frames: int = 600
    max_size_px: int = 1024


def _digest(*arrays: Any) -> str:
    h = hashlib.sha256()
    for a in arrays:
        if a is None:
            h.update(b"-")
        else:
            a = np.ascontiguousarray(a)
            h.update(str((a.shape, a.dtype.str)).encode())
            h.update(a.tobytes())
    return h.hexdigest()


def decode_image(data: bytes, limits: Limits, what: str = "upload") -> np.ndarray:
    """Bytes of a PNG/JPEG/WebP upload -> uint8 (H, W, C) array; InputError for anything else."""
    from PIL import Image, UnidentifiedImageError

    if not data:
        raise InputError(f"the {what} is empty; choose a PNG or JPEG drawing")
    if len(data) > limits.max_upload_bytes:
        raise InputError(f"the {what} is {len(data) / 1e6:.1f} MB, more than the limit of "
                         f"{limits.max_upload_bytes / 1e6:.0f} MB; save the drawing smaller")
    try:
        with Image.open(io.BytesIO(data)) as im:
            w, h = im.size
            if max(w, h) > limits.max_side_px:
                raise InputError(f"the {what} is {w}x{h} pixels; the largest side accepted is {limits.max_side_px} "
                                 f"pixels: scale the drawing down")
            if min(w, h) < 32:
                raise InputError(f"the {what} is {w}x{h} pixels; give a drawing at least 32 pixels on each side")
            im.load()
            im = im.convert("RGBA") if im.mode in ("RGBA", "LA", "P", "PA") else im.convert("RGB")
            return np.asarray(im).copy()
    except InputError:
        raise
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        raise InputError(f"the {what} is not a readable image ({type(exc).__name__}); choose a PNG or JPEG "
                         f"file") from None


def decode_mask(data: bytes, shape: tuple[int, int], what: str, limits: Limits) -> np.ndarray:
    """A painted layer sent by the page (PNG bytes, alpha or grey > 127 = set) -> (H, W) bool."""
    img = decode_image(data, dataclasses.replace(limits, max_side_px=max(limits.max_side_px, *shape)), what)
    if img.shape[:2] != tuple(shape):
        raise InputError(f"the {what} is {img.shape[1]}x{img.shape[0]} pixels, the drawing {shape[1]}x{shape[0]}")
    return (img[..., 3] if img.ndim == 3 and img.shape[2] == 4 else img[..., 0] if img.ndim == 3 else img) > 127


@dataclass
class Progress:
    """The state of the session's one background job, read by the page while it runs."""

    state: str = "idle"  # idle | running | done | error
    kind: str = ""
    stage: str = ""
    n: int = 0
    total: int = 0
    message: str = ""
    started: float = 0.0
    result: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("state", "kind", "stage", "n", "total", "message", "result")}


class Workspace:
    """One browser session: a private work folder and the re-usable state (see the module doc)."""

    def __init__(self, folder: Path, limits: Limits | None = None, reconstruct_cfg=None) -> None:
        from rig2wave.reconstruct import ReconstructConfig

        self.reconstruct_cfg = reconstruct_cfg or ReconstructConfig()
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.limits = limits or Limits()
        self.touched = time.time()
        self.lock = threading.Lock()
        self.progress = Progress()
        self.drawing_rgba: np.ndarray | None = None
        self.example = False
        self.prepared = None  # the automatic Drawing of the upload
        self.character = None
        self.keys: dict[str, str] = {}
        self._rec = None  # (key, Reconstruction)
        self._prep = None  # (key, prepared Drawing)
        self.anim_dir: Path | None = None
        self.motion_bvh: Path | None = None
        self.runs = 0
        self.reused: list[str] = []

    # ------------------------------------------------------------------ drawing
    def set_drawing(self, data: bytes | None, example: bool = False) -> dict:
        """Take an upload (or the bundled example) and prepare it; returns what the page shows."""
        from rig2wave.drawing.ad_canonical import canonical_to_ad

        from rig2wave.drawing import DrawingConfig, prepare_drawing
        from rig2wave.io.files import write_image

        if example:
            from rig2wave.assets import example_paths

            p = example_paths()
            rgba = np.asarray(__import__("PIL.Image", fromlist=["Image"]).open(p["drawing"]).convert("RGBA")).copy()
            cfg = DrawingConfig(image=str(p["drawing"]), joints=str(p["joints"]), hair_front=str(p["hair_front"]),
                                sdi_front=str(p["sdi_front"]), sdi_back=str(p["sdi_back"]))
        else:
            rgba = decode_image(data or b"", self.limits)
            cfg = None
        self._reset()
        path = self.folder / "drawing.png"
        write_image(path, rgba)
        if cfg is None:
            cfg = DrawingConfig(image=str(path))
        try:
            d = prepare_drawing(cfg)
        except Rig2WaveError as exc:
            raise InputError(f"{exc}".replace(str(path), "the drawing")) from None
        self.drawing_rgba, self.example, self.prepared = rgba, example, d
        for name in ("image_nc",):
            write_image(self.folder / f"{name}.png", getattr(d, name))
        write_image(self.folder / "image.png", d.image)
        H, W = d.mask.shape
        ad = canonical_to_ad(d.joints2d)
        from rig2wave.drawing.ad_canonical import AD_JOINTS

        return {"width": W, "height": H, "joints": {n: [float(v[0]), float(v[1])] for n, v in ad.items()},
                "parents": AD_JOINTS, "example": example,
                "layers": {k: getattr(d, k) is not None for k in LAYERS}, "mask_source": d.meta.get("mask_source")}

    def layer_png(self, name: str) -> bytes:
        """The prepared layer (mask, hair_front, sdi_front, sdi_back) as a grey PNG (255 = set)."""
        from PIL import Image

        d = self._need_drawing()
        if name not in LAYERS:
            raise InputError(f"unknown layer {name!r}")
        a = getattr(d, name)
        a = np.zeros(d.mask.shape, bool) if a is None else np.asarray(a, bool)
        buf = io.BytesIO()
        Image.fromarray(a.astype(np.uint8) * 255).save(buf, format="PNG")
        return buf.getvalue()

    def _need_drawing(self):
        if self.prepared is None:
            raise InputError("no drawing yet: upload a drawing or take the bundled example first")
        return self.prepared

    def _reset(self) -> None:
        self.prepared = self.character = None
        self.keys, self._rec, self._prep, self.anim_dir = {}, None, None, None
        for p in ("character", "turntable.png", "animation", "edited"):
            q = self.folder / p
            if q.is_dir():
                shutil.rmtree(q, ignore_errors=True)
            elif q.exists():
                q.unlink()

    # ------------------------------------------------------------------ BVH
    def set_bvh(self, data: bytes) -> dict:
        """Take an uploaded BVH; refused with a message when it is too large or does not parse."""
        from rig2wave.io.files import write_bytes
        from rig2wave.motion import load_source

        if not data:
            raise InputError("the BVH upload is empty")
        if len(data) > self.limits.max_upload_bytes:
            raise InputError(f"the BVH is {len(data) / 1e6:.1f} MB, more than {self.limits.max_upload_bytes / 1e6:.0f} MB")
        path = self.folder / "motion.bvh"
        write_bytes(path, data)
        try:
            s = load_source(path)
        except Rig2WaveError as exc:
            path.unlink()
            self.motion_bvh = None
            raise InputError(str(exc).replace(str(path), "the uploaded BVH")) from None
        except Exception as exc:  # noqa: BLE001 - a hostile file must still give a message
            path.unlink()
            self.motion_bvh = None
            raise InputError(f"the uploaded BVH cannot be read ({type(exc).__name__}); export it again") from None
        self.motion_bvh = path
        return {"frames": int(s.num_frames), "fps": float(s.fps), "seconds": round(float(s.duration_s), 2)}

    # ------------------------------------------------------------------ build
    def build(self, joints_ad: dict[str, list[float]] | None, layers: dict[str, bytes | None],
              on_stage: Callable[[str], None] = lambda s: None) -> dict:
        """The character from the page's edits; re-uses the reconstruction when it can (module doc)."""
        from rig2wave.build import BuildConfig, versions
        from rig2wave.config import to_dict
        from rig2wave.domain import Character
        from rig2wave.drawing import DrawingConfig, prepare_drawing
        from rig2wave.drawing.ad_canonical import AD_JOINTS
        from rig2wave.io.files import write_image
        from rig2wave.reconstruct import reconstruct
        from rig2wave.reconstruct.texture import back_project_sdi
        from rig2wave.rig import RigConfig, compute_skin_weights, lift_skeleton

        d0 = self._need_drawing()
        shape = d0.mask.shape
        files: dict[str, str | None] = {}
        for name in LAYERS:
            data = layers.get(name)
            if data is None:
                files[name] = None if getattr(d0, name) is None else self._write_layer(name, getattr(d0, name))
                continue
            m = decode_mask(data, shape, f"{name.replace('_', ' ')} layer", self.limits)
            if name == "mask" and m.sum() < 64:
                raise InputError("the character mask is empty: paint the character with the mask brush")
            files[name] = self._write_layer(name, m) if (m.any() or name == "mask") else None
        joints_path = None
        if joints_ad:
            missing = sorted(set(AD_JOINTS) - set(joints_ad))
            if missing:
                raise InputError(f"joints missing: {', '.join(missing)}")
            ad = {}
            for n in AD_JOINTS:
                x, y = (float(v) for v in joints_ad[n])
                if not (np.isfinite(x) and np.isfinite(y) and 0 <= x < shape[1] and 0 <= y < shape[0]):
                    raise InputError(f"joint {n} at ({x:.0f}, {y:.0f}) is outside the drawing")
                ad[n] = np.array([x, y], np.float32)
            joints_path = self._write_ad_cfg(ad, shape)
        dcfg = DrawingConfig(image=str(self.folder / "drawing.png"), mask=files["mask"], joints=joints_path,
                             hair_front=files["hair_front"], sdi_front=files["sdi_front"], sdi_back=files["sdi_back"])
        cfg = BuildConfig(drawing=dcfg, reconstruct=self.reconstruct_cfg, rig=RigConfig())
        on_stage("drawing")
        # the prepared drawing (contours, I_nc) is kept while the image and its layers are unchanged
        key_prep = _digest(*[None if files[k] is None else np.frombuffer(Path(files[k]).read_bytes(), np.uint8)
                             for k in LAYERS])
        try:
            if self._prep is not None and self._prep[0] == key_prep and joints_path is not None:
                from rig2wave.drawing.char_cfg import read_char_cfg

                p = self._prep[1]
                d = dataclasses.replace(p, joints2d=read_char_cfg(
                    joints_path, p.mask.shape, mask=p.mask, hair=p.hair_front, snap_px=dcfg.snap_px,
                    extra_joints=dcfg.extra_joints, image=p.image))
            else:
                d = prepare_drawing(dcfg)
                self._prep = (key_prep, d)
        except Rig2WaveError as exc:
            raise InputError(self._clean(str(exc))) from None
        key_rec = _digest(d.image, d.mask, d.hair_front, d.hair_right,
                          np.array([d.joints2d.get(n, (np.nan, np.nan)) for n in RECONSTRUCTION_JOINTS], np.float32))
        key_sdi = _digest(d.sdi_front, d.sdi_back)
        key_rig = _digest(np.array([d.joints2d[n] for n in sorted(d.joints2d)], np.float32),
                          np.array(sorted(d.joints2d)))
        keys = {"reconstruct": key_rec, "sdi": key_sdi, "rig": key_rig}
        reused = []
        if self.character is not None and keys == self.keys:
            self.reused = ["everything"]
            return self._character_info()
        timings = {}
        t = time.perf_counter()
        if self._rec is not None and self._rec[0] == key_rec:
            rec = self._rec[1]
            reused.append("reconstruction")
        else:
            on_stage("reconstruct")
            rec = reconstruct(d, cfg.reconstruct)
            self._rec = (key_rec, rec)
        timings["reconstruct"] = time.perf_counter() - t
        sdi = rec.sdi_weight
        if "reconstruction" in reused and self.keys.get("sdi") != key_sdi:
            sdi = back_project_sdi(rec.mesh.vertices, rec.mesh.vertex_normals(), rec.framing,
                                   None if d.sdi_front is None else np.asarray(d.sdi_front, bool),
                                   None if d.sdi_back is None else np.asarray(d.sdi_back, bool),
                                   d.mask, cfg.reconstruct.sdi_dilate_px)
            rec = dataclasses.replace(rec, sdi_weight=sdi)
            self._rec = (key_rec, rec)
        elif "reconstruction" in reused:
            reused.append("sdi")
        if self.character is not None and "reconstruction" in reused and self.keys.get("rig") == key_rig:
            sk, sj, sw = self.character.skeleton, self.character.skin_joints, self.character.skin_weights
            reused.append("rig")
        else:
            on_stage("rig")
            t = time.perf_counter()
            sk = lift_skeleton(d.joints2d, rec.mesh, rec.framing)
            sj, sw = compute_skin_weights(rec.mesh, sk, cfg.rig)
            timings["rig"] = time.perf_counter() - t
        from rig2wave.reconstruct.texture import character_body_textures

        body = character_body_textures(d.image_nc, d, rec.mesh, sk.parents, sj, sw, rec.framing,
                                       cfg.reconstruct.texture_pad_px, image=np.asarray(d.image)[..., :3])
        self.character = Character(
            mesh=rec.mesh, skeleton=sk, skin_joints=sj, skin_weights=sw, texture_front=rec.texture_front,
            texture_back=rec.texture_back, framing=rec.framing, sdi_weight=rec.sdi_weight, drawing=d,
            texture_body_front=None if body is None else body[0], texture_body_back=None if body is None else body[1],
            config=to_dict(cfg), meta={"source": "rig2wave ui", "versions": versions(),
                                       "timings_s": {k: round(v, 4) for k, v in timings.items()}})
        self.keys, self.reused = keys, reused
        on_stage("saving")
        from rig2wave.build import save_character

        save_character(self.character, self.folder / "character")
        write_image(self.folder / "turntable.png", turntable(self.character))
        self.anim_dir = None
        return self._character_info()

    def _clean(self, msg: str) -> str:
        return msg.replace(str(self.folder) + "/", "").replace(str(self.folder), "the work folder")

    def _write_layer(self, name: str, m: np.ndarray) -> str:
        from rig2wave.io.files import write_image

        return str(write_image(self.folder / f"{name}.png", np.asarray(m, bool)))

    def _write_ad_cfg(self, ad: dict[str, np.ndarray], shape) -> str:
        import yaml

        from rig2wave.drawing.ad_canonical import AD_JOINTS
        from rig2wave.io.files import write_text

        skel = [{"loc": [int(round(float(ad[n][0]))), int(round(float(ad[n][1])))], "name": n, "parent": p}
                for n, p in AD_JOINTS.items()]
        return str(write_text(self.folder / "char_cfg.yaml", yaml.safe_dump(
            {"height": int(shape[0]), "skeleton": skel, "width": int(shape[1])}, sort_keys=True)))

    def _character_info(self) -> dict:
        c = self.character
        return {"vertices": int(c.mesh.num_vertices), "joints": int(c.skeleton.num_joints),
                "hair_vertices": int((c.mesh.part == 1).sum()), "reused": self.reused,
                "turntable": "turntable.png", "frames": TURNTABLE_VIEWS}

    # ------------------------------------------------------------------ animate
    def animate(self, motion: str, size: int, fps: float | None, dynamics: str, end: int | None) -> dict:
        """Animate the current character (never rebuilt here); writes OUT = work/animation."""
        from rig2wave.animate import AnimateConfig
        from rig2wave.config import validate
        from rig2wave.motion import list_motions

        if self.character is None:
            raise InputError("build the character first")
        if motion == "upload":
            if self.motion_bvh is None:
                raise InputError("no BVH uploaded: choose a file or a built-in motion")
            src: str = str(self.motion_bvh)
        elif motion in dict(list_motions()):
            src = motion
        else:
            raise InputError(f"unknown motion {motion!r}")
        if dynamics not in DYNAMICS:
            raise InputError(f"dynamics must be one of {', '.join(DYNAMICS)}")
        if not (64 <= int(size) <= self.limits.max_size_px):
            raise InputError(f"size must be 64..{self.limits.max_size_px} pixels")
        cfg = AnimateConfig(size=f"{int(size)}x{int(size)}", fps=fps, formats=("mp4", "gif"))
        cfg.motion.end = min(int(end), self.limits.max_frames) if end else self.limits.max_frames
        if dynamics == "off":
            cfg.dynamics.mode = "off"
        else:
            cfg.dynamics.preset = dynamics
        validate(cfg)
        import rig2wave

        out = self.folder / "animation"
        self.runs += 1
        try:  # the Python API, on the saved character folder (copied into OUT/character, not re-saved)
            anim = rig2wave.animate(self.folder / "character", src, out=out, config=cfg, progress=False, quiet=True)
        except Rig2WaveError as exc:
            raise InputError(self._clean(str(exc))) from None
        self.anim_dir = out
        return {"frames": int(anim.record["num_frames"]), "run": self.runs}

    def edit(self, data: bytes) -> dict:
        """Propagate a repainted reference (PNG bytes of the drawing's size) to the last animation."""
        from rig2wave.edit import edit_animation

        if self.anim_dir is None:
            raise InputError("animate first; an edit is propagated to the last animation")
        rgb = decode_image(data, self.limits, "edited drawing")
        from rig2wave.io.files import write_image

        path = write_image(self.folder / "edited_drawing.png", rgb[..., :3])
        out = self.folder / "edited"
        try:
            _, report = edit_animation(self.anim_dir, path, out)
        except Rig2WaveError as exc:
            raise InputError(self._clean(str(exc))) from None
        # the edited animation becomes the current one (downloads, further edits), its character the
        # session's character (a new motion keeps the edit), the edited drawing the session's drawing
        # (a later change of mask or joints rebuilds from it)
        from rig2wave.build import load_character

        cur = self.folder / "animation"
        shutil.rmtree(cur, ignore_errors=True)
        out.rename(cur)
        self.anim_dir = cur
        self.runs += 1
        self.character = load_character(cur / "character")
        shutil.rmtree(self.folder / "character", ignore_errors=True)
        shutil.copytree(cur / "character", self.folder / "character")
        rgba = self.drawing_rgba
        keep_alpha = rgba is not None and rgba.ndim == 3 and rgba.shape[2] == 4
        write_image(self.folder / "drawing.png", np.dstack([rgb[..., :3], rgba[..., 3]]) if keep_alpha else rgb[..., :3])
        write_image(self.folder / "image.png", self.character.drawing.image)
        self._prep = self._rec = None
        return {"report": report, "run": self.runs}

    # ------------------------------------------------------------------ files
    def download(self, name: str) -> tuple[Path, str]:
        """(file, MIME type) of a download; zips are made on demand inside the work folder."""
        if name not in DOWNLOADS:
            raise InputError(f"no such download {name!r}")
        if name == "character.zip":
            if self.character is None:
                raise InputError("build the character first")
            return zip_folder(self.folder / "character", self.folder / "character.zip"), DOWNLOADS[name]
        if self.anim_dir is None:
            raise InputError("animate first")
        if name == "guidance.zip":
            return zip_folder(self.anim_dir / "guidance", self.folder / "guidance.zip"), DOWNLOADS[name]
        return self.anim_dir / name, DOWNLOADS[name]


def zip_folder(folder: Path, dest: Path) -> Path:
    """``dest``: a deterministic zip of ``folder`` (sorted names, fixed timestamps, stored PNGs)."""
    from rig2wave.io.files import atomic_path

    with atomic_path(dest) as tmp, zipfile.ZipFile(tmp, "w") as zf:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                info = zipfile.ZipInfo(f"{folder.name}/{p.relative_to(folder).as_posix()}", (1980, 1, 1, 0, 0, 0))
                comp = zipfile.ZIP_STORED if p.suffix == ".png" else zipfile.ZIP_DEFLATED
                zf.writestr(info, p.read_bytes(), compress_type=comp)
    return dest


#: Views of the turntable strip (yaw steps of 360 / TURNTABLE_VIEWS degrees).
TURNTABLE_VIEWS = 12


def turntable(character, size: int = 256, views: int = TURNTABLE_VIEWS) -> np.ndarray:
    """(size, views * size, 3) uint8: the rigged rest character drawn by the project's rasterizer
    from ``views`` azimuths (orthographic, the animation's framing), with its skeleton on top."""
    import cv2

    from rig2wave.render.camera import Camera, CameraConfig
    from rig2wave.render.raster import Rasterizer

    rest = character.mesh.vertices
    cam = Camera.fit(size, size, rest, None, CameraConfig(orbit_deg=360.0), views)
    tiles = []
    with Rasterizer(size, size, cull_back_faces=True) as r:
        r.set_character(character)
        for f in range(views):
            img = np.ascontiguousarray(r.render(rest, cam, f, ("color", "alpha"))["color"])
            px, _ = cam.project(character.skeleton.rest_positions, f)
            for j, p in enumerate(character.skeleton.parents):
                if p >= 0:
                    cv2.line(img, tuple(int(round(v)) for v in px[p]), tuple(int(round(v)) for v in px[j]),
                             (30, 160, 60), 2, cv2.LINE_AA)
            for q in px:
                cv2.circle(img, (int(round(q[0])), int(round(q[1]))), 3, (20, 90, 200), -1, cv2.LINE_AA)
            tiles.append(img)
    return np.concatenate(tiles, axis=1)
