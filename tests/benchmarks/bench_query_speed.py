#!/usr/bin/env python3
"""Per-query localization time of one localize binary against another on existing maps.

Reads the outputs of a sweep (bench_operating_point.py or a config with a
`sweep:` block): `<results>/<scene>/queries.h5`,
`<results>/<scene>/sweep/<method>/<budget>/map.h5` and the vocabulary (the
map's, or `--vocabulary`). On the timed map (default DTU scan37, hybrid, 1.5%)
it runs the candidate binary with the default query word assignment (the
vocabulary-tree descent), the same with the exact scan, and the baseline binary
(if given), interleaved `--reps` times, single-threaded; the machine may be
shared, so per query it takes the least time of the repetitions for every
stage and reports the median over queries of those (plus the plain median of
each run, the thread CPU time and the load average). On every map of
`--scenes` x `--budgets` it compares registrations and poses of the candidate
with the baseline (and with the exact scan): poses.txt identical, or the
largest centre and rotation difference over the queries both register and
the queries only one of them registers. It then runs
`bin/benchmark/bench_score_kernels` (beside the candidate's `localize`) with
the timed map's full points, the median query's features and the vocabulary's
words and tree: `floor_ms` is the time the descriptor products of one such
query (every feature against every full point, and the tree descent) take at
this CPU's peak multiply rate, a bound no kernel beats. The last line is
machine-readable:

    median_ms=<ms> cpu_median_ms=<ms> baseline_median_ms=<ms> baseline_cpu_median_ms=<ms> ratio=<cpu candidate / baseline> registered=<n> exact_registered=<n> queries=<n> load=<1-min average> kernel=<descriptor kernel> floor_ms=<ms>

`kernel` is the SIMD kernel of the descriptor scans the candidate ran with
(localize's summary line: avx512-vnni, avx2 or portable). It decides most of
the time: DTU scan37 at 1.5% took 8.6 ms a query on a machine with AVX-512
VNNI and 14.4 ms on a quiet, shared AVX2 machine (AMD EPYC, Zen 2;
floor_ms 8.7; 23.0 ms in the same run before the batched AVX2 kernels,
2026-12-17; an hour later, with the host busy, 25 and 39 ms at floor_ms
10.6), so absolute times compare only across runs with the same kernel, and
on a shared machine only within one run (--baseline). With the 16-branch tree
of vocabulary.tree_branching 0 (the shared 352 words): 14.56-15.21 against
16.05-17.06 ms for the 10-branch build and maps (--baseline-results), load
1.0-1.4, floor_ms 7.9-8.3 (2026-12-17). With the Levenberg-Marquardt
refinement instead of Ceres: 12.03-12.46 against 13.00-13.52 ms (refinement
0.38 against 1.16-1.24), load 0.2-0.6, floor_ms 7.2-7.4 (2026-12-18).

Usage: .venv/bin/python tests/benchmarks/bench_query_speed.py --results DIR \\
    [--localize plugins/build/bin/localize] [--baseline OTHER_BIN] [--reps 3] \\
    [--timed dtu:0.015] [--scenes dtu fountain entry temple] [--budgets 0.015 0.03] \\
    [--baseline-results DIR --baseline-vocabulary FILE]

A change of the vocabulary tree (a new vocabulary.h5 with the same words) needs maps compressed
with the new file (the map records its vocabulary's checksum): --results holds those, and
--baseline-results / --baseline-vocabulary the maps and vocabulary the baseline runs on.
"""

import argparse
import csv
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))

from hybridmap.api import find_vocabulary  # noqa: E402

from bench_matching import errors, read_poses  # noqa: E402

# The binary the workflow runs (workflow/rules/common.smk PLUGIN_BIN).
LOCALIZE = ROOT / "plugins" / "build" / "bin" / "localize"
STAGES = ["ms_words", "ms_matching", "ms_ransac", "ms_refinement", "ms_total", "cpu_ms_total"]


def variant_dir(results: Path, scene: str, method: str, budget: str) -> Path:
    """A sweep variant's folder (workflow/rules/sweep.smk): map.h5, poses.txt, eval.json."""
    return results / scene / "sweep" / method / budget


def localize(binary: Path, results: Path, scene: str, method: str, budget: str, vocabulary, out: Path, extra):
    map_path = variant_dir(results, scene, method, budget) / "map.h5"
    command = [
        str(binary),
        "--map",
        str(map_path),
        "--vocabulary",
        str(vocabulary or maps_vocabulary(map_path, results)),
        "--queries",
        str(results / scene / "queries.h5"),
        "--poses",
        str(out.with_suffix(".txt")),
        "--csv",
        str(out.with_suffix(".csv")),
        "--threads",
        "1",
        *extra,
    ]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{binary} failed on {scene} {method} {budget}: {done.stderr.strip()}")
    with open(out.with_suffix(".csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    return rows, out.with_suffix(".txt"), descriptor_kernel(done.stderr)


def descriptor_kernel(stderr: str) -> str:
    """The descriptor kernel localize's summary line names ('?' for a binary that does not say)."""
    found = re.search(r"; (\S+) descriptor kernels\)", stderr)
    return found.group(1) if found else "?"


def maps_vocabulary(map_path: Path, results: Path) -> Path:
    """The vocabulary a sweep's map names: its `vocabulary_path` is relative to
    the sweep's work dir (the parent of `results`), wherever the benchmark runs."""
    return find_vocabulary(map_path, root=results.parent)


def kernel_floor(
    localize_binary: Path, map_path: Path, results: Path, vocabulary, features: int, required: bool = True
) -> dict:
    """bench_score_kernels' last line (as a dict) for the timed map's query, {} without the tool. A
    failing tool ends the benchmark, or with `required` False is reported and gives {}."""
    tool = localize_binary.parent / "benchmark" / "bench_score_kernels"
    if not tool.is_file():
        print(f"(no {tool}: floor not measured)")
        return {}
    with h5py.File(map_path, "r") as f:
        points = int(f.attrs["num_full_points"])
    vocabulary = vocabulary or maps_vocabulary(map_path, results)
    with h5py.File(vocabulary, "r") as f:
        words = f["words/centre"].shape[0]
        levels = sum(1 for name in f["tree"] if name.startswith("level_")) if "tree" in f else 0
        branching = int(f.attrs["tree_branching"])
    command = [str(tool), "--points", str(points), "--features", str(features), "--words", str(words)]
    command += ["--branching", str(branching), "--levels", str(max(levels, 1))]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        if required:
            sys.exit(f"{tool} failed: {done.stderr.strip()}")
        print(f"({tool} failed, floor not measured: {done.stderr.strip()})")
        return {}
    lines = done.stdout.strip().splitlines()
    for line in lines[:-1]:
        print("  " + line)
    return dict(field.split("=", 1) for field in lines[-1].split())


def pose_differences(baseline_poses: Path, candidate_poses: Path) -> str:
    """'identical to baseline', or the largest centre and rotation differences
    over the queries both register and how many only one registers."""
    if baseline_poses.read_bytes() == candidate_poses.read_bytes():
        return "identical to baseline"
    base, cand = read_poses(baseline_poses), read_poses(candidate_poses)
    both = sorted(base.keys() & cand.keys())
    diffs = [errors(cand[name], base[name]) for name in both]
    centre = max((d[0] for d in diffs), default=0.0)
    angle = max((d[1] for d in diffs), default=0.0)
    return (
        f"differ from baseline: {len(both)} in both, largest difference {centre:.3g} (centre, scene units) "
        f"and {angle:.3g} deg; {len(base.keys() - cand.keys())} baseline only, "
        f"{len(cand.keys() - base.keys())} candidate only"
    )


def registered(rows) -> int:
    return sum(int(r["registered"]) for r in rows)


def summary(runs) -> dict:
    """Median over queries of each stage's least time over the runs."""
    n = len(runs[0])
    return {k: statistics.median(min(float(run[q][k]) for run in runs) for q in range(n)) for k in STAGES}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, required=True, help="results/ folder of a sweep")
    parser.add_argument("--localize", type=Path, default=LOCALIZE)
    parser.add_argument("--baseline", type=Path, help="localize binary to compare with (e.g. a build of main)")
    parser.add_argument("--vocabulary", type=Path, help="vocabulary.h5 (default: the maps' vocabulary_path)")
    parser.add_argument(
        "--baseline-results",
        type=Path,
        help="results/ folder of the baseline runs (default: --results): with --baseline-vocabulary, maps built "
        "on another vocabulary file, e.g. the same words with another tree (plugins/benchmark/"
        "rebuild_vocabulary_tree.cc); the maps must hold the same points for the comparison to mean anything",
    )
    parser.add_argument(
        "--baseline-vocabulary", type=Path, help="vocabulary.h5 of the baseline runs (default: --vocabulary)"
    )
    parser.add_argument("--method", default="hybrid")
    parser.add_argument("--timed", default="dtu:0.015", help="scene:budget of the timed map")
    parser.add_argument("--scenes", nargs="+", default=["dtu", "fountain", "entry", "temple"])
    parser.add_argument("--budgets", nargs="+", default=["0.015", "0.03"])
    parser.add_argument("--reps", type=int, default=3)
    args = parser.parse_args()

    timed_scene, timed_budget = args.timed.split(":")
    baseline_results = args.baseline_results or args.results
    baseline_vocabulary = args.baseline_vocabulary or args.vocabulary
    variants = [
        ("candidate", args.localize, args.results, args.vocabulary, []),
        ("exact", args.localize, args.results, args.vocabulary, ["--localization.query_assignment", "exact"]),
    ]
    if args.baseline is not None:
        variants.insert(0, ("baseline", args.baseline, baseline_results, baseline_vocabulary, []))
    print(
        f"data: {args.results}; method {args.method}; timed map {timed_scene} at {timed_budget}; "
        f"{args.reps} interleaved runs of {', '.join(v[0] for v in variants)}; defaults otherwise, 1 thread; "
        f"vocabulary {args.vocabulary or 'of the maps'}; baseline: {baseline_results}, vocabulary "
        f"{baseline_vocabulary or 'of the maps'}"
    )
    loads = []
    kernels = {}
    with tempfile.TemporaryDirectory(prefix="bench-query-speed-") as tmp:
        runs = {name: [] for name, _, _, _, _ in variants}
        for rep in range(args.reps):
            for name, binary, results, vocabulary, extra in variants:
                out = Path(tmp) / f"{name}-{rep}"
                rows, _, kernels[name] = localize(
                    binary, results, timed_scene, args.method, timed_budget, vocabulary, out, extra
                )
                runs[name].append(rows)
                loads.append(os.getloadavg()[0])
        print(
            f"\n{'variant':<10} {'registered':>10} "
            + " ".join(f"{k:>13}" for k in STAGES)
            + "  per-run median ms_total"
        )
        stats = {}
        for name, _, _, _, _ in variants:
            stats[name] = summary(runs[name])
            regs = ",".join(str(registered(r)) for r in runs[name])
            medians = ",".join(f"{statistics.median(float(x['ms_total']) for x in r):.1f}" for r in runs[name])
            print(f"{name:<10} {regs:>10} " + " ".join(f"{stats[name][k]:>13.2f}" for k in STAGES) + f"  {medians}")
        print(f"(median over {len(runs['candidate'][0])} queries of each stage's least time over {args.reps} runs, ms)")
        print(
            f"load average (1 min) during the timed runs: {min(loads):.2f} - {max(loads):.2f} on {os.cpu_count()} cores"
        )
        print("descriptor kernels: " + ", ".join(f"{name} {kernel}" for name, kernel in kernels.items()))

        print(f"\n{'scene':<10} {'budget':>7} {'queries':>7} {'candidate':>9} {'exact':>6} {'baseline':>8}  poses")
        for scene in args.scenes:
            for budget in args.budgets:
                if not (variant_dir(args.results, scene, args.method, budget) / "map.h5").is_file():
                    print(f"{scene:<10} {budget:>7}  (no map)")
                    continue
                got = {}
                for name, binary, results, vocabulary, extra in variants:
                    got[name] = localize(
                        binary,
                        results,
                        scene,
                        args.method,
                        budget,
                        vocabulary,
                        Path(tmp) / f"all-{name}",
                        extra,
                    )
                base = got.get("baseline")
                same = "" if base is None else pose_differences(base[1], got["candidate"][1])
                print(
                    f"{scene:<10} {budget:>7} {len(got['candidate'][0]):>7} {registered(got['candidate'][0]):>9} "
                    f"{registered(got['exact'][0]):>6} {registered(base[0]) if base else '-':>8}  {same}"
                )
    c = stats["candidate"]
    b = stats.get("baseline")
    print("\ndescriptor products of the median query at this CPU's peak (bench_score_kernels):")
    floor = kernel_floor(
        args.localize,
        variant_dir(args.results, timed_scene, args.method, timed_budget) / "map.h5",
        args.results,
        args.vocabulary,
        round(statistics.median(int(r["features"]) for r in runs["candidate"][0])),
    )
    print(
        f"median_ms={c['ms_total']:.2f} cpu_median_ms={c['cpu_ms_total']:.2f} "
        f"baseline_median_ms={b['ms_total'] if b else float('nan'):.2f} "
        f"baseline_cpu_median_ms={b['cpu_ms_total'] if b else float('nan'):.2f} "
        f"ratio={c['cpu_ms_total'] / b['cpu_ms_total'] if b else float('nan'):.3f} "
        f"registered={registered(runs['candidate'][0])} exact_registered={registered(runs['exact'][0])} "
        f"queries={len(runs['candidate'][0])} load={statistics.median(loads):.2f} kernel={kernels['candidate']} "
        f"floor_ms={floor.get('floor_ms', 'nan')}"
    )


if __name__ == "__main__":
    main()
