"""``rig2wave evaluate RUN [RUN ...] [--reference REF] [--table table.md] [--metric-weights DIR] --out report.json``.

Each RUN (a clip: PNG frames or an animation / refine folder; or a folder of clips) is compared with the
reference (rig2wave.evaluation.report): LPIPS, FID and CLIP similarity (the paper's columns; networks from
--metric-weights, nothing downloads), PSNR/SSIM against a reference video, flicker and the optical-flow
secondary-motion figure. One run prints its metrics; several (or --table) print one row per method and write
table.md, table.csv and table.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pred", metavar="RUN", nargs="+",
                        help="a method's output: PNG frames folder, animation/refine folder, or a folder of clips")
    parser.add_argument("--reference", metavar="REF",
                        help="reference image, reference video folder (same frame names), or a folder of references "
                             "named after the clips; default: each clip's guidance/ref/image.png (the drawing)")
    parser.add_argument("--against", choices=("auto", "image", "video"), default="auto",
                        help="compare with a reference image or video (default: from what REF is)")
    parser.add_argument("--label", action="append", metavar="NAME", help="method name of each RUN, in order")
    parser.add_argument("--mask", metavar="DIR", help="masks of the masked metrics (PNG per frame, 255 = inside) or an "
                                                      "animation folder (guidance/silhouette); default: from guidance/")
    parser.add_argument("--sdi-mask", metavar="DIR", help="SDI masks for the secondary-motion figure, or an animation "
                                                          "folder (guidance/mask); default: from guidance/")
    parser.add_argument("--no-secondary-motion", action="store_true", help="skip the optical-flow figure")
    m = parser.add_argument_group("learned metrics (LPIPS, FID, CLIP)")
    m.add_argument("--metric-weights", metavar="DIR",
                   help="folder with alex.pth, alexnet-owt-7be5be79.pth, pt_inception-2015-12-05-6726825d.pth, "
                        "open_clip_pytorch_model.bin (official names; only local files are read)")
    m.add_argument("--clip-weights", metavar="FILE", help="another OpenCLIP ViT file for the CLIP similarity")
    m.add_argument("--metrics", default="lpips,fid,clip", help="learned metrics to compute (default lpips,fid,clip)")
    m.add_argument("--no-masked", action="store_true", help="skip the character-masked LPIPS / CLIP")
    m.add_argument("--metric-device", default="cpu", help="cpu (default), cuda or cuda:N")
    m.add_argument("--metric-dtype", choices=("fp32", "bf16", "fp16"), default="fp32", help="network precision")
    m.add_argument("--batch-size", type=int, default=8, help="frames per network call (default 8)")
    parser.add_argument("--table", metavar="table.md", help="write the comparison table (.md, and .csv/.png beside it)")
    parser.add_argument("--out", metavar="report.json", help="write the report as JSON")
    parser.add_argument("--overwrite", action="store_true", help="replace existing --out / --table files")


def labels_for(runs: list[str], given: list[str] | None) -> list[str]:
    """Method names: --label values, else the run folders' names (with the parent's where they repeat)."""
    from rig2wave.errors import InputError

    if given:
        if len(given) != len(runs):
            raise InputError(f"{len(given)} --label value(s) for {len(runs)} run(s); give one --label per RUN")
        return list(given)
    names = [Path(r).resolve().name for r in runs]
    return [f"{Path(r).resolve().parent.name}/{n}" if names.count(n) > 1 else n for r, n in zip(runs, names)]


def run(args: argparse.Namespace) -> int:
    from rig2wave import runtime
    from rig2wave.evaluation import EvaluateConfig, evaluate, format_table
    from rig2wave.evaluation.deep import DeepConfig
    from rig2wave.evaluation.report import LEARNED
    from rig2wave.errors import InputError
    from rig2wave.io.files import check_out_file

    runtime.QUIET = args.quiet
    inputs = [*args.pred, args.reference, args.mask, args.sdi_mask, args.clip_weights]
    outs = [args.out] if args.out else []
    if args.table:
        t = Path(args.table)
        outs += [t, t.with_suffix(".csv"), t.with_suffix(".png")]
    for out in outs:  # before the metrics run: never a folder, an input or (without --overwrite) an existing file
        check_out_file(out, inputs, overwrite=args.overwrite, what="--table" if out != args.out else "--out")
    metrics = tuple(m.strip() for m in args.metrics.split(",") if m.strip())
    bad = [m for m in metrics if m not in LEARNED]
    if bad:
        raise InputError(f"--metrics {args.metrics!r}: unknown {bad}; choose among {', '.join(LEARNED)}")
    labels = labels_for(args.pred, args.label)
    deep_cfg = DeepConfig(device=args.metric_device, dtype=args.metric_dtype, batch_size=args.batch_size)
    deep_cfg.validate()
    deep = load_deep(args.metric_weights, args.clip_weights, metrics, deep_cfg)
    reports = []
    for pred in runtime.progress(args.pred, desc="evaluate", quiet=args.quiet):
        cfg = EvaluateConfig(pred=pred, reference=args.reference, against=args.against, mask=args.mask,
                             sdi_mask=args.sdi_mask, secondary_motion=not args.no_secondary_motion, metrics=metrics,
                             masked=not args.no_masked, deep=deep_cfg)
        reports.append(evaluate(cfg, deep))
    if len(reports) == 1 and not args.table:
        if args.out:
            write_strict_json(args.out, reports[0])
        print(format_table(reports[0]))
        return 0
    write_table_outputs(reports, labels, args)
    return 0


def load_deep(weights: str | None, clip_weights: str | None, metrics: tuple[str, ...], cfg):
    """The learned-metric networks (None when neither --metric-weights nor --clip-weights is given)."""
    if weights is None and clip_weights is None:
        return None
    from rig2wave.evaluation.deep import DeepMetrics
    from rig2wave.evaluation.models.weights import load_metric_nets

    wanted = metrics if weights is not None else tuple(m for m in metrics if m == "clip")
    nets = load_metric_nets(weights, wanted, clip_path=clip_weights, device="cpu", dtype=cfg.torch_dtype())
    return DeepMetrics(nets, cfg)


def write_strict_json(path, obj) -> None:
    import json

    from rig2wave.io.files import write_text

    write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def write_table_outputs(reports, labels, args) -> None:
    from rig2wave import FORMAT_VERSION, runtime
    from rig2wave.evaluation.report import json_safe
    from rig2wave.evaluation.table import bar_chart, table_rows, to_csv, to_markdown
    from rig2wave.io.files import write_image, write_text

    rows = table_rows(reports, labels)
    against = sorted({r.get("against") for r in reports})
    caption = (f"Against the reference {'/'.join(map(str, against))}"
               f"{' ' + args.reference if args.reference else ' (each clip guidance/ref/image.png)'}; "
               "– = not computed (see the report's not_computed).")
    md = to_markdown(rows, caption)
    if args.table:
        t = Path(args.table)
        write_text(t, md)
        write_text(t.with_suffix(".csv"), to_csv(rows))
        write_image(t.with_suffix(".png"), bar_chart(rows))
    if args.out:
        combined = json_safe({"format_version": FORMAT_VERSION, "reference": args.reference,
                              "versions": runtime.versions(), "table": rows,
                              "runs": [{"label": lab, **rep} for lab, rep in zip(labels, reports)]})
        write_strict_json(args.out, combined)
    print(md, end="")
