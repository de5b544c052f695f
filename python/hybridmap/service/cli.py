"""`hybridmap serve`: the localization service under uvicorn.

    hybridmap serve --maps maps/ [--host 127.0.0.1 --port 8000 --workers N --auth keys.yaml]

One uvicorn process: every map is loaded once and shared by the --workers
localization threads (the native localizer releases the GIL), instead of one
copy per process; SIFT for photo uploads runs in --workers processes.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--maps", required=True, type=Path, help="publish folder: maps/{scene}/current (ops/publish_map.py)")
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2,
                        help="localization threads and feature-extraction processes (default: cores)")
    parser.add_argument("--auth", type=Path, help="keys.yaml: {scene: [key, ...], '*': [key, ...]}; default no keys")
    parser.add_argument("--root", type=Path,
                        help="working directory the maps' vocabulary_path is relative to (default: parent of --maps)")
    parser.add_argument("--max-upload-mb", type=float, default=20.0, help="largest accepted request body")
    parser.add_argument("--max-pixels", type=float, default=40e6, help="largest accepted photo, pixels")
    parser.add_argument("--max-features", type=int, default=65536, help="most features accepted per query")
    parser.add_argument("--poll-interval", type=float, default=1.0, help="seconds between checks of `current`")
    parser.add_argument("--log-level", default="info")


def serve(args: argparse.Namespace) -> int:
    import uvicorn

    from .app import ServiceConfig, create_app, load_auth

    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.workers < 1:
        raise SystemExit("--workers must be at least 1")
    config = ServiceConfig(
        maps_dir=args.maps,
        root=args.root,
        workers=args.workers,
        auth=load_auth(args.auth) if args.auth else None,
        max_upload_bytes=int(args.max_upload_mb * 1024 * 1024),
        max_pixels=int(args.max_pixels),
        max_features=args.max_features,
        poll_interval=args.poll_interval,
    )
    uvicorn.run(create_app(config), host=args.host, port=args.port, log_level=args.log_level,
                access_log=False, timeout_graceful_shutdown=5)
    return 0
