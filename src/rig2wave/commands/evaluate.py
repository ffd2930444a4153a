"""``rig2wave evaluate PRED_DIR --reference DIR [--mask DIR] [--sdi-mask DIR] --out report.json``.

PSNR and SSIM (whole frame and inside the mask), flicker (temporal consistency) and, with an SDI
mask, the optical-flow secondary-motion figure (rig2wave.evaluation); prints a table.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pred", metavar="PRED_DIR", help="predicted video: PNG frames folder or animation/refine folder")
    parser.add_argument("--reference", required=True, metavar="DIR", help="reference video folder (same frame names)")
    parser.add_argument("--mask", metavar="DIR", help="masks of the masked metrics (PNG per frame, 255 = inside) or an "
                                                      "animation folder (guidance/silhouette); default: from guidance/")
    parser.add_argument("--sdi-mask", metavar="DIR", help="SDI masks for the secondary-motion figure, or an animation "
                                                          "folder (guidance/mask); default: from guidance/")
    parser.add_argument("--no-secondary-motion", action="store_true", help="skip the optical-flow figure")
    parser.add_argument("--out", metavar="report.json", help="write the report as JSON")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out file")


def run(args: argparse.Namespace) -> int:
    from rig2wave import runtime
    from rig2wave.evaluation import EvaluateConfig, evaluate, format_table
    from rig2wave.io.files import check_out_file, write_json

    runtime.QUIET = args.quiet
    if args.out:  # before the metrics run: never a folder, an input or (without --overwrite) an existing file
        check_out_file(args.out, [args.pred, args.reference, args.mask, args.sdi_mask], overwrite=args.overwrite)
    report = evaluate(EvaluateConfig(pred=args.pred, reference=args.reference, mask=args.mask,
                                     sdi_mask=args.sdi_mask, secondary_motion=not args.no_secondary_motion))
    if args.out:
        write_json(args.out, report)
    print(format_table(report))
    return 0
