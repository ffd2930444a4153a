"""``rig2wave refine ANIMATION_DIR --weights DIR``: refine an animation with the video model and
Secondary Dynamics Injection (writes ANIMATION_DIR/refined/ unless --out is given).

Settings are taken from, in this order: ``--preset`` (``default``: our documented choices; ``released``:
the released inference entry, ``RefineConfig.released()``), then ``--config YAML`` on top of it, then the
flags given."""

from __future__ import annotations

import argparse

#: CLI flag dest -> key of RefineConfig / SDIConfig; None values are "not given" (config/defaults apply)
OVERRIDES = ("alpha", "beta", "steps", "variant", "guide_scale", "guide_scale_sdi", "noise_prior_t",
             "offset_noise", "poisson", "context", "overlap", "model_size", "mask_background", "frame_interval",
             "max_frames", "pose_resize", "resample", "vae_posterior", "output_size", "device", "precision",
             "vae_chunk", "offload", "preview_x0")
PRESETS = ("default", "released")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("animation_dir", metavar="ANIMATION_DIR", help="folder written by 'rig2wave animate'")
    parser.add_argument("--weights", required=True, metavar="DIR",
                        help="folder with the model weights (official files or a rig2wave safetensors folder)")
    parser.add_argument("--out", metavar="DIR", help="output folder (default ANIMATION_DIR/refined)")
    parser.add_argument("--preset", choices=PRESETS, default="default",
                        help="base settings: default (ours) or released (the released inference entry: 32 frames, "
                             "every 2nd frame, cv2.seamlessClone, sampled VAE posterior, 512x512 output)")
    parser.add_argument("--config", metavar="YAML", help="RefineConfig as YAML over the preset; flags override it")
    s = parser.add_argument_group("sampling (SDI)")
    s.add_argument("--alpha", type=float, help="tau_2 = alpha*T, start of the injection (default 0.8, the released "
                                               "config; 0 = no SDI)")
    s.add_argument("--beta", type=float, help="tau_1 = beta*T, end of the injection (default 0.6, the released config)")
    s.add_argument("--steps", type=int, help="DDIM steps T (default 20)")
    s.add_argument("--variant",
                   help="SDI ablation: wo_sdi, bld, bld_rs, bld_rs_rd (default, the paper's method)")
    s.add_argument("--guide-scale", type=float, help="CFG scale of stage 3 / plain sampling (default 2.5)")
    s.add_argument("--guide-scale-sdi", type=float, help="CFG scale of stages 1-2 (default 1.5)")
    s.add_argument("--noise-prior-t", type=int, help="noise the coarse latent to this timestep (default 949)")
    s.add_argument("--offset-noise", type=float, help="offset noise strength (default 0.1)")
    s.add_argument("--poisson", choices=("keep-coarse", "seamless-clone"),
                   help="Poisson step at tau_1: keep-coarse (default: the un-masked region stays the coarse render "
                        "exactly) or seamless-clone (released: cv2.seamlessClone of C into the estimate)")
    w = parser.add_argument_group("frames and resizing")
    w.add_argument("--context", type=int, help="frames per window (default 16)")
    w.add_argument("--overlap", type=int, help="frames shared by consecutive windows (default 4)")
    w.add_argument("--frame-interval", type=int, help="use every n-th guidance frame (default 1; released 2)")
    w.add_argument("--max-frames", type=int, help="refine at most this many frames from the start (default all)")
    w.add_argument("--model-size", type=int, nargs=2, metavar=("W", "H"), help="model resolution (default 512 768)")
    w.add_argument("--output-size", type=int, nargs=2, metavar=("W", "H"),
                   help="size of the written frames (default the guidance size; released 512 512)")
    w.add_argument("--pose-resize", choices=("nearest", "bilinear"), help="pose-map resizing (default nearest)")
    w.add_argument("--resample", choices=("ours", "released"),
                   help="image resizing: ours (cv2; CLIP from the model-size reference) or released (PIL bilinear; "
                        "CLIP input straight to 224; output by torch bilinear)")
    w.add_argument("--vae-posterior", choices=("mean", "sample"),
                   help="VAE encoding: mean (default) or sample (released; seeded)")
    w.add_argument("--mask-background", action=argparse.BooleanOptionalAction, default=None,
                   help="model mask = SDI ∪ background (default on); --no-mask-background: SDI region only")
    r = parser.add_argument_group("device and memory")
    r.add_argument("--device", help="cpu (default), cuda or cuda:N")
    r.add_argument("--precision", "--dtype", dest="precision", choices=("fp32", "fp16", "bf16"),
                   help="UNet precision (default fp32): fp16 on CUDA runs both UNets and the VAE decode under "
                        "autocast like the released code; bf16 on the CPU or CUDA")
    r.add_argument("--vae-chunk", type=int, help="frames per VAE call (default 1: frame by frame)")
    r.add_argument("--offload", action="store_true", default=None,
                   help="GPU: keep the UNet not in use, CLIP and the idle VAE on the CPU")
    r.add_argument("--preview-x0", action="store_true", default=None,
                   help="save the decoded clean estimate of every denoising step")


def run(args: argparse.Namespace) -> int:
    import rig2wave.runtime as runtime
    from rig2wave.config import from_dict, read_yaml_mapping, to_dict
    from rig2wave.diffusion.pipeline import RefineConfig, refine, replace

    runtime.QUIET = args.quiet
    cfg = RefineConfig.released() if args.preset == "released" else RefineConfig()
    if args.config:
        cfg = from_dict(RefineConfig, _merge(to_dict(cfg), read_yaml_mapping(args.config)), where=str(args.config))
    changes = {k: getattr(args, k) for k in OVERRIDES if getattr(args, k, None) is not None}
    for key in ("model_size", "output_size"):
        if key in changes:
            changes[key] = tuple(changes[key])
    cfg = replace(cfg, **changes)
    refine(args.animation_dir, args.weights, cfg, out_dir=args.out, seed=args.seed)
    return 0


def _merge(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``, recursing into nested mappings (the ``sdi`` section)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
