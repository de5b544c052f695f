#!/usr/bin/env python3
"""Descriptor-stage benchmark on a Dubrovnik-sized synthetic scene.

Runs the native `bench_descriptors` tool (plugins/tools/bench_descriptors.cc;
it builds nothing), which generates the scene in memory with the shared
generator (plugins/src/hybridmap/scene/synthetic_scene.h: 1,886,884 points,
6,044 images, ~9.6M observations with power-law track lengths, SIFT-like
clustered descriptors), then times

  * integer-mean averaging of all observation descriptors (target < 5 s),
  * assignment of every point's mean descriptor to a 6,000-word vocabulary
    with the default settings (target < 30 s on 2 cores; at 6K words the
    default is the exact int16 SIMD scan, see plugins/src/hybridmap/retrieval/word_assigner.h),

and reports the agreement with brute force on a sample, two baselines timed on
that sample (float brute force; the kd-forest at the same trees/checks) and
the peak resident memory. The tool's output is passed through; its last line is exactly

    average_s=<seconds> assign_s=<seconds> points=<n> words=<n> peak_mb=<MB>

Usage:
    python3 tests/benchmarks/bench_descriptors.py [--bin-dir plugins/build/bin/benchmark] [--check] [-- tool args]

Tool arguments after `--` are forwarded, e.g. `-- --num-points 100000
--num-images 400` for a quick run, `-- --kernel avx2` (or `portable`) to
time another score kernel, or `-- --checks 64` for the kd-forest. Exit code: the tool's; with --check, 1 if a target is missed.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAST_LINE = re.compile(
    r"^average_s=(?P<average>[\d.]+) assign_s=(?P<assign>[\d.]+) points=(?P<points>\d+) "
    r"words=(?P<words>\d+) peak_mb=(?P<peak>[\d.]+)$"
)
TARGET_AVERAGE_S = 5.0
TARGET_ASSIGN_S = 30.0


def main(argv: list[str]) -> int:
    tool_args: list[str] = []
    if "--" in argv:
        split = argv.index("--")
        argv, tool_args = argv[:split], argv[split + 1 :]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin-dir", type=Path, default=ROOT / "plugins" / "build" / "bin" / "benchmark")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--check", action="store_true", help="fail if a target is missed")
    args = parser.parse_args(argv)

    tool = args.bin_dir / "bench_descriptors"
    if not tool.exists():
        print(f"error: {tool} not found; build plugins first (make plugins)", file=sys.stderr)
        return 2
    cmd = [str(tool), "--threads", str(args.threads), *tool_args]
    print("running:", " ".join(cmd), flush=True)
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    lines = proc.stdout.strip().splitlines()
    for line in lines[:-1]:
        print(line)
    if proc.returncode != 0 or not lines:
        if lines:
            print(lines[-1])
        return proc.returncode or 1
    match = LAST_LINE.match(lines[-1])
    if match is None:
        print(lines[-1])
        print("error: unexpected last line from bench_descriptors", file=sys.stderr)
        return 1
    average_s, assign_s = float(match["average"]), float(match["assign"])
    status = 0
    if args.check and (average_s >= TARGET_AVERAGE_S or assign_s >= TARGET_ASSIGN_S):
        print(
            f"targets missed: average {average_s:.2f} s (< {TARGET_AVERAGE_S}), "
            f"assign {assign_s:.2f} s (< {TARGET_ASSIGN_S})",
            file=sys.stderr,
        )
        status = 1
    print(lines[-1])  # last line, exactly as the tool printed it
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
