"""The comparison table of ``rig2wave evaluate RUN_A RUN_B ... --table table.md``: one row per method, the
paper's columns (LPIPS, FID, CLIP similarity against the reference) then ours (character-masked LPIPS / CLIP,
PSNR / SSIM against a reference video, flicker, secondary motion), as Markdown, CSV and a bar-chart PNG
(drawn with PIL: one panel per column, one bar per method). A missing value is "–" in Markdown, empty in CSV.
"""

from __future__ import annotations

import csv
import io
from typing import Any

import numpy as np

#: (header, metrics key, decimals, lower is better?) -- None: no direction (secondary motion is a property)
COLUMNS: list[tuple[str, str, int, bool | None]] = [
    ("LPIPS", "lpips", 4, True),
    ("FID", "fid", 2, True),
    ("CLIP", "clip_similarity", 4, False),
    ("LPIPS (character)", "lpips_masked", 4, True),
    ("CLIP (character)", "clip_similarity_masked", 4, False),
    ("PSNR", "psnr", 2, False),
    ("SSIM", "ssim", 4, False),
    ("flicker", "flicker_pred", 3, True),
    ("secondary motion (px)", "secondary_relative_px_pred", 3, None),
]
PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]


def table_rows(runs: list[dict[str, Any]], labels: list[str]) -> list[dict[str, Any]]:
    """[{"method": label, <metrics key>: value or None, ...}] in COLUMNS order, one per run report."""
    rows = []
    for label, rep in zip(labels, runs):
        m = rep.get("metrics", {})
        rows.append({"method": label, **{key: m.get(key) for _, key, _, _ in COLUMNS}})
    return rows


PAPER = ("lpips", "fid", "clip_similarity")


def _present(rows) -> list[tuple[str, str, int, bool | None]]:
    """The paper's three columns always (a missing network shows as "–"), ours where any row has a value."""
    return [c for c in COLUMNS if c[1] in PAPER or any(r[c[1]] is not None for r in rows)]


def _arrow(lower: bool | None) -> str:
    return "" if lower is None else (" ↓" if lower else " ↑")


def to_markdown(rows: list[dict[str, Any]], caption: str = "") -> str:
    cols = _present(rows)
    head = ["method"] + [f"{h}{_arrow(lo)}" for h, _, _, lo in cols]
    lines = ([caption, ""] if caption else []) + ["| " + " | ".join(head) + " |",
                                                  "|" + "|".join(["---"] + ["---:"] * len(cols)) + "|"]
    for r in rows:
        cells = [str(r["method"]).replace("|", "\\|")]
        cells += ["–" if r[k] is None else f"{r[k]:.{d}f}" for _, k, d, _ in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["method"] + [k for _, k, _, _ in COLUMNS])
    for r in rows:
        w.writerow([r["method"]] + ["" if r[k] is None else repr(float(r[k])) for _, k, _, _ in COLUMNS])
    return buf.getvalue()


def bar_chart(rows: list[dict[str, Any]], panel: tuple[int, int] = (300, 220)) -> np.ndarray:
    """(H, W, 3) uint8: one panel per column with a value, one bar per method (its value printed above it),
    a legend of the methods on top. Bars start at 0 (axis from min(0, values) to max(0, values))."""
    from PIL import Image, ImageDraw, ImageFont

    cols = _present(rows)
    font = ImageFont.load_default()
    pw, ph = panel
    ncol = max(1, min(3, len(cols)))
    nrow = max(1, -(-len(cols) // ncol))
    legend_h = 18 * (1 + (len(rows) - 1) // 3) + 10
    img = Image.new("RGB", (pw * ncol, legend_h + ph * nrow), (255, 255, 255))
    dr = ImageDraw.Draw(img)
    for i, r in enumerate(rows):
        x, y = 10 + (i % 3) * (pw * ncol // 3), 6 + 18 * (i // 3)
        dr.rectangle([x, y + 2, x + 12, y + 12], fill=PALETTE[i % len(PALETTE)])
        dr.text((x + 18, y), str(r["method"])[:40], fill=(0, 0, 0), font=font)
    for c, (header, key, dec, lower) in enumerate(cols):
        ox, oy = (c % ncol) * pw, legend_h + (c // ncol) * ph
        dr.text((ox + 10, oy + 4), f"{header}{' (lower is better)' if lower else ' (higher is better)' if lower is False else ''}",
                fill=(0, 0, 0), font=font)
        vals = [r[key] for r in rows]
        finite = [v for v in vals if v is not None]
        lo, hi = min([0.0, *finite]), max([0.0, *finite])
        span = (hi - lo) or 1.0
        top, bottom = oy + 36, oy + ph - 20
        y0 = bottom - (0.0 - lo) / span * (bottom - top)
        slot = (pw - 30) / max(1, len(rows))
        dr.line([ox + 15, y0, ox + pw - 15, y0], fill=(0, 0, 0))
        for i, v in enumerate(vals):
            x0 = ox + 15 + i * slot + slot * 0.15
            x1 = ox + 15 + (i + 1) * slot - slot * 0.15
            if v is None:
                dr.text((x0, y0 - 14), "n/a", fill=(120, 120, 120), font=font)
                continue
            yv = bottom - (v - lo) / span * (bottom - top)
            dr.rectangle([x0, min(yv, y0), x1, max(yv, y0)], fill=PALETTE[i % len(PALETTE)])
            dr.text((x0, min(yv, y0) - 13), f"{v:.{dec}f}", fill=(0, 0, 0), font=font)
    return np.asarray(img)


__all__ = ["COLUMNS", "bar_chart", "table_rows", "to_csv", "to_markdown"]
