"""``rig2wave ui [--host 127.0.0.1] [--port N]``: the local web app (the ``[ui]`` extra): upload a drawing,
fix its mask, joints, hair and SDI regions, pick a motion, watch and download the animation."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, default=7860, help="port (default 7860; 0 picks a free one)")
    parser.add_argument("--ttl", type=float, default=3600.0, metavar="SECONDS",
                        help="remove a browser session's work folder after this many idle seconds (default 3600)")
    parser.add_argument("--work-dir", metavar="DIR",
                        help="parent of the session work folders (default: a new temporary folder)")
    parser.add_argument("--max-upload-mb", type=float, default=16.0, help="largest upload (default 16 MB)")
    parser.add_argument("--max-side", type=int, default=2048, help="largest drawing side in pixels (default 2048)")


def run(args: argparse.Namespace) -> int:
    from rig2wave.errors import ConfigError, require

    require("starlette", "ui")
    require("uvicorn", "ui")
    from rig2wave.ui.app import serve
    from rig2wave.ui.workflow import Limits

    if not (0 <= args.port <= 65535):
        raise ConfigError(f"--port {args.port} is not a port number (0..65535)")
    if not (args.ttl > 0):
        raise ConfigError(f"--ttl {args.ttl} must be a positive number of seconds")
    if not (0 < args.max_upload_mb <= 1024) or not (64 <= args.max_side <= 8192):
        raise ConfigError("--max-upload-mb must be in (0, 1024] and --max-side in 64..8192")
    if args.port:  # a clear line, not uvicorn's log, when the port is taken
        import socket

        try:
            with socket.socket(socket.AF_INET6 if ":" in args.host else socket.AF_INET) as probe:
                probe.bind((args.host, args.port))
        except OSError as exc:
            raise ConfigError(f"cannot listen on {args.host}:{args.port} ({exc.strerror or exc}); choose another "
                              f"--port (0 picks a free one) or --host") from None
    limits = Limits(max_upload_bytes=int(args.max_upload_mb * 1024 * 1024), max_side_px=args.max_side)

    def ready(port: int) -> None:
        host = f"[{args.host}]" if ":" in args.host else args.host
        print(f"rig2wave ui: open http://{host}:{port}/ (Ctrl-C stops it; session folders are removed then)",
              flush=True)

    serve(args.host, args.port, ttl_s=args.ttl, work_root=args.work_dir, limits=limits, ready=ready)
    return 0
