"""Quality of characters built from drawings the project was not tuned on (issue 11).

For every drawing of the generated test set (rig2wave.assets.testset), AnimatedDrawings' char1-char3
(when ../shared is there) and the bundled example, it builds the character, renders the rest pose
from the front, the side (90 degrees) and the back (180 degrees), runs a turn and jumping jacks
with dynamics, and reports (figures from rig2wave.evaluation.quality):

  hair_back / hair_front  fraction of the head region that is hair-coloured from behind / in front
  torso, head, arm, shin  depth / width of the rest mesh's cross-section (as the side view shows it)
  white                   worst fraction of untextured white pixels inside the character over the
                          rendered frames, minus the drawing's own white fraction
  hair_body               worst fraction of the body layer's rendered pixels (part 0, texture colour
                          before lines, outside the head, whose back is hair by design) that are
                          hair-coloured (nearer the hair's colour than the skin's) over the rendered
                          frames, minus that fraction at the front rest view: hidden surfaces (arms
                          under hair) carrying another part's colour
  frag                    line fragments of the rest render / of the drawing
  ssim                    rest-pose SSIM against the drawing
  hair_amp, hair_lag      hair secondary motion (p95 px at the render size, lag s) in jumping jacks
  hair_fold               least distance between every other joint of a hair chain / its rest value over
                          both clips (quality.strand_fold; a zigzag folds it towards 0)
  hair_kept               least ratio, over the checked jumping-jacks frames, of the front view's visible hair
                          pixels (part 1) with dynamics to those with plain skinning: hair that swings behind the
                          body or folds up (amplitude that is not secondary motion of whole strands) lowers it
  frag_motion             line fragments of the most fragmented rendered clip frame / of the drawing
  tip_lag, swing_lag      per hair strand, the sub-frame delay (s) of the simulated tip behind its rigid
                          tip (quality.strand_lag; weighted median over strands) from the image-plane
                          velocity / from its sideways component alone, in jumping jacks
  cloth_amp, cloth_lag    the same for cloth (dynamic vertices of the body layer)
  stretch                 largest cloth edge length / rest length over both clips
  pen_mm                  deepest leg-through-cloth penetration over both clips (mm): the thigh and shin
                          capsules with each bone's own body radius (dynamics.colliders.bone_capsules)
  torso_stretch           largest edge length / rest length of the body layer's chest (the quadrilateral of
                          the shoulders and hips shrunk by TORSO_SHRINK about its centre) over jumping jacks
                          (plain skinning): arms drawn over the torso that tear it when raised show far above 1
  arm_on_torso            at the jumping-jacks frame with the hands highest, fraction of the rendered body
                          layer's chest pixels (texture colour) that are skin-coloured (nearer the face's colour
                          than the torso's): arm / hand texture left on the chest; "-" when the torso is skin

and writes a contact sheet per drawing (front, side, back, and hard frames: the jumping-jacks frame
of largest secondary motion and two frames of the turn) into OUT/sheets/, plus OUT/quality.json and
OUT/quality.md.

With ``--motions`` (names of built-in clips or BVH paths; ``all``: every built-in clip and the shared BVH
files) it measures the cloth only, without rendering: for every drawing with cloth (``--extra`` adds the
extra test set) and every motion, the largest cloth edge stretch and the deepest leg penetration (mm) as
above, into OUT/cloth.json and OUT/cloth.md (drawing x motion: "stretch / pen_mm"), with the cloth
simulation's CPU-s.

    python benchmarks/bench_quality.py --out /tmp/quality [--size 384] [--frames 72] [--only NAME ...]
                                       [--hair-model hang|springs|strands] [--extra]
    python benchmarks/bench_quality.py --out /tmp/cloth --motions all --frames 90 [--extra]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from rig2wave.animate import AnimateConfig, load_motion
from rig2wave.assets.testset import EXTRA_SPECS, SPECS, write_character
from rig2wave.build import BuildConfig, build_character
from rig2wave.domain import forward_kinematics, skinning_transforms
from rig2wave.drawing import DrawingConfig
from rig2wave.dynamics import simulate_detailed
from rig2wave.dynamics.colliders import bone_capsules
from rig2wave.dynamics.config import HAIR_MODELS, DynamicsConfig
from rig2wave.evaluation import quality as Q
from rig2wave.motion.config import MotionConfig
from rig2wave.render.camera import Camera
from rig2wave.render.raster import Rasterizer
from rig2wave.render.skinning import SKINNING
from rig2wave.style.fidelity import rest_pose_fidelity
from rig2wave.style.stylize import STYLE_BUFFERS, StyleConfig, stylize

REPO = Path(__file__).resolve().parents[1]
AD = REPO.parent / "shared" / "data" / "animated_drawings" / "examples"
COLUMNS = ("hair_back", "hair_front", "torso", "head", "arm", "shin", "white", "hair_body", "frag", "ssim",
           "hair_amp", "hair_lag", "tip_lag", "swing_lag", "hair_fold", "hair_kept", "frag_motion", "cloth_amp", "cloth_lag", "stretch", "pen_mm",
           "torso_stretch", "arm_on_torso")
#: The chest region of the arm figures: the shoulders-hips quadrilateral shrunk by this fraction about its centre.
TORSO_SHRINK = 0.15
TORSO_CORNERS = ("right_arm", "left_arm", "left_up_leg", "right_up_leg")


def cases(data: Path, seed: int, only: list[str] | None, extra: bool = False):
    """(name, DrawingConfig, meta) of every drawing (``extra``: and of EXTRA_SPECS)."""
    from rig2wave.assets import example_paths

    for spec in SPECS + (EXTRA_SPECS if extra else ()):
        if only and spec.name not in only:
            continue
        files = write_character(spec, data / spec.name, seed)
        dc = DrawingConfig(image=str(files["drawing"]), mask=str(files["mask"]), joints=str(files["joints"]),
                           **{k: str(files[k]) for k in ("hair_front", "sdi_front", "sdi_back") if k in files})
        yield spec.name, dc, {"human": spec.human, "long_hair": spec.long_hair, "tuned": False}
    for name in ("char1", "char2", "char3"):
        d = AD / "characters" / name
        if d.is_dir() and (not only or name in only):
            yield name, DrawingConfig(image=str(d / "texture.png"), mask=str(d / "mask.png"),
                                      joints=str(d / "char_cfg.yaml")), {"human": True, "long_hair": False, "tuned": False}
    if not only or "example" in only:
        p = example_paths()
        yield "example", DrawingConfig(image=str(p["drawing"]), joints=str(p["joints"]), hair_front=str(p["hair_front"]),
                                       sdi_front=str(p["sdi_front"]), sdi_back=str(p["sdi_back"])), \
            {"human": True, "long_hair": True, "tuned": True}


def joint(ch, name):
    return ch.skeleton.rest_positions[ch.skeleton.names.index(name)].astype(np.float64)


def thickness(ch) -> dict[str, float]:
    """depth / width of the body layer at the chest, mid-head, mid upper arm and mid shin."""
    d = ch.drawing
    v = ch.mesh.vertices[ch.mesh.part == 0]
    mpp = ch.framing.metres_per_px
    D = cv2.distanceTransform(np.pad(d.mask, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]

    def radius_at(p, k=1.6):
        x, y = np.round(ch.framing.to_pixels(p[None])[0]).astype(int)
        H, W = D.shape
        return k * float(D[min(max(y, 0), H - 1), min(max(x, 0), W - 1)]) * mpp + 0.01

    out = {}
    chest, hips = joint(ch, "chest"), joint(ch, "hips")
    # torso: the run of the drawing's body (hair removed) row at chest height that holds the chest
    x, y = np.round(ch.framing.to_pixels(chest[None])[0]).astype(int)
    body = d.mask & ~d.hair_front if d.hair_front is not None else d.mask
    xs = np.nonzero(body[min(max(y, 0), d.mask.shape[0] - 1)])[0]
    runs = np.split(xs, np.nonzero(np.diff(xs) > 1)[0] + 1)
    run = next((r for r in runs if len(r) and r[0] <= x <= r[-1]), max(runs, key=len))
    # within the shoulders (arms held out at chest height are not torso)
    sx = sorted(float(ch.framing.to_pixels(joint(ch, k)[None])[0, 0]) for k in ("right_arm", "left_arm"))
    lo, hi = max(run[0], sx[0]), min(run[-1], sx[1])
    half = 0.5 * (hi - lo + 1) * mpp if hi > lo else 0.5 * (run[-1] - run[0] + 1) * mpp
    out["torso"] = Q.depth_width(v, hips, chest, frac=1.0, half_len=0.02, radius=1.02 * half)
    h0, h1 = joint(ch, "head"), joint(ch, "head_top")
    out["head"] = Q.depth_width(v, h0, h1, frac=0.5, half_len=0.02, radius=0.6 * float(np.linalg.norm(h1 - h0)))
    a, b = joint(ch, "right_arm"), joint(ch, "right_forearm")
    out["arm"] = Q.depth_width(v, a, b, frac=0.5, half_len=0.015, radius=radius_at(0.5 * (a + b)))
    a, b = joint(ch, "right_leg"), joint(ch, "right_foot")
    out["shin"] = Q.depth_width(v, a, b, frac=0.5, half_len=0.015, radius=radius_at(0.5 * (a + b)))
    return out


def leg_capsules(ch, world):
    """Leg capsules (thighs and shins, dynamics.colliders.bone_capsules: each bone's own body radius, the
    one the cloth collides with): rest (K, 2, 3), per frame (F, K, 2, 3) and radii (K,)."""
    caps = bone_capsules(ch)
    rest = ch.skeleton.rest_positions[caps.joints].astype(np.float64)
    return rest, world[:, :, :3, 3][:, caps.joints], caps.radius


def head_region(ch, cam: Camera, frame: int, alpha: np.ndarray, world=None) -> np.ndarray:
    """The head ellipse (head .. head_top, width 0.8 x its height) projected into a view, inside alpha;
    world: (J, 4, 4) the frame's joint transforms (None: the rest pose)."""
    ends = np.stack([joint(ch, "head"), joint(ch, "head_top")]) if world is None else \
        world[[ch.skeleton.names.index("head"), ch.skeleton.names.index("head_top")], :3, 3]
    (p0, p1), _ = cam.project(ends, frame)
    b = 0.5 * float(np.linalg.norm(p1 - p0))
    return Q.ellipse_mask(alpha.shape, 0.5 * (p0 + p1), (0.8 * b, b)) & alpha


def chest_polygon(corners: np.ndarray) -> np.ndarray:
    """(4, 2) corners of the shoulders-hips quadrilateral -> the same shrunk by TORSO_SHRINK about its mean."""
    c = corners.mean(axis=0)
    return c + (1.0 - TORSO_SHRINK) * (corners - c)


def fill_polygon(shape, pts: np.ndarray) -> np.ndarray:
    out = np.zeros(shape, np.uint8)
    cv2.fillPoly(out, [np.round(pts).astype(np.int32)], 1)
    return out > 0


def arm_figures(ch, kin: np.ndarray, world: np.ndarray, raster, cam: Camera, style) -> dict:
    """torso_stretch and arm_on_torso (see the module doc) of a character over a clip: kin (F, V, 3) plainly
    skinned vertices, world (F, J, 4, 4) its joint transforms, cam the clip's camera."""
    d, names = ch.drawing, ch.skeleton.names
    corners_px = np.stack([np.asarray(d.joints2d[k], np.float64) for k in TORSO_CORNERS])
    chest_px = fill_polygon(d.mask.shape, chest_polygon(corners_px)) & d.mask
    px = np.round(ch.framing.to_pixels(ch.mesh.vertices)).astype(int)
    H, W = d.mask.shape
    inside = (px[:, 0] >= 0) & (px[:, 0] < W) & (px[:, 1] >= 0) & (px[:, 1] < H)
    on = np.zeros(len(px), bool)
    on[inside] = chest_px[px[inside, 1], px[inside, 0]]
    out = {"torso_stretch": Q.edge_stretch(ch.mesh.vertices, kin, ch.mesh.faces, (on & (ch.mesh.part == 0)).astype(float))}
    from rig2wave.reconstruct.texture import head_region as draw_head

    hair = d.hair_front if d.hair_front is not None else np.zeros_like(d.mask)
    skin = Q.median_colour(d.image_nc, draw_head(d.mask, d.joints2d) & ~hair, 2)
    torso = Q.median_colour(d.image_nc, chest_px, 2)
    if not (np.isfinite(skin).all() and np.isfinite(torso).all()) or np.linalg.norm(skin - torso) < 40:
        out["arm_on_torso"] = None
        return out
    hands = [names.index("right_hand"), names.index("left_hand")]
    f = int(np.argmax(world[:, hands, 1, 3].mean(axis=1)))
    b = raster.render(kin[f], cam, f, STYLE_BUFFERS)
    (corners, _) = cam.project(world[f, [names.index(k) for k in TORSO_CORNERS], :3, 3], f)
    region = fill_polygon(b["alpha"].shape, chest_polygon(np.asarray(corners, np.float64)))
    region &= cv2.erode((b["part"] == 0).astype(np.uint8), np.ones((3, 3))) > 0
    out["arm_on_torso"] = Q.colour_coverage(b["color"], region, skin, [torso])
    return out


def render_views(raster, ch, verts, cam, frames, style):
    out = []
    px_per_m = cam.height / cam.view_height
    for f in frames:
        b = raster.render(verts if verts.ndim == 2 else verts[f], cam, f, STYLE_BUFFERS)
        out.append((stylize(b, ch, style, px_per_m=px_per_m), b["alpha"], b))
    return out


def hair_on_body(b: dict, hair_rgb, others, head: np.ndarray) -> float:
    """Fraction of the body layer's pixels (part 0, eroded 1 px) outside the head region ``head`` (the
    scalp is hair-coloured by design, HLM) whose texture colour is hair's."""
    body = (cv2.erode((b["part"] == 0).astype(np.uint8), np.ones((3, 3))) > 0) & ~head
    return Q.colour_coverage(b["color"], body, hair_rgb, others)


def hair_chains(res):
    """(simulated, rigid) joints (F, C, D+1, 3) of the hair chains of a DynamicsResult, None without any."""
    if res.rig is None:
        return None
    hair = np.array([res.rig.regions[int(r)].kind == "hair" for r in res.rig.chains.region], bool)
    if not hair.any():
        return None
    return res.joints[:, hair], res.kin_joints[:, hair]


def label(img, text):
    img = img.copy()
    cv2.putText(img, text, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (200, 0, 0), 1, cv2.LINE_AA)
    return img


def evaluate(name, dc, meta, args, sheets: Path) -> dict:
    ch = build_character(BuildConfig(drawing=dc))
    d = ch.drawing
    row: dict = {"name": name, **meta}
    row.update(thickness(ch))
    row["ssim"] = rest_pose_fidelity(ch)["ssim"]
    style = StyleConfig()
    S = args.size
    rest = ch.mesh.vertices
    cam = Camera.fit(S, S, rest)
    cam = dataclasses.replace(cam, azimuth_deg=np.array([0.0, 90.0, 180.0], np.float32))
    hair_rgb = skin_rgb = None
    if d.hair_front is not None and d.hair_front.any():
        hair_rgb = Q.median_colour(d.image_nc, d.hair_front, 3)
        from rig2wave.reconstruct.texture import head_region as draw_head

        face = draw_head(d.mask, d.joints2d) & ~d.hair_front
        skin_rgb = Q.median_colour(d.image_nc, face, 2)
    white_ref = Q.near_white_fraction(d.image, cv2.erode(d.mask.astype(np.uint8), np.ones((3, 3))) > 0)
    tiles, whites = [], []
    with Rasterizer(S, S) as raster:
        raster.set_character(ch)
        views = render_views(raster, ch, rest, cam, [0, 1, 2], style)
        others = [skin_rgb] if skin_rgb is not None and np.isfinite(skin_rgb).all() else []
        hair_body = [] if hair_rgb is None else [
            hair_on_body(views[0][2], hair_rgb, others, head_region(ch, cam, 0, views[0][1]))]
        for (img, alpha, _), t in zip(views, ("front", "side 90", "back 180")):
            tiles.append(label(img, t))
            whites.append(Q.near_white_fraction(img, cv2.erode(alpha.astype(np.uint8), np.ones((3, 3))) > 0))
        if hair_rgb is not None:
            row["hair_front"] = Q.colour_coverage(views[0][0], head_region(ch, cam, 0, views[0][1]), hair_rgb, others)
            row["hair_back"] = Q.colour_coverage(views[2][0], head_region(ch, cam, 2, views[2][1]), hair_rgb, others)
        stretch, pen, frag_m = 1.0, 0.0, 0
        for mname in ("jumping_jacks", "spin"):
            src = str(AD / "bvh" / "cmu1" / "jumping_jacks.bvh") if mname == "jumping_jacks" else "spin"
            if mname == "jumping_jacks" and not Path(src).is_file():
                src = "jump"
            acfg = AnimateConfig(motion=MotionConfig(end=args.frames, fps=30.0))
            m = load_motion(src, ch, acfg)
            world = forward_kinematics(ch.skeleton, m)
            kin = SKINNING["lbs"](rest, ch.skin_joints, ch.skin_weights, skinning_transforms(ch.skeleton, world))
            res = simulate_detailed(ch, world, kin, m.fps, DynamicsConfig(hair_model=args.hair_model))
            dyn = res.vertices
            mcam = Camera.fit(S, S, rest, kin[::4].reshape(-1, 3), num_frames=len(kin))
            px_per_m = mcam.height / mcam.view_height
            hair_w = np.where(ch.mesh.part == 1, res.weight, 0.0)
            cloth_w = np.where(ch.mesh.part == 0, res.weight, 0.0)
            hc = hair_chains(res)
            if mname == "jumping_jacks":
                row.update(arm_figures(ch, kin, world, raster, mcam, style))
                for key, w in (("hair", hair_w), ("cloth", cloth_w)):
                    al = Q.amplitude_lag(dyn, kin, w, m.fps, px_per_m)
                    row[f"{key}_amp"], row[f"{key}_lag"] = al["amplitude_px"], al["lag_s"]
                if hc is not None:
                    tips = hc[0][:, :, -1], hc[1][:, :, -1]
                    row["tip_lag"] = Q.strand_lag(*tips, m.fps)["lag_s"]
                    row["swing_lag"] = Q.strand_lag(*tips, m.fps, axes=(0,))["lag_s"]
            if hc is not None:
                row["hair_fold"] = min(row.get("hair_fold", 1.0), Q.strand_fold(*hc))
            if (cloth_w >= 0.5).any():
                stretch = max(stretch, Q.edge_stretch(rest, dyn, ch.mesh.faces, cloth_w))
                c = cloth_w >= 0.5
                pen = max(pen, Q.penetration(rest[c], dyn[::2, c], *leg_capsules(ch, world[::2])))
            F = len(dyn)
            if mname == "jumping_jacks":
                disp = np.abs(dyn - kin).reshape(F, -1).max(axis=1)
                hard = [int(np.argmax(disp))] if disp.max() > 0 else [F // 2]
            else:
                hard = [F // 4, F // 2]
            check = sorted(set(range(0, F, max(1, F // 8))) | set(hard))
            worst = (-1.0, None)  # the frame whose body shows the most hair colour is a hard frame too
            kept = mname == "jumping_jacks" and bool((ch.mesh.part == 1).any())  # hair_kept's frames
            if kept:
                rigid_hair = [max(int((raster.render(kin[f], mcam, f, ("part",))["part"] == 1).sum()), 1) for f in check]
            for i, (f, (img, alpha, b)) in enumerate(zip(check, render_views(raster, ch, dyn, mcam, check, style))):
                if kept:
                    row["hair_kept"] = min(row.get("hair_kept", np.inf), float((b["part"] == 1).sum()) / rigid_hair[i])
                frag_m = max(frag_m, Q.line_fragments(img, d.line_color, alpha))
                if hair_rgb is not None:
                    hair_body.append(hair_on_body(b, hair_rgb, others, head_region(ch, mcam, f, alpha, world[f])))
                    if f not in hard and hair_body[-1] > worst[0]:
                        worst = (hair_body[-1], label(img, f"{mname} f{f} hair_body"))
                whites.append(Q.near_white_fraction(img, cv2.erode(alpha.astype(np.uint8), np.ones((3, 3))) > 0))
                if f in hard:
                    tiles.append(label(img, f"{mname} f{f}"))
            if mname == "jumping_jacks" and worst[1] is not None:
                tiles.append(worst[1])
        row["stretch"], row["pen_mm"] = stretch, pen * 1000.0
    row["white"] = max(whites) - white_ref
    row["hair_body"] = max(hair_body) - hair_body[0] if hair_body else None
    frag_r = Q.line_fragments(views[0][0], d.line_color, views[0][1])
    frag_d = Q.line_fragments(d.image, d.line_color, d.mask)
    row["frag"] = frag_r / max(frag_d, 1)
    row["frag_motion"] = frag_m / max(frag_d, 1)
    sheet = np.concatenate([cv2.resize(t, (256, 256), interpolation=cv2.INTER_AREA) for t in tiles], axis=1)
    cv2.imwrite(str(sheets / f"{name}.png"), sheet[..., ::-1])
    return row


#: the shared BVH files of ``--motions all`` (under AD / "bvh"), when present
SHARED_BVH = ("cmu1/jumping_jacks.bvh", "fair1/dab.bvh", "fair1/jumping.bvh")


def motion_list(names: list[str]) -> list[tuple[str, str]]:
    """(label, source) of the ``--motions`` names: built-in clip names and BVH paths; ``all``: every built-in
    clip and the SHARED_BVH files that exist."""
    from rig2wave.motion.library import BUILTIN

    out = []
    for n in names:
        if n == "all":
            out += [(k, k) for k in BUILTIN]
            out += [(Path(b).stem, str(AD / "bvh" / b)) for b in SHARED_BVH if (AD / "bvh" / b).is_file()]
        else:
            out.append((Path(n).stem if n.endswith(".bvh") else n, n))
    return list(dict(out).items())


def cloth_figures(ch, motion: str, frames: int) -> dict | None:
    """stretch and pen_mm (module doc) of the cloth of ``ch`` in one motion (``frames`` frames at 30 fps),
    with the dynamics' CPU-s; None when the character simulates no cloth."""
    acfg = AnimateConfig(motion=MotionConfig(end=frames, fps=30.0))
    m = load_motion(motion, ch, acfg)
    world = forward_kinematics(ch.skeleton, m)
    rest = ch.mesh.vertices
    kin = SKINNING["lbs"](rest, ch.skin_joints, ch.skin_weights, skinning_transforms(ch.skeleton, world))
    t0 = resource.getrusage(resource.RUSAGE_SELF)
    res = simulate_detailed(ch, world, kin, m.fps, DynamicsConfig())
    t1 = resource.getrusage(resource.RUSAGE_SELF)
    cloth_w = np.where(ch.mesh.part == 0, res.weight, 0.0)
    c = cloth_w >= 0.5
    if not c.any():
        return None
    return {"stretch": Q.edge_stretch(rest, res.vertices, ch.mesh.faces, cloth_w),
            "pen_mm": 1000.0 * Q.penetration(rest[c], res.vertices[:, c], *leg_capsules(ch, world)),
            "cpu_s": (t1.ru_utime - t0.ru_utime) + (t1.ru_stime - t0.ru_stime)}


def cloth_table(rows: list[dict], motions: list[str]) -> str:
    lines = ["| drawing | " + " | ".join(motions) + " | worst | CPU-s |", "|" + "---|" * (len(motions) + 3)]
    for r in rows:
        cells = [f"{r[m]['stretch']:.2f} / {r[m]['pen_mm']:.1f}" for m in motions]
        worst = f"{max(r[m]['stretch'] for m in motions):.2f} / {max(r[m]['pen_mm'] for m in motions):.1f}"
        lines.append(f"| {r['name']} | " + " | ".join(cells) + f" | {worst} | {sum(r[m]['cpu_s'] for m in motions):.1f} |")
    return "\n".join(lines)


def cloth_main(args, out: Path) -> int:
    """``--motions``: the cloth table (module doc)."""
    motions = motion_list(args.motions)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, dc, meta in cases(Path(tmp), args.seed, args.only, args.extra):
            ch = build_character(BuildConfig(drawing=dc))
            row: dict = {"name": name}
            for label_, src in motions:
                fig = cloth_figures(ch, src, args.frames)
                if fig is None:
                    break
                row[label_] = fig
                print(f"{name} {label_}: stretch {fig['stretch']:.2f} pen {fig['pen_mm']:.1f} mm "
                      f"({fig['cpu_s']:.1f} CPU-s)", file=sys.stderr)
            else:
                rows.append(row)
    (out / "cloth.json").write_text(json.dumps(rows, indent=1, default=float) + "\n")
    md = cloth_table(rows, [m for m, _ in motions])
    (out / "cloth.md").write_text(md + "\n")
    print(md)
    return 0


def fmt(v, digits: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def table(rows: list[dict]) -> str:
    head = "| drawing | " + " | ".join(COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for r in rows:
        lines.append(f"| {r['name']} | " + " | ".join(fmt(r.get(c), 3 if c in ("white", "hair_body", "arm_on_torso") else 2) for c in COLUMNS) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="folder for quality.json, quality.md and sheets/")
    ap.add_argument("--size", type=int, default=384)
    ap.add_argument("--frames", type=int, default=72, help="frames of each clip (30 fps)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--hair-model", default=DynamicsConfig.hair_model, choices=HAIR_MODELS, help="DynamicsConfig.hair_model")
    ap.add_argument("--extra", action="store_true", help="also the extra test set (testset --extra)")
    ap.add_argument("--motions", nargs="+", default=None,
                    help="cloth only, no rendering: these motions (built-in names, BVH paths, or all)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.motions:
        out.mkdir(parents=True, exist_ok=True)
        return cloth_main(args, out)
    sheets = out / "sheets"
    sheets.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, dc, meta in cases(Path(tmp), args.seed, args.only, args.extra):
            t0 = resource.getrusage(resource.RUSAGE_SELF)
            row = evaluate(name, dc, meta, args, sheets)
            t1 = resource.getrusage(resource.RUSAGE_SELF)
            row["cpu_s"] = (t1.ru_utime - t0.ru_utime) + (t1.ru_stime - t0.ru_stime)
            rows.append(row)
            print(f"{name}: " + ", ".join(f"{c}={fmt(row.get(c))}" for c in COLUMNS) + f"  ({row['cpu_s']:.1f} CPU-s)",
                  file=sys.stderr)
    (out / "quality.json").write_text(json.dumps(rows, indent=1, default=float) + "\n")
    md = table(rows)
    (out / "quality.md").write_text(md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
