"""Command line of the benchmark scripts that wrap a native benchmark binary
(plugins/benchmark/): the script's own options, then `--` and the arguments
forwarded to the binary unchanged."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def split_forwarded(argv: list[str]) -> tuple[list[str], list[str]]:
    """(the script's arguments, the binary's arguments after `--`)."""
    if "--" not in argv:
        return argv, []
    split = argv.index("--")
    return argv[:split], argv[split + 1 :]


def add_bin_dir_argument(parser: argparse.ArgumentParser) -> None:
    """--bin-dir: where the benchmark binaries are built."""
    parser.add_argument(
        "--bin-dir",
        default=os.environ.get("HYBRIDMAP_BENCHMARK_BIN_DIR", str(ROOT / "plugins" / "build" / "bin" / "benchmark")),
        help="folder of the benchmark binaries (default: $HYBRIDMAP_BENCHMARK_BIN_DIR or plugins/build/bin/benchmark)",
    )
