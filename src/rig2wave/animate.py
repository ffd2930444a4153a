"""``animate``: a character + a motion -> the 3D-guided animation and its guidance sequences.

``rig2wave.animate(character, motion, ...)`` (this module, callable: :func:`run_animation`) is the stable
Python entry point that ``rig2wave animate`` calls; it returns an :class:`rig2wave.animation.Animation`.

Pipeline (one readable loop per stage; shapes in the docstrings of the modules used):
retarget (rig2wave.motion) -> forward kinematics -> skinning (LBS / DQS) -> secondary dynamics hook
(rig2wave.dynamics, when ``cfg.dynamics.mode != "off"``) -> camera framing fixed over the clip ->
rasterize every frame (one GL context) -> guidance sequences + frames + videos + animated GLB.
Everything is staged in a temporary folder beside ``out_dir`` and renamed at the end, so a failed run
leaves no partial output and keeps an earlier one intact. The folder layout is docs/conventions.md's.
"""

from __future__ import annotations

import dataclasses
import shutil
import threading
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from rig2wave import FORMAT_VERSION
from rig2wave.config import check_range, to_dict, validate
from rig2wave.domain import Character, Motion, forward_kinematics, skinning_transforms
from rig2wave.dynamics import DynamicsConfig
from rig2wave.errors import ConfigError, InputError
from rig2wave.io.files import atomic_dir, check_out_dir, check_writable_dir, write_json
from rig2wave.io.png import PngPool
from rig2wave.io.video import VideoWriter
from rig2wave.motion import MotionConfig, load_source, retarget
from rig2wave.render.camera import Camera, CameraConfig, extreme_points
from rig2wave.render.guidance import (GUIDANCE_BUFFERS, SEQUENCES, GuidanceConfig, contact_sheet, frame_guidance,
                                      sheet_row)
from rig2wave.render.openpose import draw_openpose, keypoints_from_world
from rig2wave.render.skinning import SKINNING
from rig2wave.runtime import Timings, info, progress, run_record
from rig2wave.style import GPU_STYLE_BUFFERS, StyleConfig, edge_params, stylize

#: Longest accepted clip (frames); longer motions are refused with a trimming hint.
MAX_FRAMES = 10_000

#: GIF frames are spooled to disk (zlib) until the clip's palette is known (rig2wave.io.gif); refuse GIFs of
#: more pixels than this in all (bounded disk and time; mp4 and png have no such bound).
GIF_MAX_BYTES = 1_500_000_000

#: Frames sampled (evenly) for the guidance contact sheet OUT/preview.png.
PREVIEW_FRAMES = 4

#: Output format -> file or folder name in the animation folder.
VIDEO_FORMATS = {"mp4": "video.mp4", "gif": "video.gif", "png": "frames", "sheet": "sheet"}


@dataclass
class AnimateConfig:
    """size: "WxH" pixels; fps: output frame rate (None: the motion's own; overrides motion.fps);
    skinning: "lbs" | "dqs"; formats: subset of mp4, gif, png (png = the frames/ folder), sheet (sheet/: PNG
    atlas pages + JSON frame table, rig2wave.io.sheet; pages of at most sheet_max_size x sheet_max_size pixels);
    transparent: RGBA frames in png/gif (mp4 is composited on white); guidance: write guidance/;
    glb: also write the animated character.glb (rig2wave.io.gltf); glb_spring_bones: with dynamics, the
    GLB carries the simulated hair/skirt as baked spring-bone chains (rig2wave.dynamics.bake); glb_lines: the
    drawing's lines in the GLB's texture; glb_outline: an inverted-hull outline mesh in the line colour, this
    many times the outer half of the drawing's line width wide (0 = none); cull_back_faces: skip
    back-facing triangles in the rasterizer (exact for the build's closed meshes, about 2x faster);
    bone_names: joint names in the GLB and the exported BVH, "rig2wave" or "mixamo" (Mixamo / Unity
    Humanoid auto-mappers recognise them); export_bvh: also write the retargeted motion to this BVH file;
    overwrite: replace an existing export_bvh file (never an input);
    simplify: draw a simplified copy of the mesh sized to the character's height on screen
    (rig2wave.render.decimate; frames within the golden-frame tolerances, about 1.5x faster)."""

    size: str = "512x512"
    fps: float | None = None
    motion: MotionConfig = field(default_factory=MotionConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    style: StyleConfig = field(default_factory=StyleConfig)
    skinning: str = "lbs"
    camera: CameraConfig = field(default_factory=CameraConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    formats: tuple[str, ...] = ("png", "mp4", "gif")
    transparent: bool = False
    write_guidance: bool = True
    glb: bool = True
    glb_spring_bones: bool = True
    glb_lines: bool = False
    glb_outline: float = 0.0
    cull_back_faces: bool = True
    bone_names: str = "rig2wave"
    export_bvh: str | None = None
    overwrite: bool = False
    simplify: bool = True
    sheet_max_size: int = 4096

    def validate(self) -> None:
        self.resolution()
        check_range("animate", "sheet_max_size", self.sheet_max_size, 256, 8192)
        if int(self.sheet_max_size) != self.sheet_max_size:
            raise ConfigError(f"animate.sheet_max_size = {self.sheet_max_size!r}; give a whole number of pixels")
        check_range("animate", "glb_outline", self.glb_outline, 0.0, 20.0)
        if self.fps is not None:
            check_range("animate", "fps", self.fps, 1.0, 240.0)
        if self.skinning not in SKINNING:
            raise ConfigError(f"animate.skinning = {self.skinning!r}; choose one of {sorted(SKINNING)}")
        bad = [f for f in self.formats if f not in VIDEO_FORMATS]
        if bad:
            raise ConfigError(f"animate.formats: unknown {bad}; choose from {sorted(VIDEO_FORMATS)}")
        from rig2wave.io.bone_names import BONE_NAME_STYLES

        if self.bone_names not in BONE_NAME_STYLES:
            raise ConfigError(f"animate.bone_names = {self.bone_names!r}; use one of {', '.join(BONE_NAME_STYLES)}")
        if not self.formats and not self.write_guidance:
            raise ConfigError("nothing to write: --format is empty and the guidance is off; give --format "
                              "mp4, gif, png and/or sheet, or drop --no-guidance")

    def resolution(self) -> tuple[int, int]:
        """(W, H) from ``size``."""
        try:
            w, h = (int(s) for s in str(self.size).lower().split("x"))
        except ValueError:
            raise ConfigError(f"animate.size = {self.size!r}; write it as WIDTHxHEIGHT, e.g. 512x512") from None
        if not (16 <= w <= 4096 and 16 <= h <= 4096):
            raise ConfigError(f"animate.size = {self.size!r}; each side must be in 16..4096 pixels")
        return w, h


# ------------------------------------------------------------------------------------------ motion
def load_motion(motion: str | Path | Motion, character: Character, cfg: AnimateConfig) -> Motion:
    """Retarget a built-in clip name or BVH path (rig2wave.motion) onto the character, or take a
    ready domain.Motion; then check it (frames, finite values, length)."""
    if isinstance(motion, Motion):
        m = motion
        what = f"motion '{m.meta.get('source', 'given as data')}'"
    else:
        mcfg = cfg.motion if cfg.fps is None else dataclasses.replace(cfg.motion, fps=cfg.fps)
        m = retarget(load_source(motion, mcfg), character.skeleton, mcfg)
        what = f"motion '{motion}'"
    if m.num_frames == 0:
        raise InputError(f"{what} has no frames (after trimming); check the file or --start/--end")
    if m.num_frames > MAX_FRAMES:
        raise InputError(f"{what} has {m.num_frames} frames, more than {MAX_FRAMES}; trim it with --start/--end")
    if not (np.isfinite(m.rotations).all() and np.isfinite(m.root_positions).all()):
        raise InputError(f"{what} contains NaN or infinite values; fix or re-export the motion")
    if m.rotations.shape[1] != character.skeleton.num_joints:
        raise InputError(f"{what} has {m.rotations.shape[1]} joints but the character "
                         f"{character.skeleton.num_joints}; retarget it onto the character's skeleton")
    return m


def deform(character: Character, motion: Motion, cfg: AnimateConfig,
           report: dict | None = None, keep: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World transforms (F, J, 4, 4) and deformed vertices (F, V, 3) float32 metres, after the
    secondary-dynamics hook; ``report`` receives the dynamics summary and its secondary-motion
    figure in metres (rig2wave.dynamics.metrics, inside the SDI mask, else the dynamic regions);
    ``keep["dynamics"]`` receives the DynamicsResult (for the GLB's spring bones)."""
    world, skinned, dynamic = _skin_and_simulate(character, motion, cfg, report, keep)
    return world, (skinned if dynamic is None else dynamic)


class ClipTransforms:
    """The clip's joint transforms (F, J, 4, 4) float32 computed on demand from ``motion``, ``chunk`` frames at
    a time (the chunk of the last frame read is cached): world transforms (``forward_kinematics``) or, with
    ``skinning``, their ``skinning_transforms``. ``t[f]``, ``t[f, ...]`` and ``t[a:b]`` equal the rows of the
    whole-clip array bit for bit (every frame is computed on its own); ``len``, ``shape``; ``np.asarray(t)``
    builds the whole clip. No (F, J, 4, 4) array is held: memory flat in clip length. Thread-safe."""

    def __init__(self, skeleton, motion: Motion, skinning: bool = False, chunk: int = 64) -> None:
        self.skeleton, self.motion, self.skinning, self.chunk = skeleton, motion, bool(skinning), int(chunk)
        self.dtype, self.ndim = np.dtype(np.float32), 4
        self._lock = threading.Lock()
        self._start, self._data = -1, None

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return (self.motion.num_frames, self.skeleton.num_joints, 4, 4)

    def __len__(self) -> int:
        return self.motion.num_frames

    def frames(self, start: int, stop: int) -> np.ndarray:
        """(stop - start, J, 4, 4) float32: the transforms of frames start .. stop."""
        m = self.motion
        G = forward_kinematics(self.skeleton, Motion(m.rotations[start:stop], m.root_positions[start:stop], m.fps))
        return skinning_transforms(self.skeleton, G) if self.skinning else G

    def __getitem__(self, key):
        if isinstance(key, tuple) and key and isinstance(key[0], (int, np.integer, slice)):  # frames, then the rest
            head = self[key[0]]
            return head[(slice(None),) + key[1:]] if isinstance(key[0], slice) else head[key[1:]]
        if isinstance(key, (int, np.integer)):
            f = int(key) + (len(self) if key < 0 else 0)
            if not 0 <= f < len(self):
                raise IndexError(key)
            start = f - f % self.chunk
            with self._lock:
                if start != self._start:
                    self._data = None  # not held while the next chunk is computed
                    self._data, self._start = self.frames(start, min(len(self), start + self.chunk)), start
                return self._data[f - start]
        if isinstance(key, slice):
            start, stop, step = key.indices(len(self))
            if step == 1:
                return self.frames(start, max(start, stop))
        return np.asarray(self)[key]

    def __array__(self, dtype=None, copy=None):
        out = self.frames(0, len(self))
        return out if dtype is None else out.astype(dtype)


def dynamics_offsets(character: Character, motion: Motion, cfg: AnimateConfig, report: dict | None = None,
                     keep: dict | None = None, spool_dir: str | Path | None = None):
    """What the GPU skinning path uploads: world transforms (F, J, 4, 4) (a :class:`ClipTransforms`), the indices (n,) of the
    vertices the secondary dynamics drive and their displacements from plain skinning, (F, n, 3) float32
    metres read frame by frame and computed in frame chunks (rig2wave.dynamics.simulate.Offsets: memory
    flat in clip length; n = 0 with dynamics off or no dynamic region); ``report``, ``keep`` as in
    :func:`deform`, except that with ``keep`` the secondary-motion figure is gathered from the chunks as the
    renderer reads them (``keep["motion_figure"]``, a :class:`_StreamedMotion`: its ``result()`` once every
    frame was read), without ``keep`` at once (one more pass over the displacements). The simulated chain
    joints are spooled to unnamed temporary files in ``spool_dir`` (None: the system's temporary folder)."""
    from rig2wave.dynamics.simulate import Offsets, simulate_streamed

    world = ClipTransforms(character.skeleton, motion)
    if cfg.dynamics.mode == "off":
        return world, np.zeros(0, np.int64), np.zeros((len(world), 0, 3), np.float32)

    def skin(idx, w):
        return SKINNING[cfg.skinning](character.mesh.vertices[idx], character.skin_joints[idx],
                                      character.skin_weights[idx], skinning_transforms(character.skeleton, w))

    res = simulate_streamed(character, world, motion.fps, cfg.dynamics, skin, spool_dir=spool_dir)
    offsets = Offsets(res)
    if keep is not None:
        keep["dynamics"] = res
    if report is not None:
        figure = _StreamedMotion(character, res, offsets)
        report.update(res.report)
        if keep is not None:
            keep["motion_figure"] = figure
        else:
            report["secondary_motion_m"] = figure.result()
    if len(res.vertex) == 0:
        return world, res.vertex, np.zeros((len(world), 0, 3), np.float32)
    return world, res.vertex, offsets


#: distances (float32, 4 bytes each) the secondary-motion figure keeps for its p95 (frame-strided beyond)
MOTION_FIGURE_SAMPLES = 1_000_000


class _StreamedMotion:
    """The secondary-motion figure of :func:`deform` (metres, rig2wave.dynamics.metrics) of the streamed
    displacements ``offsets`` (rig2wave.dynamics.simulate.Offsets), gathered from its chunks as they are
    computed (``add``: each chunk once, any order): mean and max exact; p95 over at most ``max_samples``
    (None: MOTION_FIGURE_SAMPLES; frame-strided beyond)."""

    def __init__(self, character: Character, res, offsets, max_samples: int | None = None) -> None:
        sdi = character.sdi_weight
        w = sdi if sdi is not None and np.any(sdi > 0) else res.weight
        self.inside_all = int((w >= 0.5).sum())
        wv = w[res.vertex]
        self.inside, self.outside = wv >= 0.5, wv == 0
        self.offsets, self.F = offsets, len(offsets)
        self.stride = max(1, -(-self.F * self.inside_all // (max_samples or MOTION_FIGURE_SAMPLES)))
        self.total, self.peak, self.leak, self.kept = 0.0, 0.0, 0.0, {}
        offsets.on_chunk = self.add

    def add(self, start: int, d: np.ndarray) -> None:
        """d (f, n, 3): the displacements of frames start .. start + f."""
        if self.inside_all == 0 or start in self.kept:
            return
        dist = np.linalg.norm(d[:, self.inside, :2], axis=-1)
        self.total += float(dist.sum())
        self.peak = max(self.peak, float(dist.max(initial=0.0)))
        if self.outside.any():
            self.leak = max(self.leak, float(np.abs(d[:, self.outside]).max(initial=0.0)))
        self.kept[start] = dist[(start + np.arange(len(d))) % self.stride == 0]

    def result(self) -> dict:
        """The figure; the chunks not read yet are computed first."""
        if self.inside_all == 0:
            return {"mean_m": 0.0, "p95_m": 0.0, "max_m": 0.0, "vertices": 0, "leak_max_m": 0.0}
        for start in range(0, self.F, self.offsets.chunk):
            if start not in self.kept:
                self.offsets.compute_chunk(start)
        n_in = int(self.inside.sum())
        chunks = [self.kept[k] for k in sorted(self.kept)]
        sample = np.concatenate(chunks) if chunks else np.zeros((0, n_in), np.float32)
        zeros = np.zeros(len(sample) * (self.inside_all - n_in), np.float32)
        p95 = float(np.percentile(np.concatenate([sample.ravel(), zeros]), 95)) if len(sample) else 0.0
        return {"mean_m": self.total / (self.F * self.inside_all), "p95_m": p95, "max_m": self.peak,
                "vertices": self.inside_all, "leak_max_m": self.leak}


class CpuVertices:
    """The CPU fallback's deformed vertices, (V, 3) float32 metres per frame (``verts[f]``), skinned and
    displaced ``chunk`` frames at a time (no (F, V, 3) array): plain skinning by ``S`` (F, J, 4, 4) plus the
    dynamics' displacements ``offsets`` (F, n, 3) of vertices ``moved`` (n,)."""

    def __init__(self, character: Character, S: np.ndarray, skinning: str, moved: np.ndarray, offsets,
                 chunk: int = 64) -> None:
        self.character, self.S, self.skinning, self.chunk = character, S, skinning, int(chunk)
        self.moved, self.offsets = moved, offsets
        self._start, self._data = -1, None

    def __len__(self) -> int:
        return len(self.S)

    def __getitem__(self, f: int) -> np.ndarray:
        start = int(f) - int(f) % self.chunk
        if start != self._start:
            c = self.character
            sl = slice(start, min(len(self), start + self.chunk))
            v = SKINNING[self.skinning](c.mesh.vertices, c.skin_joints, c.skin_weights, self.S[sl])
            v = np.array(v, np.float32)
            if len(self.moved):
                for i in range(sl.start, sl.stop):
                    v[i - start, self.moved] += self.offsets[i]
            self._start, self._data = start, v
        return self._data[int(f) - start]


def _skin_and_simulate(character: Character, motion: Motion, cfg: AnimateConfig, report: dict | None,
                       keep: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """world (F, J, 4, 4), plain-skinned vertices (F, V, 3) and, with dynamics, the simulated ones (else None)."""
    world = forward_kinematics(character.skeleton, motion)
    S = skinning_transforms(character.skeleton, world)
    skinned = SKINNING[cfg.skinning](character.mesh.vertices, character.skin_joints, character.skin_weights, S)
    if cfg.dynamics.mode != "off":
        from rig2wave import dynamics
        from rig2wave.dynamics.metrics import secondary_motion

        res = dynamics.simulate_detailed(character, world, skinned, motion.fps, cfg.dynamics)
        if keep is not None:
            keep["dynamics"] = res
        if report is not None:
            sdi = character.sdi_weight
            w = sdi if sdi is not None and np.any(sdi > 0) else res.weight
            # the figure on the masked vertices only, the leak (largest motion of a weight-0 vertex)
            # in float32 frame chunks: no float64 copies of the whole clip
            inside, outside = w >= 0.5, w == 0
            sm = secondary_motion(res.vertices[:, inside], skinned[:, inside], w[inside], px_per_m=1.0)
            sm["leak_max_m"] = max((float(np.abs(res.vertices[i:i + 64, outside] - skinned[i:i + 64, outside]).max())
                                    for i in range(0, len(skinned), 64)), default=0.0) if outside.any() else 0.0
            report.update(res.report, secondary_motion_m={k.replace("_px", "_m"): v for k, v in sm.items()})
        if res.vertices is not skinned:
            return world, skinned, res.vertices
    return world, skinned, None


def gpu_skinning(character: Character, cfg: AnimateConfig) -> bool:
    """Skin in the rasterizer's vertex shader when the skeleton is within the GPU path's joint limit;
    the secondary dynamics' displacements are then uploaded per frame (:func:`dynamics_offsets`)."""
    from rig2wave.render.raster import MAX_GPU_JOINTS

    return character.skeleton.num_joints <= MAX_GPU_JOINTS


def clip_points(character: Character, S: np.ndarray, cfg: AnimateConfig, max_vertices: int = 4096) -> np.ndarray:
    """Skinned positions (F, n, 3) of an evenly strided subset of at most ``max_vertices`` vertices,
    for the camera's clip bounding box when the full mesh is skinned on the GPU."""
    stride = max(1, -(-character.mesh.num_vertices // max_vertices))
    sel = slice(None, None, stride)
    return SKINNING[cfg.skinning](character.mesh.vertices[sel], character.skin_joints[sel],
                                  character.skin_weights[sel], S)


def _render_faces(character: Character, px_per_m: float, cfg: AnimateConfig) -> int | None:
    """Face budget of the rasterizer's simplified render mesh (rig2wave.render.decimate) for the
    character's rest height on screen; None (the build mesh itself) when ``cfg.simplify`` is off."""
    from rig2wave.render.decimate import face_budget

    if not cfg.simplify:
        return None
    v = character.mesh.vertices
    return face_budget(float(v[:, 1].max() - v[:, 1].min()) * px_per_m) if len(v) else None


# ------------------------------------------------------------------------------------------ output
def _final_frame(buffers: dict[str, np.ndarray], character: Character, cfg: AnimateConfig,
                 px_per_m: float) -> np.ndarray:
    """The frame users watch: the render with drawing-style contours (rig2wave.style; RGBA when
    transparent). The guidance sequences are written from the unstyled buffers."""
    color = stylize(buffers, character, cfg.style, px_per_m=px_per_m)
    if cfg.transparent:
        return np.dstack([color, buffers["alpha"].astype(np.uint8) * 255])
    return color


def _write_reference(stage: Path, raster, character: Character, camera: Camera, cfg: AnimateConfig,
                     pool: PngPool) -> None:
    """ref/: I_ref (the drawing, with contours), I_nc, P_ref (rest pose) and the rest silhouette, all
    in the animation's camera framing (the rest pose rendered with the drawing as front texture)."""
    ref = stage / "guidance" / "ref"
    ref.mkdir(parents=True)
    rest = character.mesh.vertices if raster.render_mesh is None else raster.render_mesh.vertices
    d = character.drawing
    images = {"image.png": None, "image_nc.png": None}
    if d is not None:
        images = {"image.png": d.image, "image_nc.png": d.image_nc}
    for name, tex in images.items():
        if tex is not None:
            raster.set_textures(tex, character.texture_back, character.framing)
        b = raster.render(rest, camera, 0, ("color", "alpha"), cfg.guidance.background)
        pool.submit(ref / name, b["color"])
    pool.submit(ref / "mask.png", b["alpha"].astype(np.uint8) * 255)
    raster.set_textures(character.texture_front, character.texture_back, character.framing,
                        character.texture_body_front, character.texture_body_back)
    names = character.skeleton.names
    rest_joints = character.skeleton.rest_positions
    kp, dep, valid = keypoints_from_world(names, rest_joints, camera, 0)
    pool.submit(ref / "pose.png", draw_openpose(kp, dep, valid, (camera.width, camera.height),
                                                cfg.guidance.pose_channel_order))


def _writer(path: Path, fmt: str, m: Motion, cfg: AnimateConfig):
    """The streaming writer of one output format (append / close / abort)."""
    if fmt == "sheet":
        from rig2wave.io.sheet import SheetWriter

        return SheetWriter(path, m.fps, int(cfg.sheet_max_size), num_frames=m.num_frames,
                           tag=Path(str(m.meta.get("source") or "clip")).stem or "clip")
    return VideoWriter(path, m.fps)


def _save_character(character: Character, source_dir: Path | None, dest: Path) -> str:
    """OUT/character: a copy of the character folder it was loaded from, else saved anew."""
    if source_dir is not None:
        shutil.copytree(source_dir, dest)
        return "copied"
    from rig2wave.build import save_character

    save_character(character, dest)
    return "saved"


def _export_glb(character: Character, world: np.ndarray, fps: float, path: Path, bone_names: str = "rig2wave",
                dynamics=None, lines: bool = False, outline: float = 0.0) -> str:
    """The animated GLB; with a DynamicsResult, its chains baked into spring bones (rig2wave.dynamics.bake)."""
    from rig2wave.io.gltf import export_glb

    springs = None
    if dynamics is not None and dynamics.rig is not None:
        from rig2wave.dynamics.bake import bake_spring_bones

        springs = bake_spring_bones(character, world, dynamics.rig, dynamics.joints, dynamics.kin_joints)
    export_glb(character, path, world_transforms=world, fps=fps, bone_names=bone_names, springs=springs,
               lines=lines, outline=outline)
    return path.name


def animate(character: Character, motion: str | Path | Motion, cfg: AnimateConfig | None, out_dir: str | Path,
            character_dir: str | Path | None = None, timings: Timings | None = None,
            record: dict | None = None, mask_weight: np.ndarray | None = None,
            extra: Callable[[Path], None] | None = None, protect: Iterable[str | Path] = ()) -> Path:
    """Write the animation folder (docs/conventions.md) for ``character`` moved by ``motion`` (a
    built-in name, a BVH path, or a domain.Motion on the character's skeleton) into ``out_dir``.
    ``character_dir``: the saved build folder to copy into OUT/character (else it is saved anew).
    ``record``: extra plain-data fields for run.json (the CLI records its seed and inputs there).
    ``mask_weight``: (V,) per-vertex weight rendered into the mask sequence M instead of
    ``character.sdi_weight`` (``edit``: SDI ∪ edit; the dynamics keep using sdi_weight).
    ``extra``: called with the staging folder before it is renamed, to add files atomically.
    ``protect``: input files (the drawing, masks, ...) ``out_dir`` must not replace; the character
    folder and a BVH file are protected too, and ``out_dir`` may not lie inside the character folder."""
    from rig2wave.render.raster import Rasterizer

    cfg = validate(cfg or AnimateConfig())
    timings = timings or Timings()
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output '{out_dir}' exists and is not a directory; choose another --out")
    protect = [*protect, character_dir, motion if isinstance(motion, (str, Path)) and Path(motion).is_file() else None]
    sealed = [] if character_dir is None else [character_dir]
    check_out_dir(out_dir, protect, sealed=sealed)  # before any work: inputs and foreign files are never replaced
    check_writable_dir(out_dir.parent)
    if cfg.export_bvh:
        from rig2wave.motion.export import check_export_path

        check_export_path(cfg.export_bvh, protect, cfg.overwrite)
    W, H = cfg.resolution()

    with timings("motion"):
        m = load_motion(motion, character, cfg)
    F = m.num_frames
    if "gif" in cfg.formats and F * W * H > GIF_MAX_BYTES:
        raise ConfigError(f"a {W}x{H} GIF of {F} frames is {F * W * H / 1e9:.1f} G pixels, more than the GIF limit "
                          f"{GIF_MAX_BYTES / 1e9:.1f}; drop gif from "
                          f"--format (mp4 and png stream to disk) or trim the clip with --start/--end")
    if "sheet" in cfg.formats:
        from rig2wave.io.sheet import sheet_layout

        sheet_layout(F, W, H, int(cfg.sheet_max_size))  # refused before any work when it cannot fit
    dyn_report: dict = {"mode": cfg.dynamics.mode}
    kept: dict = {}
    with timings("skinning"):
        gpu = gpu_skinning(character, cfg)
        if gpu and cfg.dynamics.mode == "off":
            world, moved, offsets = ClipTransforms(character.skeleton, m), None, None
        else:
            world, moved, offsets = dynamics_offsets(character, m, cfg, dyn_report, kept, spool_dir=out_dir.parent)
        S = ClipTransforms(character.skeleton, m, skinning=True)  # world and S per frame chunk: flat in F
        verts = None
        if not gpu:  # CPU skinning in frame chunks (no (F, V, 3) array); the displacements go into verts
            verts, offsets = CpuVertices(character, S, cfg.skinning, moved, offsets), None
        # the camera is fitted on the plain-skinned clip either way, so runs with and without dynamics frame
        # the character identically (pixel-comparable); frame chunks, no (F, n, 3) array
        pts = extreme_points(lambda sl: clip_points(character, S[sl], cfg), F)
    camera = Camera.fit(W, H, character.mesh.vertices, pts, cfg.camera, F)
    px_per_m = camera.height / camera.view_height

    with atomic_dir(out_dir, protect, sealed=sealed) as stage:
        with timings("character"):
            char_status = _save_character(character, None if character_dir is None else Path(character_dir),
                                          stage / "character")
        with timings("render"), Rasterizer(W, H, cull_back_faces=cfg.cull_back_faces) as raster:
            raster.set_character(character, attr=mask_weight, max_faces=_render_faces(character, px_per_m, cfg))
            carry = raster.render_mesh.carry_subset(moved) if offsets is not None and offsets.shape[1] else None
            pool = PngPool()
            videos = [_writer(stage / VIDEO_FORMATS[f], f, m, cfg) for f in cfg.formats]
            try:
                if cfg.write_guidance:
                    for s in SEQUENCES:
                        (stage / "guidance" / s).mkdir(parents=True)
                    _write_reference(stage, raster, character, camera, cfg, pool)
                buffers_needed = GUIDANCE_BUFFERS if cfg.write_guidance else ("color", "alpha")
                if cfg.style.enabled:  # the line edges found by the rasterizer's edge pass
                    raster.set_edges(**edge_params(cfg.style))
                    buffers_needed = tuple(dict.fromkeys(buffers_needed + GPU_STYLE_BUFFERS))
                sampled = set(np.linspace(0, F - 1, min(F, PREVIEW_FRAMES)).round().astype(int).tolist())
                sheet_rows = []  # shrunk rows only: no sampled frame's full-size buffers are held

                def finish(f: int, b: dict):  # guidance PNGs and the styled frame of frame f
                    g = None
                    if cfg.write_guidance:
                        kp, dep, valid = keypoints_from_world(character.skeleton.names, world[f, :, :3, 3],
                                                              camera, f)
                        pose = draw_openpose(kp, dep, valid, (W, H), cfg.guidance.pose_channel_order)
                        g = frame_guidance(b, pose, camera.near, camera.far, cfg.guidance)
                        for s in SEQUENCES:
                            pool.submit(stage / "guidance" / s / f"{f:04d}.png", g[s])
                    return g, _final_frame(b, character, cfg, px_per_m)

                def deliver(f: int, g, frame) -> None:  # on this thread, in frame order (ffmpeg starts here)
                    for v in videos:
                        v.append(frame)
                    if g is not None and f in sampled:
                        sheet_rows.append(sheet_row(g, frame))

                # frame f is finished on one worker thread (numpy, cv2 and zlib release the GIL) while
                # the rasterizer draws frame f + 1
                with ThreadPoolExecutor(max_workers=1) as post:
                    pending: deque = deque()
                    try:
                        for f in progress(range(F), "rendering", total=F):
                            if verts is None:
                                if carry is not None:  # the dynamics' displacements of this frame
                                    raster.set_offsets(carry(offsets[f]))
                                b = raster.render_skinned(S[f], camera, f, cfg.skinning, buffers_needed,
                                                          cfg.guidance.background)
                            else:
                                b = raster.render(verts[f], camera, f, buffers_needed, cfg.guidance.background)
                            pending.append((f, post.submit(finish, f, b)))
                            if len(pending) > 2:
                                done, fut = pending.popleft()
                                deliver(done, *fut.result())
                        while pending:
                            done, fut = pending.popleft()
                            deliver(done, *fut.result())
                    finally:
                        for _, fut in pending:
                            fut.cancel()
                if sheet_rows:
                    pool.submit(stage / "preview.png", contact_sheet(sheet_rows))
                pool.close()
                for v in videos:
                    v.close()
            except BaseException:
                pool.close(raise_errors=False)
                for v in videos:
                    v.abort()
                raise
        if "motion_figure" in kept:  # gathered while the frames read the displacements
            dyn_report["secondary_motion_m"] = kept["motion_figure"].result()
        if "secondary_motion_m" in dyn_report:  # the figure in this animation's pixels
            dyn_report["secondary_motion_px"] = {k.replace("_m", "_px"): v * px_per_m for k, v in
                                                 dyn_report["secondary_motion_m"].items() if k.endswith("_m")
                                                 and k != "leak_max_m"}
        if cfg.write_guidance:
            write_json(stage / "guidance" / "meta.json", guidance_meta(cfg, camera, m, F))
        glb = "off"
        if cfg.glb:
            with timings("glb"):
                glb = _export_glb(character, world, m.fps, stage / "character.glb", cfg.bone_names,
                                  kept.get("dynamics") if cfg.glb_spring_bones else None, cfg.glb_lines,
                                  cfg.glb_outline)
        record = run_record("animate", to_dict(cfg), timings, num_frames=F, fps=m.fps,
                            motion=m.meta, character=char_status, glb=glb, camera=camera.to_dict(),
                            dynamics=dyn_report, **(record or {}))
        if extra is not None:
            extra(stage)
        write_json(stage / "run.json", record)
    if cfg.export_bvh:
        from rig2wave.motion.export import export_motion_bvh

        export_motion_bvh(cfg.export_bvh, character.skeleton, m, cfg.bone_names)
    info(f"animation written to {out_dir} ({F} frames, {timings.total():.1f} s)")
    return out_dir


def guidance_meta(cfg: AnimateConfig, camera: Camera, motion: Motion, num_frames: int) -> dict:
    """Content of guidance/meta.json: everything a reader needs to interpret the PNGs."""
    return {
        "format_version": FORMAT_VERSION,
        "fps": motion.fps,
        "size": [camera.width, camera.height],
        "num_frames": num_frames,
        "sequences": list(SEQUENCES),
        "background": list(cfg.guidance.background),
        "pose_format": "openpose18",
        "pose_channel_order": cfg.guidance.pose_channel_order,
        "conventions": {
            "mask": "L uint8, 255 = regenerate (SDI region, sdi_weight >= %.2f); background 0, see silhouette/"
                    % cfg.guidance.sdi_threshold,
            "coarse_masked": "coarse * (1 - mask): regenerate pixels are 0",
            "pose_channel_order": "unianimate = red/blue swapped relative to the nominal OpenPose palette "
                                  "(as UniAnimate stores its training poses); rgb = nominal palette",
            "depth": "uint16, 0 = background, d = far - (v - 1) / 65534 * (far - near) metres from the camera",
            "silhouette": "L uint8, 255 = character",
        },
        "depth_near_m": camera.near,
        "depth_far_m": camera.far,
        "camera": camera.to_dict(),
        "skinning": cfg.skinning,
        "motion": motion.meta,
    }


# ------------------------------------------------------------------------------------------ Python API
def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def run_animation(character, motion: str | Path | Motion, /, *, out: str | Path | None = None,
                  config: AnimateConfig | dict | None = None, progress: bool | None = False,
                  quiet: bool | None = True, timings: Timings | None = None, record: dict | None = None,
                  protect: Iterable[str | Path] = (), **options):
    """``rig2wave.animate(character, motion, ...)``: write the animation folder and return it opened,
    an :class:`rig2wave.animation.Animation` (frames and guidance loaded lazily, paths, timings).

    character: a Character (``rig2wave.build(...)``) or a character folder (loaded, then copied into
    OUT/character); motion: a built-in name, a BVH path or a domain.Motion on the character's skeleton (both
    positional, so that ``motion={"end": 60}`` is the AnimateConfig field);
    out: the folder (None: a temporary one, removed with the returned object unless
    ``Animation.keep_temporary(dest)``); config: an AnimateConfig or a dict of its keys; options:
    AnimateConfig fields overriding it (``size="256x256"``, ``formats=("png",)``,
    ``dynamics={"mode": "on"}``: nested dicts merge), validated once; progress / quiet: as in
    ``rig2wave.build``; timings: collects seconds per stage; record: extra run.json fields; protect:
    input paths ``out`` must not replace (the character folder and a BVH file always are)."""
    from rig2wave import animation as anim_mod
    from rig2wave import runtime
    from rig2wave.build import load_character
    from rig2wave.config import from_dict

    if isinstance(config, AnimateConfig) and not options:
        cfg = validate(config)
    else:
        base = to_dict(config) if isinstance(config, AnimateConfig) else dict(config or {})
        cfg = from_dict(AnimateConfig, _merge(base, options), where="animate")
    timings = timings if timings is not None else Timings()
    character_dir = None
    with runtime.output(progress=progress, quiet=quiet):
        if not isinstance(character, Character):
            character_dir = Path(character)
            with timings("load_character"):
                character = load_character(character_dir)
        root = anim_mod.temporary_root() if out is None else None
        try:
            path = animate(character, motion, cfg, root / "animation" if root else out,
                           character_dir=character_dir, timings=timings, record=record, protect=protect)
        except BaseException:
            if root is not None:
                shutil.rmtree(root, ignore_errors=True)
            raise
    result = anim_mod.Animation.open(path, character=character)
    if root is not None:
        anim_mod.remove_with(result, root)
    return result


from rig2wave import _entry  # noqa: E402  (last: the module is complete)

_entry.install(__name__, run_animation)
