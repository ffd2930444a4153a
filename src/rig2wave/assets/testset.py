"""A varied, procedurally drawn test set of characters (deterministic from a seed; numpy + OpenCV).

``python -m rig2wave.assets.testset OUT_DIR [--seed N]`` writes one folder per character::

    OUT_DIR/<name>/drawing.png     (512, 512, 3) RGB drawing (white or paper background)
                   mask.png        the silhouette (255 = character)
                   hair_front.png  S_front_hair (only when the character has hair)
                   sdi_front.png, sdi_back.png   SDI masks M (hair below the chin, cloth below the waist)
                   char_cfg.yaml   the joints as drawn, AnimatedDrawings' format
                   spec.json       the character's description (hair, outfit, arms, line, paper, pencil)

The set covers long, short, bob, pigtails, bun and ponytail hair; dresses, skirts, trousers and capes;
stick figures; A-pose, raised, crossed and hidden arms; thin and thick lines of several colours; plain
and paper backgrounds; solid and pencil lines. It is generated (about 0.05 s a character), not
committed: tests and ``benchmarks/bench_quality.py`` draw it into a temporary folder. Nothing here is
tuned to one drawing: every character is drawn by the same painter from a :class:`Spec`, with its
proportions and colours jittered by the seed.

Parts are painted back to front, each filled and then outlined inside its own boundary (as
:mod:`rig2wave.assets.make_example` does), so later parts cover earlier parts' lines.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import cv2
import numpy as np

from rig2wave.assets.make_example import SIZE, _ellipse, _limb, _poly

HAIR_STYLES = ("none", "long", "short", "bob", "pigtails", "bun", "ponytail")
OUTFITS = ("dress", "skirt", "trousers", "cape", "stick")
ARM_POSES = ("apose", "raised", "up", "both_raised", "crossed", "hidden")
#: Hair styles whose hair covers the back of the head down to (at least) the neck.
LONG_HAIR = ("long", "bob", "pigtails")


#: the Spec fields that place the finished drawing on its page (``Spec.placed``: any differs from its default)
PLACEMENT = ("page_w", "page_h", "sx", "sy", "lean_deg", "at_x", "at_y")


@dataclass(frozen=True)
class Spec:
    """One test character. line_rgb: outline colour; line_px: outline width (px); paper: drawn on
    textured paper; pencil: broken, grainy lines plus hatching; hidden arms are covered by the hair
    (long hair) or the cape."""

    name: str
    hair: str = "long"
    outfit: str = "dress"
    arms: str = "apose"
    line_px: float = 3.0
    line_rgb: tuple[int, int, int] = (38, 30, 48)
    paper: bool = False
    pencil: bool = False
    # body plan and page (EXTRA_SPECS): head radius and arm length factors, a stripe colour on the shirt,
    # then the finished 512-px drawing placed on a page_w x page_h page: scaled by (sx, sy) about the feet,
    # turned by lean_deg (a side-leaning pose), its feet at (at_x, at_y) x the page; saved as "png", "rgba"
    # (transparent background) or "jpeg" (with sensor noise)
    head: float = 1.0
    arm: float = 1.0
    stripes: bool = False
    page_w: int = SIZE
    page_h: int = SIZE
    sx: float = 1.0
    sy: float = 1.0
    lean_deg: float = 0.0
    at_x: float = 0.5
    at_y: float = 0.9
    save_as: str = "png"

    @property
    def placed(self) -> bool:
        return any(getattr(self, f.name) != f.default for f in fields(self) if f.name in PLACEMENT)

    @property
    def human(self) -> bool:
        return self.outfit != "stick"

    @property
    def long_hair(self) -> bool:
        return self.hair in LONG_HAIR


#: The default test set: 15 characters.
SPECS: tuple[Spec, ...] = (
    Spec("long_dress", "long", "dress", "apose", 3.0, (38, 30, 48)),
    Spec("short_trousers", "short", "trousers", "apose", 1.5, (10, 10, 10)),
    Spec("bob_skirt_raised", "bob", "skirt", "raised", 4.0, (90, 50, 30)),
    Spec("pigtails_dress_crossed", "pigtails", "dress", "crossed", 2.0, (30, 40, 90), paper=True),
    Spec("bun_trousers_hidden", "bun", "trousers", "hidden", 5.0, (20, 20, 20), pencil=True),
    Spec("ponytail_skirt", "ponytail", "skirt", "apose", 3.0, (40, 70, 160), paper=True),
    Spec("long_cape_hidden", "long", "cape", "hidden", 3.0, (60, 30, 30)),
    Spec("stick_apose", "none", "stick", "apose", 7.0, (15, 15, 15)),
    Spec("stick_raised", "none", "stick", "raised", 7.0, (30, 30, 120), paper=True),
    Spec("stick_arm_up", "none", "stick", "up", 6.0, (120, 20, 20)),
    Spec("long_trousers_raised", "long", "trousers", "both_raised", 2.5, (80, 80, 80), pencil=True),
    Spec("short_cape_crossed", "short", "cape", "crossed", 2.5, (120, 40, 30)),
    Spec("long_dress_hidden", "long", "dress", "hidden", 3.5, (50, 35, 25), paper=True, pencil=True),
    Spec("bob_dress_thick", "bob", "dress", "apose", 6.0, (20, 60, 30)),
    Spec("pigtails_trousers_raised", "pigtails", "trousers", "both_raised", 1.5, (0, 0, 0)),
)

#: Drawings and body plans beyond the default set (``--extra``): chibi heads, long arms, very wide and short
#: or tall and thin bodies, a side-leaning pose, a striped shirt, off-centre and border-touching placements,
#: 128- and 2000-px pages, a transparent PNG and a noisy JPEG.
EXTRA_SPECS: tuple[Spec, ...] = (
    Spec("chibi_bob_dress", "bob", "dress", "apose", 3.0, (40, 30, 40), head=1.6),
    Spec("long_arms_trousers", "short", "trousers", "apose", 2.5, (20, 20, 40), arm=1.45),
    Spec("wide_short_skirt", "ponytail", "skirt", "raised", 3.0, (30, 30, 30), sx=1.45, sy=0.7, at_y=0.92),
    Spec("tall_thin_trousers", "short", "trousers", "apose", 2.0, (10, 10, 10), sx=0.6, sy=1.05, at_y=0.97),
    Spec("leaning_long_dress", "long", "dress", "apose", 3.0, (38, 30, 48), lean_deg=14.0),
    Spec("striped_shirt_trousers", "bun", "trousers", "raised", 2.5, (30, 30, 60), stripes=True),
    Spec("offcentre_wide_page", "short", "skirt", "apose", 3.0, (50, 20, 20), page_w=1100, page_h=700, sx=1.2,
         sy=1.2, at_x=0.22, at_y=0.95),
    Spec("touching_border", "bob", "trousers", "apose", 3.0, (20, 20, 20), sx=1.2, sy=1.25, at_y=1.0),
    Spec("tiny_128", "long", "dress", "apose", 3.0, (38, 30, 48), page_w=128, page_h=128, sx=0.25, sy=0.25),
    Spec("huge_2000", "pigtails", "skirt", "apose", 3.0, (30, 40, 90), page_w=2000, page_h=2000, sx=3.9, sy=3.9),
    Spec("transparent_rgba", "short", "dress", "raised", 3.0, (20, 20, 20), save_as="rgba"),
    Spec("noisy_jpeg", "bob", "skirt", "raised", 3.0, (90, 50, 30), save_as="jpeg"),
)

_HAIR_COLOURS = [(122, 72, 44), (40, 32, 30), (226, 186, 96), (176, 70, 40), (70, 50, 120), (150, 150, 160)]
_SKIN = [(250, 214, 182), (224, 172, 130), (170, 120, 84), (255, 226, 200)]
_CLOTH = [(214, 64, 98), (64, 120, 200), (80, 160, 90), (240, 180, 40), (150, 80, 170), (230, 110, 50),
          (60, 170, 170)]
_SHOE = [(58, 84, 160), (60, 40, 30), (30, 30, 30), (170, 40, 40)]


@dataclass
class Drawn:
    """A painted character. image (H, W, 3) uint8; mask, hair_front, sdi_front, sdi_back (H, W) bool;
    joints: AnimatedDrawings joint -> (x, y) px; colours: part name -> RGB fill."""

    image: np.ndarray
    mask: np.ndarray
    hair_front: np.ndarray
    sdi_front: np.ndarray
    sdi_back: np.ndarray
    joints: dict[str, tuple[float, float]]
    colours: dict[str, tuple[int, int, int]]


def _layout(rng: np.random.Generator, head: float = 1.0) -> dict[str, float]:
    """Jittered proportions (px) of a 512 px character; ``head`` scales the head (a chibi's 1.6: the body below
    it gets shorter, the feet stay)."""
    u = lambda a, b: float(rng.uniform(a, b))
    L = {"cx": u(246, 266), "head_y": u(96, 112), "head_rx": u(48, 60), "head_ry": u(52, 62),
         "shoulder_w": u(40, 52), "hip_w": u(24, 32), "limb_w": u(20, 28), "leg_w": u(22, 30),
         "foot_y": u(452, 470)}
    if head != 1.0:
        L["head_y"] += (head - 1.0) * L["head_ry"] * 0.8
        L["head_rx"] *= head
        L["head_ry"] *= head
        L["trunk"] = 140.0 / head ** 0.5  # a chibi's shorter trunk (and legs)
    return L


def _joints(spec: Spec, L: dict[str, float]) -> dict[str, tuple[float, float]]:
    """AnimatedDrawings joints (px) for the layout and the arm pose (the character's right is image-left)."""
    cx, hy = L["cx"], L["head_y"]
    chin = hy + L["head_ry"]
    sy = chin + 36
    hip_y = sy + L.get("trunk", 140.0)
    foot_y = L["foot_y"]
    knee_y = 0.5 * (hip_y + foot_y)
    sw, hw = L["shoulder_w"], L["hip_w"]
    J = {"root": (cx, hip_y), "hip": (cx, hip_y), "torso": (cx, sy + 40), "neck": (cx, hy)}
    for side, s in (("right", -1.0), ("left", 1.0)):
        pose = spec.arms
        if pose == "both_raised" or (pose == "raised" and side == "right"):
            e, h = (sw + 40, -52), (sw + 58, -124)
        elif pose == "up" and side == "right":  # straight up beside the head, the hand above it
            e, h = (sw + 22, -78), (sw + 30, -196)
        elif pose == "crossed":
            e, h = (sw + 16, 72), (-32, 54)
        elif pose == "hidden":
            e, h = (sw + 6, 62), (sw + 10, 124)
        else:
            e, h = (sw + 48, 58), (sw + 92, 112)
        if spec.arm != 1.0:  # longer (or shorter) arms: the same directions from the shoulder
            e, h = (sw + (e[0] - sw) * spec.arm, e[1] * spec.arm), (sw + (h[0] - sw) * spec.arm, h[1] * spec.arm)
        J[f"{side}_shoulder"] = (cx + s * sw, sy)
        J[f"{side}_elbow"] = (cx + s * e[0], sy + e[1])
        J[f"{side}_hand"] = (cx + s * h[0], sy + h[1])
        J[f"{side}_hip"] = (cx + s * hw, hip_y + 2)
        J[f"{side}_knee"] = (cx + s * (hw + 12), knee_y)
        J[f"{side}_foot"] = (cx + s * (hw + 24), foot_y - 12)
    return J


def _mirror_x(m: np.ndarray, cx: float) -> np.ndarray:
    """A mask mirrored about the vertical line x = cx (nearest pixel)."""
    W = m.shape[1]
    src = np.clip(np.round(2 * cx - np.arange(W)).astype(int), 0, W - 1)
    out = m[:, src]
    out[:, (2 * cx - np.arange(W) < 0) | (2 * cx - np.arange(W) > W - 1)] = False
    return out


def _parts(spec: Spec, L: dict[str, float], J: dict[str, tuple[float, float]], rng: np.random.Generator):
    """(name, mask, colour key, kind) back to front; kind in hair_back, hair, body, cloth, face."""
    cx, hy, rx, ry = L["cx"], L["head_y"], L["head_rx"], L["head_ry"]
    P = {k: np.asarray(v, np.float64) for k, v in J.items()}
    chin = hy + ry
    sy = P["right_shoulder"][1]
    hip_y = P["root"][1]
    ph = float(rng.uniform(0, 6.28))
    parts: list[tuple[str, np.ndarray, str, str]] = []
    add = lambda n, m, c, k: parts.append((n, m, c, k))
    head = _ellipse((cx, hy), (rx, ry), 1.0, ph)

    if spec.outfit == "stick":
        w = spec.line_px
        lines = np.zeros((SIZE, SIZE), bool)
        for chain in (("neck", "torso", "hip"), ("right_hand", "right_elbow", "right_shoulder", "left_shoulder",
                                                 "left_elbow", "left_hand"),
                      ("right_foot", "right_knee", "right_hip", "left_hip", "left_knee", "left_foot")):
            lines |= _limb([P[k] for k in chain], w)
        lines |= _limb([(cx, chin - 2), P["torso"]], w)
        lines &= ~_ellipse((cx, hy), (rx - w, ry - w))
        add("body_lines", lines, "line", "body")
        add("head", head, "paper", "body")
        # the head outline comes from the part's own outline band; a face of dots
        add("eyes", _ellipse((cx - 0.35 * rx, hy - 6), (5, 6)) | _ellipse((cx + 0.35 * rx, hy - 6), (5, 6)),
            "line", "face")
        return parts

    long_end = {"long": sy + 120, "bob": chin + 8, "pigtails": sy + 70}
    if spec.hair in ("long", "bob"):
        back = _ellipse((cx, hy - 4), (rx + 14, ry + 12), 1.5, ph) | _poly(
            [(cx - rx - 12, hy), (cx + rx + 12, hy), (cx + rx + 20, long_end[spec.hair] - 30),
             (cx + rx + 6, long_end[spec.hair]), (cx, long_end[spec.hair] - 12),
             (cx - rx - 6, long_end[spec.hair]), (cx - rx - 20, long_end[spec.hair] - 30)], 1.5, ph + 1)
        add("hair_back", back, "hair", "hair_back")
    elif spec.hair == "pigtails":
        for s in (-1, 1):
            add(f"tail_{s}", _limb([(cx + s * (rx + 4), hy - 10), (cx + s * (rx + 22), hy + 40),
                                    (cx + s * (rx + 28), long_end["pigtails"])], 30, 1.2, ph + s), "hair", "hair_back")
    elif spec.hair == "ponytail":
        add("ponytail", _limb([(cx + 0.6 * rx, hy - 20), (cx + rx + 24, hy + 30), (cx + rx + 26, sy + 50)],
                              34, 1.2, ph), "hair", "hair_back")
    elif spec.hair == "bun":
        add("bun", _ellipse((cx, hy - ry - 10), (28, 24), 1.0, ph), "hair", "hair_back")

    if spec.outfit == "cape":
        add("cape_back", _poly([(cx - 34, sy - 8), (cx + 34, sy - 8), (cx + 96, hip_y + 90),
                                (cx - 96, hip_y + 90)], 1.5, ph), "cape", "cloth")
    legs = {}
    for side in ("right", "left"):
        legs[side] = _limb([P[f"{side}_hip"] + (0, -12), P[f"{side}_knee"], P[f"{side}_foot"]], L["leg_w"], 1.0, ph)
        add(f"leg_{side}", legs[side], "skin", "body")
        s = -1 if side == "right" else 1
        add(f"shoe_{side}", _ellipse((P[f"{side}_foot"][0] + s * 6, P[f"{side}_foot"][1] + 10), (24, 13), 1.0, ph),
            "shoe", "body")
    add("neck", _poly([(cx - 15, chin - 10), (cx + 15, chin - 10), (cx + 15, sy + 4), (cx - 15, sy + 4)]),
        "skin", "body")
    sw = L["shoulder_w"]
    if spec.outfit == "trousers":
        for side in ("right", "left"):
            add(f"trouser_{side}", _limb([P[f"{side}_hip"] + (0, -16), P[f"{side}_knee"],
                                          P[f"{side}_foot"] + (0, -14)], L["leg_w"] + 8, 1.0, ph), "cloth2", "body")
        add("pelvis", _poly([(cx - sw + 8, hip_y - 30), (cx + sw - 8, hip_y - 30), (cx + sw - 2, hip_y + 14),
                             (cx - sw + 2, hip_y + 14)], 1.0, ph), "cloth2", "body")
    elif spec.outfit in ("skirt", "dress", "cape"):
        flare = 64 if spec.outfit == "dress" else 48
        hem_y = hip_y + (64 if spec.outfit == "dress" else 44)
        hem = [(cx + flare - 2 * flare * k / 8, hem_y + (6 if k % 2 else -2)) for k in range(9)]
        add("skirt", _poly([(cx - sw + 6, hip_y - 40), (cx + sw - 6, hip_y - 40)] + hem, 1.2, ph),
            "cloth" if spec.outfit == "dress" else "cloth2", "cloth")
    add("torso", _poly([(cx - sw + 10, sy - 12), (cx + sw - 10, sy - 12), (cx + sw + 4, sy), (cx + sw - 4, hip_y - 20),
                        (cx - sw + 4, hip_y - 20), (cx - sw - 4, sy)], 1.2, ph), "cloth", "body")

    def arms():
        for side in ("right", "left"):
            add(f"arm_{side}", _limb([P[f"{side}_shoulder"], P[f"{side}_elbow"], P[f"{side}_hand"]],
                                     L["limb_w"], 1.0, ph), "skin", "body")
            add(f"sleeve_{side}", _limb([P[f"{side}_shoulder"], P[f"{side}_shoulder"]
                                         + 0.35 * (P[f"{side}_elbow"] - P[f"{side}_shoulder"])],
                                        L["limb_w"] + 10, 1.0, ph), "cloth", "body")
            add(f"hand_{side}", _ellipse(P[f"{side}_hand"], (14, 15), 1.0, ph), "skin", "body")

    if spec.arms != "crossed":
        arms()
    add("head", head, "skin", "body")
    if spec.hair != "none":
        cap_y = hy - 0.25 * ry if spec.hair != "short" else hy - 0.4 * ry
        fringe = [(cx + rx + 10, cap_y)] + [(cx + rx - 2 * rx * k / 6, cap_y - (14 if k % 2 else 0)) for k in range(7)]
        cap = head & _poly([(cx - rx - 10, hy - ry - 20), (cx + rx + 10, hy - ry - 20)] + fringe[::-1]
                           + [(cx - rx - 10, cap_y)], 1.0, ph)
        if spec.hair in ("long", "bob"):  # side locks framing the face
            for s in (-1, 1):
                cap |= head & _poly([(cx + s * rx, hy - 20), (cx + s * (rx - 14), hy - 10),
                                     (cx + s * (rx - 8), chin - 6), (cx + s * (rx + 4), chin)])
        add("bangs", cap, "hair", "hair")
    # face: fills only
    add("eyes", _ellipse((cx - 0.38 * rx, hy + 2), (6, 8)) | _ellipse((cx + 0.38 * rx, hy + 2), (6, 8)), "line", "face")
    mouth = np.zeros((SIZE, SIZE), np.uint8)
    cv2.ellipse(mouth, (int(cx), int(hy + 0.45 * ry)), (12, 7), 0, 20, 160, 1, 3)
    add("mouth", mouth > 0, "mouth", "face")
    if spec.arms == "crossed":
        arms()
    if spec.arms == "hidden" and spec.hair == "long":  # strands hanging in front of the shoulders and arms
        for s in (-1, 1):
            add(f"strand_{s}", _poly([(cx + s * (rx - 10), chin - 20), (cx + s * (rx + 14), chin - 20),
                                      (cx + s * (sw + 30), sy + 130), (cx + s * (sw - 6), sy + 110)], 1.2, ph + s),
                "hair", "hair")
    if spec.outfit == "cape" and spec.arms == "hidden":  # a cloak closed over the arms
        add("cloak", _poly([(cx - 30, sy - 10), (cx + 30, sy - 10), (cx + sw + 44, hip_y + 30),
                            (cx - sw - 44, hip_y + 30)], 1.2, ph), "cape", "cloth")
    return parts


def _paper(rng: np.random.Generator) -> np.ndarray:
    """(H, W) float32 paper grain around 1 (low-frequency blotches plus fibre noise)."""
    low = cv2.GaussianBlur(rng.normal(0, 1, (SIZE, SIZE)).astype(np.float32), (0, 0), 24)
    low /= max(float(np.abs(low).max()), 1e-6)
    fibre = cv2.GaussianBlur(rng.normal(0, 1, (SIZE, SIZE)).astype(np.float32), (0, 0), 0.8)
    return 1.0 + 0.03 * low + 0.025 * fibre


def draw(spec: Spec, seed: int = 0) -> Drawn:
    """Paint one character (deterministic for (spec, seed))."""
    rng = np.random.default_rng([seed, sum(map(ord, spec.name))])
    L = _layout(rng, spec.head)
    J = _joints(spec, L)
    pick = lambda pal: tuple(int(c) for c in pal[int(rng.integers(len(pal)))])
    colours = {"hair": pick(_HAIR_COLOURS), "skin": pick(_SKIN), "cloth": pick(_CLOTH), "shoe": pick(_SHOE),
               "line": tuple(spec.line_rgb), "mouth": (196, 60, 72), "paper": (255, 255, 255)}
    colours["cloth2"] = pick([c for c in _CLOTH if c != colours["cloth"]])
    colours["cape"] = pick([c for c in _CLOTH if c not in (colours["cloth"], colours["cloth2"])])
    if spec.stripes:
        colours["stripe"] = pick([c for c in _CLOTH if c not in (colours["cloth"], colours["cloth2"])])
    parts = _parts(spec, L, J, rng)
    if spec.stripes:  # horizontal stripes of another colour on the shirt, outlined like any part
        torso = next(m for name, m, _, _ in parts if name == "torso")
        k = next(i for i, p in enumerate(parts) if p[0] == "torso") + 1
        band = (np.arange(SIZE)[:, None] // 14) % 2 == 1
        parts.insert(k, ("stripes", torso & band, "stripe", "body"))
    img = np.full((SIZE, SIZE, 3), 255.0, np.float32)
    labels = np.full((SIZE, SIZE), -1, np.int16)
    line = np.zeros((SIZE, SIZE), bool)
    pencil_noise = cv2.GaussianBlur(rng.uniform(0, 1, (SIZE, SIZE)).astype(np.float32), (0, 0), 2.0)
    pencil_noise = (pencil_noise - pencil_noise.min()) / max(float(np.ptp(pencil_noise)), 1e-6)
    lw = spec.line_px
    for k, (name, m, ckey, kind) in enumerate(parts):
        img[m] = colours[ckey]
        labels[m] = k
        line[m] = False
        if kind == "face" or ckey == "line":
            continue
        dist = cv2.distanceTransform(np.pad(m, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
        band = m & (dist <= lw)
        if spec.pencil:  # broken strokes: gaps where the smooth noise is low
            band &= pencil_noise > 0.28
        line |= band
        img[band] = colours["line"]
        if spec.pencil and kind in ("hair", "hair_back", "cloth"):  # hatching in a darker shade of the fill
            yy, xx = np.mgrid[0:SIZE, 0:SIZE]
            hatch = m & ((xx + yy) % 9 == 0) & (dist > lw + 2)
            img[hatch] = np.asarray(colours[ckey], np.float32) * 0.72
    mask = labels >= 0
    if spec.paper:
        img *= _paper(rng)[..., None]
        img[~mask] = img[~mask] * np.array([0.96, 0.93, 0.86], np.float32)
    if spec.pencil:  # graphite grain on the lines
        img[line] += rng.normal(0, 18, (int(line.sum()), 1)).astype(np.float32)
    image = np.clip(np.round(img), 0, 255).astype(np.uint8)

    kinds = np.array([p[3] for p in parts] + ["none"])
    vis_kind = kinds[labels]  # labels == -1 picks the trailing "none"
    hair_front = np.isin(vis_kind, ["hair", "hair_back"]) & mask
    rows = np.arange(SIZE)[:, None]
    chin = L["head_y"] + L["head_ry"]
    waist = J["root"][1] - 10
    hair_full = np.zeros_like(mask)
    cloth_full = np.zeros_like(mask)
    for name, m, _, kind in parts:
        if kind in ("hair", "hair_back"):
            hair_full |= m
        if kind == "cloth":
            cloth_full |= m
    cloth_vis = (vis_kind == "cloth") & mask
    sdi_front = (hair_front & (rows > chin)) | (cloth_vis & (rows > waist))
    sdi_back = (hair_full & (rows > chin)) | (cloth_full & (rows > waist))
    d = Drawn(image, mask, hair_front, sdi_front, sdi_back, J, colours)
    if spec.placed:
        d = _place(d, spec)
    if spec.save_as == "jpeg":  # sensor noise, then what a JPEG at quality 60 keeps of it
        noisy = np.clip(d.image + rng.normal(0, 5, d.image.shape), 0, 255).astype(np.uint8)
        d.image = cv2.imdecode(cv2.imencode(".jpg", noisy[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 60])[1],
                               cv2.IMREAD_COLOR)[..., ::-1].copy()
    return d


def _place(d: Drawn, spec: Spec) -> Drawn:
    """The 512-px drawing on a page_w x page_h page: scaled by (sx, sy) and turned by lean_deg about its feet
    (the bottom of the silhouette, below the hips), the feet moved to (at_x, at_y) x the page; the masks follow
    (nearest pixel), the joints exactly."""
    rows = np.nonzero(d.mask.any(axis=1))[0]
    fx, fy = float(d.joints["root"][0]), float(rows.max())
    a = np.radians(spec.lean_deg)
    R = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])  # image y is down: positive leans right
    A = R @ np.diag([spec.sx, spec.sy])
    t = np.array([spec.at_x * spec.page_w, spec.at_y * spec.page_h - 1.0]) - A @ np.array([fx, fy])
    M = np.hstack([A, t[:, None]])
    size = (spec.page_w, spec.page_h)
    shrink = min(spec.sx, spec.sy) < 1.0
    if shrink and spec.lean_deg == 0.0:  # area averaging: what a scan or a downscaled photo holds
        img = cv2.warpAffine(cv2.resize(d.image, None, fx=spec.sx, fy=spec.sy, interpolation=cv2.INTER_AREA),
                             np.hstack([np.eye(2), (M[:, 2] + 0.0)[:, None]]), size, flags=cv2.INTER_LINEAR,
                             borderValue=(255, 255, 255))
    else:
        img = cv2.warpAffine(d.image, M, size, flags=cv2.INTER_CUBIC if not shrink else cv2.INTER_LINEAR,
                             borderValue=(255, 255, 255))
    warp = lambda m: cv2.warpAffine(m.astype(np.uint8) * 255, M, size, flags=cv2.INTER_LINEAR) > 127
    joints = {k: tuple(float(c) for c in M @ np.array([x, y, 1.0])) for k, (x, y) in d.joints.items()}
    return Drawn(img, warp(d.mask), warp(d.hair_front), warp(d.sdi_front), warp(d.sdi_back), joints, d.colours)


def char_cfg_text(joints: dict[str, tuple[float, float]], width: int = SIZE, height: int = SIZE) -> str:
    """AnimatedDrawings char_cfg.yaml text of the joints (AD's layout)."""
    from rig2wave.drawing.joints import AD_JOINTS

    lines = [f"height: {height}", "skeleton:"]
    for name, parent in AD_JOINTS.items():
        x, y = joints[name]
        lines += ["- loc:", f"  - {round(x)}", f"  - {round(y)}", f"  name: {name}",
                  f"  parent: {parent or 'null'}"]
    lines.append(f"width: {width}")
    return "\n".join(lines) + "\n"


def write_character(spec: Spec, out_dir: str | Path, seed: int = 0) -> dict[str, Path]:
    """Draw ``spec`` and write its folder (see the module docstring); returns the written paths."""
    from rig2wave.io.files import write_bytes, write_image, write_text

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    d = draw(spec, seed)
    u8 = lambda m: m.astype(np.uint8) * 255
    H, W = d.mask.shape
    if spec.save_as == "jpeg":
        drawing = write_bytes(out_dir / "drawing.jpg", cv2.imencode(".jpg", d.image[..., ::-1],
                                                                   [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes())
    elif spec.save_as == "rgba":  # transparent around the character (what is not the character is black)
        drawing = write_image(out_dir / "drawing.png", np.dstack([np.where(d.mask[..., None], d.image, 0), u8(d.mask)]))
    else:
        drawing = write_image(out_dir / "drawing.png", d.image)
    files = {"drawing": drawing, "mask": write_image(out_dir / "mask.png", u8(d.mask)),
             "joints": write_text(out_dir / "char_cfg.yaml", char_cfg_text(d.joints, W, H))}
    if d.hair_front.any():
        files["hair_front"] = write_image(out_dir / "hair_front.png", u8(d.hair_front))
    if d.sdi_front.any() or d.sdi_back.any():
        files["sdi_front"] = write_image(out_dir / "sdi_front.png", u8(d.sdi_front))
        files["sdi_back"] = write_image(out_dir / "sdi_back.png", u8(d.sdi_back))
    meta = {**asdict(spec), "seed": seed, "human": spec.human, "long_hair": spec.long_hair,
            "colours": {k: list(v) for k, v in d.colours.items()}}
    files["spec"] = write_text(out_dir / "spec.json", json.dumps(meta, indent=1) + "\n")
    return files


def write_testset(out_dir: str | Path, seed: int = 0, specs: tuple[Spec, ...] = SPECS) -> dict[str, dict[str, Path]]:
    """Write every character of ``specs`` into ``out_dir/<name>/``."""
    return {s.name: write_character(s, Path(out_dir) / s.name, seed) for s in specs}


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m rig2wave.assets.testset", description=__doc__.splitlines()[0])
    ap.add_argument("out", help="output folder (one sub-folder per character)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--extra", action="store_true", help="also the EXTRA_SPECS drawings (body plans and pages)")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    for name, files in write_testset(args.out, args.seed, SPECS + (EXTRA_SPECS if args.extra else ())).items():
        print(f"{name}: {', '.join(sorted(files))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
