"""``rig2wave refine ANIMATION_DIR --weights DIR``: refine an animation with the video model and
Secondary Dynamics Injection (writes ANIMATION_DIR/refined/ unless --out is given)."""

from __future__ import annotations

import argparse

#: CLI flag dest -> key of RefineConfig / SDIConfig; None values are "not given" (config/defaults apply)
OVERRIDES = ("alpha", "beta", "steps", "variant", "guide_scale", "guide_scale_sdi", "noise_prior_t",
             "offset_noise", "context", "overlap", "model_size", "mask_background", "device", "dtype",
             "vae_chunk", "offload", "preview_x0")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("animation_dir", metavar="ANIMATION_DIR", help="folder written by 'rig2wave animate'")
    parser.add_argument("--weights", required=True, metavar="DIR",
                        help="folder with the model weights (official files or a rig2wave safetensors folder)")
    parser.add_argument("--out", metavar="DIR", help="output folder (default ANIMATION_DIR/refined)")
    parser.add_argument("--config", metavar="YAML", help="RefineConfig as YAML; flags given override it")
    s = parser.add_argument_group("sampling (SDI)")
    s.add_argument("--alpha", type=float, help="tau_2 = alpha*T, start of the injection (default 0.8, the released config; 0 = no SDI)")
    s.add_argument("--beta", type=float, help="tau_1 = beta*T, end of the injection (default 0.6, the released config)")
    s.add_argument("--steps", type=int, help="DDIM steps T (default 20)")
    s.add_argument("--variant",
                   help="SDI ablation: wo_sdi, bld, bld_rs, bld_rs_rd (default, the paper's method)")
    s.add_argument("--guide-scale", type=float, help="CFG scale of stage 3 / plain sampling (default 2.5)")
    s.add_argument("--guide-scale-sdi", type=float, help="CFG scale of stages 1-2 (default 1.5)")
    s.add_argument("--noise-prior-t", type=int, help="noise the coarse latent to this timestep (default 949)")
    s.add_argument("--offset-noise", type=float, help="offset noise strength (default 0.1)")
    w = parser.add_argument_group("video and runtime")
    w.add_argument("--context", type=int, help="frames per window (default 16)")
    w.add_argument("--overlap", type=int, help="frames shared by consecutive windows (default 4)")
    w.add_argument("--model-size", type=int, nargs=2, metavar=("W", "H"), help="model resolution (default 512 768)")
    w.add_argument("--mask-background", action=argparse.BooleanOptionalAction, default=None,
                   help="model mask = SDI ∪ background (default on); --no-mask-background: SDI region only")
    w.add_argument("--device", help="cpu (default), cuda or cuda:N")
    w.add_argument("--dtype", choices=("fp32", "fp16", "bf16"), help="UNet/VAE precision (default fp32)")
    w.add_argument("--vae-chunk", type=int, help="frames per VAE call (default 4)")
    w.add_argument("--offload", action="store_true", default=None, help="keep CLIP/VAE on the CPU (GPU runs)")
    w.add_argument("--preview-x0", action="store_true", default=None,
                   help="save the decoded clean estimate of every denoising step")


def run(args: argparse.Namespace) -> int:
    import rig2wave.runtime as runtime
    from rig2wave.config import load_yaml
    from rig2wave.diffusion.pipeline import RefineConfig, refine, replace

    runtime.QUIET = args.quiet
    cfg = load_yaml(RefineConfig, args.config) if args.config else RefineConfig()
    changes = {k: getattr(args, k) for k in OVERRIDES if getattr(args, k, None) is not None}
    if "model_size" in changes:
        changes["model_size"] = tuple(changes["model_size"])
    cfg = replace(cfg, **changes)
    refine(args.animation_dir, args.weights, cfg, out_dir=args.out, seed=args.seed)
    return 0
