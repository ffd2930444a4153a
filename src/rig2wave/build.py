"""Character building: drawing -> prepared drawing -> layered 3D mesh -> skeleton -> skin weights.

``rig2wave.build(drawing, ...)`` (this module, callable: :func:`build`) is the stable Python entry
point that ``rig2wave build`` calls. ``build_character(cfg)`` runs the four stages (one loop, timed per
stage); ``save_character`` writes the character folder atomically (staged in a temporary sibling,
renamed into place, so a failed save leaves an earlier folder intact); ``load_character`` reads it back
exactly.

Character folder (``FORMAT_VERSION``):

=================  ====================================================================
character.glb      skinned, textured mesh + skeleton (rig2wave.io.gltf)
character.json     format_version, 2D and 3D joints, skeleton, framing, line style, config,
                   versions, timings, counts
character.npz      every array needed to reload exactly (mesh, part, weights, textures,
                   sdi_weight, drawing arrays), compressed, no pickles
image.png          I_ref, the drawing with its contours; image_nc.png: I_nc; mask.png
hair_front.png ..  hair_front / hair_right / sdi_front / sdi_back masks when given (255 = set)
preview.png        front, side and back views with the skeleton drawn
=================  ====================================================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig2wave import FORMAT_VERSION, __version__
from rig2wave.config import to_dict, validate
from rig2wave.domain import Character, Drawing, Framing, Mesh, Skeleton
from rig2wave.drawing import DrawingConfig, prepare_drawing
from rig2wave.errors import InputError
from rig2wave.io.files import atomic_dir, write_image, write_json
from rig2wave.reconstruct import ReconstructConfig, reconstruct
from rig2wave.reconstruct.texture import character_body_textures
from rig2wave.rig import RigConfig, compute_skin_weights, lift_skeleton
from rig2wave import runtime
from rig2wave.runtime import Timings, progress

OPTIONAL_MASKS = ("hair_front", "hair_right", "sdi_front", "sdi_back")
_VERSION_PACKAGES = ("numpy", "scipy", "scikit-image", "opencv-python-headless", "trimesh", "pygltflib", "pillow")


@dataclass
class BuildConfig:
    """Everything ``rig2wave build`` needs: the drawing's files and parameters, the
    reconstruction and the rig."""

    drawing: DrawingConfig = field(default_factory=DrawingConfig)
    reconstruct: ReconstructConfig = field(default_factory=ReconstructConfig)
    rig: RigConfig = field(default_factory=RigConfig)


def build_character(cfg: BuildConfig, timings: Timings | None = None) -> Character:
    """Run drawing preparation, reconstruction, skeleton lifting and skinning on ``cfg``."""
    validate(cfg)
    timings = timings if timings is not None else Timings()
    state: dict[str, Any] = {}

    def drawing():
        state["drawing"] = prepare_drawing(cfg.drawing)

    def recon():
        state["rec"] = reconstruct(state["drawing"], cfg.reconstruct)

    def skeleton():
        rec = state["rec"]
        d = state["drawing"]
        state["skeleton"] = lift_skeleton(d.joints2d, rec.mesh, rec.framing, d.meta.get("joint_parents"))

    def weights():
        state["weights"] = compute_skin_weights(state["rec"].mesh, state["skeleton"], cfg.rig,
                                                exclude=state["drawing"].meta.get("virtual_joints", ()),
                                                cloth=state["rec"].sdi_weight)

    def hidden():  # body textures with the surfaces under the hair completed per limb (issue 11)
        rec, d, (sj, sw) = state["rec"], state["drawing"], state["weights"]
        state["hidden"] = character_body_textures(d.image_nc, d, rec.mesh, state["skeleton"].parents, sj, sw,
                                                  rec.framing, cfg.reconstruct.texture_pad_px,
                                                  image=np.asarray(d.image)[..., :3])

    stages = [("drawing", drawing), ("reconstruct", recon), ("skeleton", skeleton), ("weights", weights),
              ("hidden_textures", hidden)]
    for name, run in progress(stages, desc="build"):
        with timings(name):
            run()
    rec, (sj, sw) = state["rec"], state["weights"]
    body_front, body_back = state["hidden"] or (None, None)
    return Character(
        mesh=rec.mesh, skeleton=state["skeleton"], skin_joints=sj, skin_weights=sw,
        texture_front=rec.texture_front, texture_back=rec.texture_back, framing=rec.framing,
        sdi_weight=rec.sdi_weight, drawing=state["drawing"], config=to_dict(cfg),
        texture_body_front=body_front, texture_body_back=body_back,
        meta={"source": str(cfg.drawing.image), "timings_s": {k: round(v, 4) for k, v in timings.seconds.items()},
              "versions": versions()})


def build(drawing: str | Path | BuildConfig, *, mask: str | Path | None = None, joints: str | Path | None = None,
          hair_front: str | Path | None = None, hair_right: str | Path | None = None,
          sdi_front: str | Path | None = None, sdi_back: str | Path | None = None,
          config: BuildConfig | dict | None = None, out: str | Path | None = None, progress: bool | None = False,
          quiet: bool | None = True, timings: Timings | None = None, record: dict | None = None,
          protect: tuple = ()) -> Character:
    """``rig2wave.build(drawing, ...)``: one drawing -> a rigged, textured Character (the Python API).

    drawing: the drawing file (PNG/JPEG), or a complete BuildConfig; mask ... sdi_back: its companion
    files as in ``rig2wave build`` (255 = set); config: a BuildConfig or a dict of its keys
    (drawing/reconstruct/rig) that the files above override; out: also write the character folder
    there (atomically, with run.json; inputs inside it are refused); progress: True draws progress
    bars, False (default) never, None only on a terminal; quiet: no info messages (default);
    timings: collects seconds per stage; record: extra plain-data fields for run.json; protect: more
    input paths ``out`` must not replace (the drawing's files always are)."""
    from rig2wave.config import from_dict
    from rig2wave.io.files import check_out_dir, check_writable_dir, write_run_json

    if isinstance(drawing, BuildConfig):
        if config is not None:
            raise InputError("build: give either a BuildConfig as the drawing or config=, not both")
        config, drawing = drawing, None
    data = to_dict(config) if isinstance(config, BuildConfig) else dict(config or {})
    files = {"image": drawing, "mask": mask, "joints": joints, "hair_front": hair_front, "hair_right": hair_right,
             "sdi_front": sdi_front, "sdi_back": sdi_back}
    if not isinstance(data.get("drawing", {}), dict):
        raise InputError("build config: 'drawing' must be a mapping")
    data["drawing"] = {**data.get("drawing", {}), **{k: str(v) for k, v in files.items() if v is not None}}
    cfg = from_dict(BuildConfig, data, where="build")
    if out is not None:
        out = Path(out)
        d = cfg.drawing
        protect = (d.image, d.mask, d.joints, d.hair_front, d.hair_right, d.sdi_front, d.sdi_back, *protect)
        check_out_dir(out, protect=protect)
        check_writable_dir(out.resolve().parent)
    timings = timings if timings is not None else Timings()
    with runtime.output(progress=progress, quiet=quiet):
        character = build_character(cfg, timings)
        if out is not None:
            with timings("save"):
                save_character(character, out, protect)
            write_run_json(out, runtime.run_record("build", to_dict(cfg), timings, out=str(out),
                                                           **(record or {})))
    return character


def versions() -> dict[str, str]:
    """Versions of rig2wave, Python and the packages that shape a character (read without importing)."""
    return runtime.versions(_VERSION_PACKAGES)


# --------------------------------------------------------------------------------------------- save


def _arrays(ch: Character) -> dict[str, np.ndarray]:
    a = {
        "mesh_vertices": ch.mesh.vertices, "mesh_faces": ch.mesh.faces, "mesh_part": ch.mesh.part,
        "skeleton_names": np.array(ch.skeleton.names, dtype=str), "skeleton_parents": ch.skeleton.parents,
        "skeleton_rest": ch.skeleton.rest_positions, "skin_joints": ch.skin_joints, "skin_weights": ch.skin_weights,
        "texture_front": ch.texture_front, "texture_back": ch.texture_back,
    }
    if ch.sdi_weight is not None:
        a["sdi_weight"] = ch.sdi_weight
    if ch.texture_body_front is not None and ch.texture_body_back is not None:
        a["texture_body_front"], a["texture_body_back"] = ch.texture_body_front, ch.texture_body_back
    d = ch.drawing
    if d is not None:
        names = list(d.joints2d)
        a.update({"drawing_image": d.image, "drawing_mask": d.mask, "drawing_image_nc": d.image_nc,
                  "drawing_contour_mask": d.contour_mask, "drawing_joint_names": np.array(names, dtype=str),
                  "drawing_joint_xy": np.array([d.joints2d[n] for n in names], np.float32).reshape(-1, 2),
                  "drawing_line_color": np.asarray(d.line_color, np.uint8)})
        for k in OPTIONAL_MASKS:
            if getattr(d, k) is not None:
                a[f"drawing_{k}"] = getattr(d, k)
    return a


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """np.savez_compressed with a fast deflate level and fixed timestamps, so the same character
    gives the same bytes (np.load reads it as usual; no pickles)."""
    import io
    import zipfile

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
        for name, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, buf.getvalue(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=1)


def character_json(ch: Character) -> dict[str, Any]:
    d = ch.drawing
    sk = ch.skeleton
    return {
        "format_version": FORMAT_VERSION,
        "rig2wave": __version__,
        "source": ch.meta.get("source", d.source if d is not None else ""),
        "counts": {"vertices": ch.mesh.num_vertices, "faces": int(len(ch.mesh.faces)), "joints": sk.num_joints,
                   "hair_vertices": int((ch.mesh.part == 1).sum())},
        "framing": ch.framing.to_dict(),
        "skeleton": sk.to_dict(),
        "joints2d": {} if d is None else {n: np.asarray(p, float).tolist() for n, p in d.joints2d.items()},
        "joints3d": {n: p.tolist() for n, p in zip(sk.names, sk.rest_positions)},
        "line_color": None if d is None else np.asarray(d.line_color).tolist(),
        "line_width_px": None if d is None else float(d.line_width_px),
        "drawing_source": None if d is None else d.source,
        "drawing_meta": None if d is None else d.meta,
        "config": ch.config,
        "versions": ch.meta.get("versions", versions()),
        "timings_s": ch.meta.get("timings_s", {}),
        "meta": ch.meta,
    }


def save_character(character: Character, out_dir: str | Path, protect: tuple = ()) -> Path:
    """Write the character folder ``out_dir`` atomically (see the module docstring); it never
    replaces a folder holding one of the ``protect``ed input paths."""
    from rig2wave.io.gltf import export_glb
    from rig2wave.rig.preview import render_preview

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output '{out_dir}' exists and is not a folder; choose another --out")
    with atomic_dir(out_dir, protect) as tmp:
        export_glb(character, tmp / "character.glb")
        write_json(tmp / "character.json", character_json(character))
        _write_npz(tmp / "character.npz", _arrays(character))
        d = character.drawing
        if d is not None:
            write_image(tmp / "image.png", d.image)
            write_image(tmp / "image_nc.png", d.image_nc)
            write_image(tmp / "mask.png", d.mask)
            for k in OPTIONAL_MASKS:
                if getattr(d, k) is not None:
                    write_image(tmp / f"{k}.png", getattr(d, k))
        write_image(tmp / "preview.png", render_preview(character))
        _public_modes(tmp)
    return out_dir


def _public_modes(folder: Path) -> None:
    """Temporary files and folders are created private (0600/0700); give the finished folder the
    user's usual modes (umask) like any other output."""
    import os

    umask = os.umask(0)
    os.umask(umask)
    os.chmod(folder, 0o777 & ~umask)
    for p in folder.iterdir():
        os.chmod(p, 0o666 & ~umask)


# --------------------------------------------------------------------------------------------- load


def load_character(path: str | Path) -> Character:
    """Read a character folder written by save_character, exactly (InputError when it is
    missing, corrupt or from an incompatible version)."""
    path = Path(path)
    fix = f"rebuild it with: rig2wave build DRAWING --out {path}"
    if not path.is_dir():
        raise InputError(f"character folder '{path}' does not exist; {fix}")
    jpath, npath = path / "character.json", path / "character.npz"
    for p in (jpath, npath):
        if not p.is_file():
            raise InputError(f"'{p}' is missing, so '{path}' is not a complete character folder; {fix}")
    try:
        meta = json.loads(jpath.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"'{jpath}' is not valid JSON ({exc}); {fix}") from None
    if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
        got = meta.get("format_version") if isinstance(meta, dict) else None
        raise InputError(f"'{jpath}' has format_version {got!r}, this rig2wave reads {FORMAT_VERSION}; {fix}")
    try:
        with np.load(npath, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        framing = Framing.from_dict(meta["framing"])
        mesh = Mesh(a["mesh_vertices"], a["mesh_faces"], a["mesh_part"])
        skel = Skeleton([str(n) for n in a["skeleton_names"]], a["skeleton_parents"], a["skeleton_rest"])
        drawing = None
        if "drawing_image" in a:
            names = [str(n) for n in a["drawing_joint_names"]]
            drawing = Drawing(
                image=a["drawing_image"], mask=a["drawing_mask"], image_nc=a["drawing_image_nc"],
                contour_mask=a["drawing_contour_mask"],
                joints2d={n: a["drawing_joint_xy"][k] for k, n in enumerate(names)},
                line_color=a["drawing_line_color"], line_width_px=float(meta["line_width_px"]),
                source=meta.get("drawing_source") or "", meta=meta.get("drawing_meta") or {},
                **{k: a.get(f"drawing_{k}") for k in OPTIONAL_MASKS})
        ch = Character(mesh=mesh, skeleton=skel, skin_joints=a["skin_joints"], skin_weights=a["skin_weights"],
                       texture_front=a["texture_front"], texture_back=a["texture_back"], framing=framing,
                       sdi_weight=a.get("sdi_weight"), drawing=drawing, config=meta.get("config", {}),
                       meta=meta.get("meta", {}), texture_body_front=a.get("texture_body_front"),
                       texture_body_back=a.get("texture_body_back"))
    except InputError:
        raise
    except Exception as exc:  # corrupt zip, missing key, wrong shapes: all mean "damaged folder"
        raise InputError(f"'{npath}' is damaged or incomplete ({type(exc).__name__}: {exc}); {fix}") from None
    V, J = mesh.num_vertices, skel.num_joints
    if ch.skin_joints.shape != (V, 4) or ch.skin_weights.shape != (V, 4) or \
            (ch.sdi_weight is not None and ch.sdi_weight.shape != (V,)) or \
            (len(ch.skin_joints) and int(ch.skin_joints.max()) >= J) or \
            (len(mesh.faces) and int(mesh.faces.max()) >= V) or \
            any(t is not None and np.shape(t) != np.shape(ch.texture_front)
                for t in (ch.texture_body_front, ch.texture_body_back)) or \
            (ch.texture_body_front is None) != (ch.texture_body_back is None):
        raise InputError(f"'{npath}' holds inconsistent arrays (vertices {V}, joints {J}); {fix}")
    return ch


from rig2wave import _entry  # noqa: E402  (last: the module is complete)

_entry.install(__name__, build)
