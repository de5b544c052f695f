#!/usr/bin/env python3
"""Localization against maps of 10K, 100K, 1M and 1.9M points with the same queries.

Runs the native `bench_localization_scale` tool
(plugins/benchmark/bench_localization_scale.cc). It generates the
Dubrovnik-sized synthetic scene of the compression benchmark
(plugins/src/hybridmap/scene/synthetic_scene.h: 1.9M points, 6,044 ring
images, power-law tracks, SIFT-like descriptors) and 100 held-out query images
(GenerateSyntheticQueries: ground-truth poses, SIMPLE_PINHOLE with the EXIF
focal, 2,000-4,000 features of which 60% are clutter matching no point, the
rest observations of visible points with the map's descriptor noise). The
smaller maps are the nested arcs of ring images around the queries holding
10K, 100K and 1M points (SyntheticSceneArc), each containing every point the
queries see, so the same queries are localized against every size and only the
distractors grow.

Per size, at the workflow's defaults (plugins/benchmark/localization_scale.h):
integer-mean descriptors, a vocabulary by the size rule (points / 100 clamped
to [250, 6000], k-means on up to 500K observation descriptors), word assignment,
hybrid compression at 1.5%, then the default localizer on one thread, one query
at a time. Printed: map sizes, per-stage seconds and peak memory (resident
set, reset at each stage start), per-query medians of matches and times, and
per size the registered fraction, the correct fraction (centre within 0.5 m and
rotation within 1 deg of the ground truth), median and p90 ms per query.

ms per query: the thread's CPU time from the query's descriptors to its pose
(word assignment, matching, RANSAC, refinement; feature extraction excluded),
because the machine is shared and the wall time depends on the load (also
printed: median_wall_ms). The load average is printed before and after.

B90 mode (--b90, issue #13 at scale): one map size (default 100K points), the
vocabulary and words built once, then the uncompressed reference (method none)
and hybrid, kcover, kcd and random at budgets 0.25, 0.5, 0.75, 1, 1.5, 2, 3 and
5% of the uncompressed map's bytes, each localizing the same queries. Printed
per map: registered, correct, median CPU ms, full / compressed points, bytes;
per method the B90, the smallest budget at which it registers >= 90% of what
the reference registers (as bench_operating_point.py on the real scenes).
Last line:
    points=<n> hybrid_b90_pct=<%> best_baseline=<method> best_baseline_b90_pct=<%> ratio=<r>
(ratio: hybrid B90 / best baseline B90; '-' where no budget reaches 90%).
The fixed bytes (image table, attributes: 0.13% of the uncompressed map at 100K
points, 0.12% at 1M, almost all of it the image table at about 54 B an image)
are a floor under every method's B90, so the tool also prints the point bytes
(map minus fixed bytes) at each B90 and their ratio, hybrid / best baseline:
the paper's budgets count points only.
With --check: exit 1 if the ratio is above 0.6 (the issue-#13 target).

Measured (map format 4, 2 cores, load 0.1-3; the uncompressed reference
registers 99 of 100 at both sizes):
  100K points (303 images, fixed 19.8 KB of 15.2 MB), the default grid, 1 min:
  B90 hybrid 0.25%, kcover / kcd 0.5%, random none; ratio 0.500, point bytes
  0.323. On a 0.05% grid (-- --budgets 0.001,0.0015,...,0.03): hybrid 0.2%
  (24 registered at 0.15%, 93 at 0.2%), kcover / kcd 0.3% (71 at 0.25%);
  ratio 0.667, point bytes 10,536 against 25,724 (0.410).
  1M points (3,181 images, fixed 175 KB of 152 MB), budgets 0.05-3% (-- --sizes
  1000000 --budgets 0.0005,...,0.03), 10.5 min: B90 hybrid 0.175%, kcover /
  kcd 0.25%, random none; ratio 0.700, point bytes 91,092 against 205,244
  (0.444). Without localization.retry_without_limit (before 2026-12-18;
  `-- --retry_without_limit=false`) kcover and kcd registered fewer queries
  above 0.5% as the budget grew (kcover 94 / 77 / 55 at 1.5 / 3 / 5%, kcd
  94 / 72 / 50) and random at most 2: VPS's stop after N_t = 100 matched
  points, with no multi-matches to add inliers to a map of full points only.
  With the retry (the default) they register 99 at 0.5-10%, random 33 / 90
  / 98 at 1.5 / 3 / 5%, hybrid 99 at 0.25-5%. On budgets 0.25-10% the B90s
  of hybrid, kcover and kcd stay at 0.25% and random's moves from none to 3%
  (2026-12-18; below 0.25% not measured again). The sweep rows print median, p90
  and mean CPU ms: a query that fails at N_t pays a second, whole matching
  pass (kcover at 5%: mean 3.41 -> 21.04 ms).
Forwarded tool arguments override the defaults (e.g. `-- --sizes 1000000`).

Usage:
    python3 tests/benchmarks/bench_localization_scale.py [--bin-dir plugins/build/bin/benchmark]
        [--plot localization_scale.png] [--check] [--b90] [-- tool args]

Tool arguments (after `--`) are forwarded, e.g. `-- --points 200000 --images 640
--sizes 10000,100000,0` for a quick run.

Measured (2 cores, load 1.8-4.6, 8 min 18 s in all), before the balanced vocabulary tree:
13K / 100K / 1M / 1.9M points registered 98 / 99 / 99 / 98% (all correct), median 4.3 / 15.6 /
20.6 / 54.0 ms; the vocabulary tree of the 1.9M vocabulary was unbalanced (a query word's leaf
held ~1,000 of the 6,000 words, word-weighted mean, against ~290 at 1M).
With the balanced tree (retrieval/vocabulary.h: at most 6 words a leaf) and query_tree_beam 3,
in the same session as main's binary (2 cores, load 4.9-8.6 and 5.0-6.8, ~10 min each): main 2.02 / 5.95 /
8.15 / 27.87 ms, 98 / 99 / 99 / 98% registered, ratio 4.686; balanced 1.89 / 4.10 / 9.95 / 24.82
ms, 98 / 99 / 99 / 99%, p90 at 1.9M 83.1 ms, last line `points=1886884 registered_pct=99.0
median_ms=24.82 p90_ms=83.12 ms_ratio_1.9M_vs_100K=6.046`. Stage medians at 1.9M (wall, load
~4): words 2.4 ms, matching 2.7 ms, RANSAC 17.7 ms (1,733 trials median; main: 2,250). The
saved maps localized again by `localize`, main's and the balanced binary interleaved, least CPU
of 3 runs per query (load 3.8): 100K 5.55 -> 2.61 ms, 1M 8.59 -> 7.36 ms, 1.9M 22.41 -> 18.48
ms. What is left at 1.9M is RANSAC (~10% unique inliers) and the global ratio test; the
1.9M / 100K ratio grows, as the balanced tree speeds up the 100K map's words too.
With co-visibility sampling from the first match's co-visible partners, RANSAC stopping by the
sampler's probability of an all-inlier sample (ransac/sampler.h) and the vectorized
reprojection errors (2 cores, load 2.6-3.6, --threads 1, SfM of another benchmark running):
13K / 100K / 1M / 1.9M points 2.55 / 3.00 / 5.57 / 7.89 ms, 98 / 99 / 99 / 99% registered (all
correct), p90 at 1.9M 15.3 ms; last line `points=1886884 registered_pct=99.0 median_ms=7.89
p90_ms=15.32 ms_ratio_1.9M_vs_100K=2.626`. Stage medians at 1.9M: words 2.10, matching 2.02,
RANSAC 2.32 ms (374 trials), refinement 0.44 ms; at 100K words ~1.6, matching ~0.3, RANSAC
~0.1 ms (11 trials). Interleaved on the saved maps, least CPU of 3 runs per query, the
previous binary against this one: 100K 2.58 -> 2.89 ms, 1M 7.68 -> 4.92 ms, 1.9M 18.28 -> 6.80
ms. The growth left is the global ratio test over the full points (559 at 100K, 6,307 at 1.9M:
an exact scan per searched feature) and the scoring of the multi-matches (728 against 8,952 a
query), both proportional to the map at a fixed budget fraction.
The size rule gives the 100K map a smaller vocabulary (3,341 words) than the others (6,000),
so the ratio also measures the vocabulary; `-- --vocabulary_size 6000` gives every size the
same. Both, one after the other at load 0.3-1.5 (`-- --sizes 100000,0 [--vocabulary_size 6000]`):
size rule 100K 3.18 ms (words 1.83) -> 1.9M 7.10 ms, ratio 2.23; 6,000 words at both 100K
3.47 ms (words 2.06) -> 7.20 ms, ratio 2.08. With one vocabulary the words stage is flat
(2.06 -> 1.96 ms); matching (0.33 -> 1.83 ms) and RANSAC (0.12 -> 2.23 ms) are the growth.
With ratio-test cells (localization.ratio_test_cell_points, vps_matcher.h) and ratio-weighted
co-visibility sampling (localization.sampling_weights, ransac/sampler.h), at load 1.7-1.8, all
four sizes in 3 min 5 s: 13K / 100K / 1M / 1.9M points 3.11 / 3.27 / 3.05 / 3.50 ms, 98 / 99 /
99 / 98% registered (all correct), p90 at 1.9M 4.26 ms; last line `points=1886884
registered_pct=98.0 median_ms=3.50 p90_ms=4.26 ms_ratio_1.9M_vs_100K=1.071`. Stage medians at
1.9M: words 1.89, matching 0.66, RANSAC 0.42 ms (28 trials), refinement 0.28 ms. With 6,000
words at both sizes: 100K 4.42 -> 1.9M 3.44 ms (ratio 0.78; the 100K run's words and refinement
stages were 35-40% slower than in the run above, so this ratio carries the machine's noise).
With hybrid cells that follow the budget (compression.min_cell_points: fewer than 4 cells per
image from 100K on) and compressed points by track length (compression.compressed_order: track;
a query gets 2.5K multi-matches at 100K and 10.8K at 1.9M, 0.7K and 8.9K before), at load
1.3-2.4: 3.05 / 3.42 / 3.41 / 3.72 ms, 96 / 99 / 99 / 99% registered (all correct), last line
`... median_ms=3.72 p90_ms=4.92 ms_ratio_1.9M_vs_100K=1.087`.
With the size rule at 100 points a word (vocabulary.points_per_word; was 30: 13K 250 words
instead of 434, 100K 1,002 instead of 3,341, 1M and 1.9M 6,000 either way), at load 1.5-1.7:
2.36 / 3.22 / 3.29 / 3.94 ms, 98 / 99 / 99 / 99% registered (all correct), last line
`points=1886884 registered_pct=99.0 median_ms=3.94 p90_ms=4.93 ms_ratio_1.9M_vs_100K=1.223`;
the 1.9M map is the same as before (3.72 ms then), so its change is the machine's.
With map.h5 format 3 (no database cameras, float32 poses: the 1.9M map's fixed part shrinks by
about 0.3 MB, so 1.5% holds 7,584 full and 57,651 compressed points instead of 6,328 and
51,444), two runs at load 1.6-1.8: 3.48 / 3.07 / 3.61 / 3.88 ms and 2.27 / 4.07 / 3.44 / 5.05
ms, 98 / 99 / 99 / 98% registered (all correct), ratios 1.264 and 1.241; last line
`points=1886884 registered_pct=98.0 median_ms=3.88 p90_ms=5.39 ms_ratio_1.9M_vs_100K=1.264`.
With compressed points by a cover of the images (compression.compressed_order: cover, the
default since), on an AVX2-only machine at load 4-5 (`--sizes 100000,0`, each order in turn):
a query gets 10.4K multi-matches at 100K and 29.2K at 1.9M instead of 3.9K and 12.0K; 100K
13.60 against 14.35 ms, 1.9M 16.33 against 12.52 ms (RANSAC 6.51 against 3.32 ms), 99 and 98%
registered either way, all correct; compressing the 1.9M map 32.8 against 37.6 s.
With positions on a 16-bit grid (map format 4; `--sizes 100000,0`, the float32 build of
62f884f and the grid build alternated twice, AVX2, 2 cores): the 1.9M map at 1.5% holds
7,285 full and 82,941 compressed points instead of 7,584 and 57,651, a query gets 33.3K
multi-matches instead of 29.2K, 99% registered (all correct) instead of 98%; 1.9M 9.68 / 12.22
against 8.99 / 11.57 ms, 100K 9.13 / 7.69 against 7.02 / 7.06 ms. The ratio went from 1.06 to
1.64 over the four runs, either binary, within 15 minutes: on a shared host it measures the host.

Last line:
    points=<n> registered_pct=<%> median_ms=<ms> p90_ms=<ms> ms_ratio_1.9M_vs_100K=<ratio>
for the largest map; the ratio is its median over that of the map nearest 100K
points. Exit code: the tool's; 1 with --check if a target of issue #15 is
missed (>= 95% registered, median <= 20 ms, ratio <= 1.3).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

from native_tool_args import add_bin_dir_argument, split_forwarded

LAST_LINE = re.compile(
    r"^points=(?P<points>\d+) registered_pct=(?P<registered>[-\d.]+) median_ms=(?P<median>[-\d.na]+) "
    r"p90_ms=(?P<p90>[-\d.na]+) ms_ratio_1\.9M_vs_100K=(?P<ratio>[-\d.na]+)$"
)
SIZE_LINE = re.compile(r"^size (?P<fields>.*)$")
B90_LAST_LINE = re.compile(
    r"^points=(?P<points>\d+) hybrid_b90_pct=(?P<hybrid>[-\d.e]+) best_baseline=(?P<best>[-\w]+) "
    r"best_baseline_b90_pct=(?P<best_b90>[-\d.e]+) ratio=(?P<ratio>[-\d.]+)$"
)
SWEEP_LINE = re.compile(r"^sweep (?P<fields>.*)$")
B90_DEFAULTS = {
    "--sizes": "100000",
    "--methods": "hybrid,kcover,kcd,random",
    "--budgets": "0.0025,0.005,0.0075,0.01,0.015,0.02,0.03,0.05",
}


def parse_fields(text: str) -> dict[str, float]:
    return {k: float(v) for k, v in (item.split("=", 1) for item in text.split())}


def load_average() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "unknown"


def b90_arguments(forwarded: list[str]) -> list[str]:
    """The B90 mode's defaults for the tool arguments not forwarded."""
    given = {a.split("=", 1)[0] for a in forwarded if a.startswith("--")}
    extra = [item for key, value in B90_DEFAULTS.items() if key not in given for item in (key, value)]
    return [*extra, *forwarded]


def print_b90_table(lines: list[str]) -> None:
    """Registered queries per method (rows) and budget (columns)."""
    rows = [dict(item.split("=", 1) for item in m["fields"].split()) for m in map(SWEEP_LINE.match, lines) if m]
    budgets = sorted({r["budget_pct"] for r in rows if r["method"] != "none"}, key=float)
    reference = next((r for r in rows if r["method"] == "none"), None)
    if reference:
        print(
            f"table: reference (none) registered {reference['registered']}/{reference['queries']}, "
            f"90% = {0.9 * int(reference['registered']):g}"
        )
    print("table: registered per budget (%): method " + " ".join(f"{b:>6}" for b in budgets))
    for method in dict.fromkeys(r["method"] for r in rows if r["method"] != "none"):
        cells = {r["budget_pct"]: r.get("registered", "n/a") for r in rows if r["method"] == method}
        print(f"table: {method:>8} " + " ".join(f"{cells.get(b, ''):>6}" for b in budgets))


def save_plot(rows: list[dict[str, float]], path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot: matplotlib is not installed; no PNG written", file=sys.stderr)
        return False
    points = [r["points"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(points, [r["median_ms"] for r in rows], "o-", label="median (CPU ms)")
    ax.plot(points, [r["p90_ms"] for r in rows], "s--", label="p90 (CPU ms)")
    ax.plot(points, [r["median_wall_ms"] for r in rows], "^:", label="median (wall ms)")
    for r in rows:
        ax.annotate(
            f"{r['registered_pct']:.0f}%",
            (r["points"], r["median_ms"]),
            textcoords="offset points",
            xytext=(4, -12),
            fontsize=8,
        )
    ax.set_xscale("log")
    ax.set_xlabel("map size (scene points; hybrid map at 1.5%)")
    ax.set_ylabel("ms per query (one thread, features excluded)")
    ax.set_ylim(bottom=0)  # growth reads as a ratio, not as a zoomed difference
    ax.set_title("Localization time vs map size (same queries; labels: registered)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def main(argv: list[str]) -> int:
    ours, forwarded = split_forwarded(argv)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_bin_dir_argument(parser)
    parser.add_argument(
        "--plot",
        default="localization_scale.png",
        help="PNG of time vs map size, written if matplotlib is installed ('' = none)",
    )
    parser.add_argument(
        "--check", action="store_true", help="fail if the targets of issue #15 (--b90: issue #13) are missed"
    )
    parser.add_argument(
        "--b90", action="store_true", help="B90 mode: methods x budgets on one map size (issue #13 at scale)"
    )
    args = parser.parse_args(ours)
    if args.b90:
        forwarded = b90_arguments(forwarded)
    tool = Path(args.bin_dir) / "bench_localization_scale"
    if not tool.exists():
        print(
            f"bench_localization_scale: {tool} not found; build plugins first "
            "(cmake -S plugins -B plugins/build && cmake --build plugins/build -j2)",
            file=sys.stderr,
        )
        return 2
    print(f"load_average before: {load_average()}")
    print("command: " + " ".join([str(tool), *forwarded]))
    proc = subprocess.run([str(tool), *forwarded], stdout=subprocess.PIPE, text=True)
    lines = proc.stdout.rstrip("\n").splitlines()
    for line in lines[:-1]:
        print(line)
    print(f"load_average after: {load_average()}")
    if proc.returncode != 0 or not lines:
        return proc.returncode or 1
    if args.b90:
        match = B90_LAST_LINE.match(lines[-1])
        if not match:
            print(f"bench_localization_scale: unexpected last line {lines[-1]!r}", file=sys.stderr)
            return 1
        print_b90_table(lines)
        status = 0
        if args.check and (match["ratio"] == "-" or float(match["ratio"]) > 0.6):
            print(f"target missed: ratio {match['ratio']} (<= 0.6)", file=sys.stderr)
            status = 1
        print(lines[-1])
        return status
    match = LAST_LINE.match(lines[-1])
    if not match:
        print(f"bench_localization_scale: unexpected last line {lines[-1]!r}", file=sys.stderr)
        return 1
    rows = [parse_fields(m["fields"]) for m in map(SIZE_LINE.match, lines) if m]
    if rows:
        print("curve: points registered_pct correct_pct median_ms p90_ms median_wall_ms")
        for r in rows:
            print(
                f"curve: {r['points']:.0f} {r['registered_pct']:.1f} {r['correct_pct']:.1f} "
                f"{r['median_ms']:.2f} {r['p90_ms']:.2f} {r['median_wall_ms']:.2f}"
            )
        if args.plot and save_plot(rows, Path(args.plot)):
            print(f"plot: {args.plot}")
    status = 0
    if args.check:
        registered, median, ratio = float(match["registered"]), float(match["median"]), float(match["ratio"])
        missed = []
        if registered < 95.0:
            missed.append(f"registered {registered:.1f}% (>= 95)")
        if median > 20.0:
            missed.append(f"median {median:.2f} ms (<= 20)")
        if ratio < 0 or ratio > 1.3:
            missed.append(f"ratio {ratio:.3f} (<= 1.3)")
        if missed:
            print("targets missed: " + ", ".join(missed), file=sys.stderr)
            status = 1
    print(lines[-1])
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
