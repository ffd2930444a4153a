"""``rig2wave train --dataset DIR --out DIR``: fine-tune v_theta (rig2wave.training.train.fit).

One TrainConfig drives the run: ``--config YAML`` (keys of TrainConfig, nested ``data:`` /
``data.augment:`` / ``data.masks:``) first, then the options given on the command line. Without
``--weights`` the tiny random models train (CPU tests and demos). Re-running with the same ``--out``
resumes from the newest checkpoint.

Several GPUs or nodes: launch the same command with torchrun, e.g.
``torchrun --nproc_per_node 4 -m rig2wave train --dataset D --out R --weights W`` (one process per GPU;
the trainer reads torchrun's WORLD_SIZE/RANK/LOCAL_RANK and wraps v_theta in DistributedDataParallel;
multi-node: add ``--nnodes N --node_rank i --rdzv_endpoint HOST:PORT``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

#: option dest -> TrainConfig key path
_OPTIONS = {
    "dataset": ("dataset",), "out": ("out",), "weights": ("weights",), "steps": ("steps",),
    "batch_size": ("batch_size",), "lr": ("lr",), "warmup_steps": ("warmup_steps",), "precision": ("precision",),
    "ema_decay": ("ema_decay",), "save_every": ("save_every",), "val_every": ("val_every",),
    "val_samples": ("val_samples",), "video_every": ("video_every",), "video_steps": ("video_steps",),
    "train_layers": ("train_layers",), "device": ("device",), "threads": ("threads",), "verify": ("verify",),
    "init_from_unianimate": ("init_from_unianimate",),
    "num_frames": ("data", "num_frames"), "frame_stride": ("data", "frame_stride"), "size": ("data", "augment", "size"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    a = parser.add_argument
    a("--dataset", metavar="DIR", help="dataset folder (rig2wave dataset build)")
    a("--out", metavar="DIR", help="run folder: checkpoints/, loss.csv, loss.png, val/, summary.json")
    a("--config", metavar="YAML", help="TrainConfig as YAML; command-line options override it")
    a("--weights", metavar="DIR", help="load_models folder (official files or rig2wave); default: tiny random models")
    a("--init-from-unianimate", action="store_const", const=True, default=None,
      help="start v_theta from the UniAnimate checkpoint in --weights (the paper's start; coarse encoder fresh)")
    a("--steps", type=int, help="total optimiser steps (default 40000)")
    a("--batch-size", type=int, help="clips per step and process (default 1)")
    a("--lr", type=float, help="AdamW learning rate (default 2e-5)")
    a("--warmup-steps", type=int, help="linear warmup steps before the cosine decay (default 10)")
    a("--num-frames", type=int, help="frames per training clip (default 16)")
    a("--frame-stride", type=int, help="take every n-th frame (default 1)")
    a("--size", metavar="WxH", help="training crop size (default 512x768)")
    a("--precision", choices=("fp32", "bf16", "fp16"), help="mixed precision (fp16 needs CUDA; default fp32)")
    a("--grad-checkpointing", action="store_const", const=True, default=None, help="recompute activations")
    a("--ema-decay", type=float, help="keep an EMA of the trained weights with this decay (e.g. 0.9999)")
    a("--train-layers", choices=("spatial", "all"), help="spatial transformers + coarse encoder (paper) or all")
    a("--save-every", type=int, help="checkpoint every N steps (default 1000)")
    a("--val-every", type=int, help="validation loss every N steps (default 500)")
    a("--val-samples", type=int, help="held-out samples per validation (default 4)")
    a("--video-every", type=int, help="validation video (out/val/*.gif) every N steps (default 0 = none)")
    a("--video-steps", type=int, help="DDIM steps of the validation sampler (default 10)")
    a("--device", help="auto, cpu, cuda or cuda:N (default auto; torchrun picks cuda:LOCAL_RANK)")
    a("--threads", type=int, help="torch CPU threads (default: 1 for tiny models on the CPU, else torch's)")
    a("--verify", choices=("exists", "checksums", "none"), help="dataset check before training (default exists)")
    a("--export", metavar="DIR", help="after training, write a load_models-readable folder with the trained v_theta")


def config_from_args(args: argparse.Namespace):
    """The validated TrainConfig: YAML first, then the given options."""
    from rig2wave.config import from_dict
    from rig2wave.errors import ConfigError
    from rig2wave.training.train import TrainConfig

    data: dict = {}
    where = "train options"
    if args.config:
        from rig2wave.config import read_yaml_mapping

        data = read_yaml_mapping(args.config, "train config")
        where = str(args.config)
    for dest, path in _OPTIONS.items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        if dest == "size":
            try:
                value = [int(v) for v in str(value).lower().split("x")]
                assert len(value) == 2
            except (ValueError, AssertionError):
                raise ConfigError(f"--size {args.size!r}; write it as WIDTHxHEIGHT, e.g. 512x768") from None
        node = data
        for key in path[:-1]:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{where}: '{key}' must be a mapping")
        node[path[-1]] = value
    if args.grad_checkpointing:
        data["grad_checkpointing"] = True
    if "seed" not in data or args.seed:
        data["seed"] = args.seed
    missing = [k for k in ("dataset", "out") if not data.get(k)]
    if missing:
        raise ConfigError(f"train: give {' and '.join('--' + k for k in missing)} (or set them in --config)")
    return from_dict(TrainConfig, data, where=where)


def run(args: argparse.Namespace) -> int:
    from rig2wave import runtime
    from rig2wave.errors import InputError
    from rig2wave.io.files import removed_if_left_empty
    from rig2wave.training.train import _ckpt_dirs, export_trained, fit

    runtime.QUIET = args.quiet
    cfg = config_from_args(args)
    with removed_if_left_empty(cfg.out):
        summary = fit(cfg)
    if summary.get("rank", 0) != 0:
        return 0
    print(f"trainable parameters: {summary['trainable_parameters']:,} of {summary['total_parameters']:,}")
    v0, v1 = summary["val_loss_initial"], summary["val_loss_final"]
    vals = f"; validation loss {v0:.5f} -> {v1:.5f}" if v0 is not None and v1 is not None else ""
    print(f"trained steps {summary['start_step']}..{summary['steps']} on {summary['world_size']} process(es){vals}; "
          f"run folder {cfg.out}")
    if args.export:
        ckpts = _ckpt_dirs(Path(cfg.out))
        if not ckpts:
            raise InputError(f"no checkpoint in {Path(cfg.out) / 'checkpoints'} to export")
        path = export_trained(cfg, ckpts[-1], Path(args.export))
        print(f"exported {ckpts[-1].name} to {path} (rig2wave refine --weights {path})")
    return 0
