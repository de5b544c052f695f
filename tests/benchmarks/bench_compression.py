#!/usr/bin/env python3
"""Compression benchmark: every method on a Dubrovnik-sized synthetic scene.

Runs the native `bench_compression` tool (plugins/tools/bench_compression.cc),
which generates the scene with the shared generator
(plugins/src/hybridmap/scene/synthetic_scene.h: 1.88M points, 6,044 images,
power-law track lengths, 2D keypoints), times each method compressing to the
budget (default 1.5%) once, single-threaded, then hybrid alone on scenes of
10K, 100K and 1M points. Its output is passed through; the last line is

    hybrid_s=<seconds> kcd_s=<seconds> points=<n> observations=<n> peak_mb=<MB>

Usage:
    python3 tests/benchmarks/bench_compression.py [--bin-dir plugins/build/bin/benchmark] [-- tool args]

Tool arguments (after `--`) are forwarded, e.g. `-- --points 100000 --images 320
--scaling ''` for a quick run, or `-- --kcd_points 200000` to time kcd on a
subsample (kcd_s is then extrapolated and marked as such).
Exit code: the tool's; 1 if the targets (hybrid < 3 s, kcd/hybrid >= 10) are
missed and --check is given.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

from native_tool_args import add_bin_dir_argument, split_forwarded

LAST_LINE = re.compile(
    r"^hybrid_s=(?P<hybrid>[-\d.]+) kcd_s=(?P<kcd>[-\d.]+) points=(?P<points>\d+) "
    r"observations=(?P<obs>\d+) peak_mb=(?P<peak>[-\d.]+)$"
)


def main(argv: list[str]) -> int:
    ours, forwarded = split_forwarded(argv)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_bin_dir_argument(parser)
    parser.add_argument("--check", action="store_true", help="fail if the targets are missed")
    args = parser.parse_args(ours)
    tool = Path(args.bin_dir) / "bench_compression"
    if not tool.exists():
        print(
            f"bench_compression: {tool} not found; build plugins first "
            "(cmake -S plugins -B plugins/build && cmake --build plugins/build -j2)",
            file=sys.stderr,
        )
        return 2
    proc = subprocess.run([str(tool), *forwarded], stdout=subprocess.PIPE, text=True)
    lines = proc.stdout.rstrip("\n").splitlines()
    # Pass everything through but the summary, printed last below.
    for line in lines[:-1]:
        print(line)
    if proc.returncode != 0 or not lines:
        return proc.returncode or 1
    match = LAST_LINE.match(lines[-1])
    if not match:
        print(f"bench_compression: unexpected last line {lines[-1]!r}", file=sys.stderr)
        return 1
    hybrid, kcd = float(match["hybrid"]), float(match["kcd"])
    status = 0
    if args.check and (hybrid >= 3.0 or (kcd > 0 and kcd / hybrid < 10.0)):
        print(
            f"targets missed: hybrid {hybrid:.3f} s (< 3), kcd/hybrid "
            f"{kcd / hybrid if hybrid > 0 else float('nan'):.1f} (>= 10)",
            file=sys.stderr,
        )
        status = 1
    print(lines[-1])
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
