#!/usr/bin/env python3
"""Matching and query word assignment of the localizer on compressed maps of real scenes.

Takes the workflow's outputs of real scenes (scene.h5, descriptors.h5,
words.h5, queries.h5 under --results/<scene>/ and the vocabulary (the scene's
own vocabulary.h5 there, or --results/_shared/vocabulary.h5), e.g. a run of
the four scenes of ../shared/data with every third image a query), builds
hybrid maps with the native `compress` at each budget (fractions of the
uncompressed map's bytes; a budget below a map's fixed bytes is refused and
reported), and localizes the queries with the native `localize`, one thread,
once per variant on the same map files:

  before         ratio_test_scope word, query_assignment forest (the
                 defaults before issue #13: in-word ratio test, kd-forest at
                 localization.query_checks)
  word_exact     ratio_test_scope word, exact query words
  global_exact   ratio_test_scope global, exact query words
  global_forest  ratio_test_scope global, kd-forest query words
  tree1          ratio_test_scope global, tree descent, beam 1
  default        the defaults (global ratio test, tree descent, beam 2)
  tree3          ratio_test_scope global, tree descent, beam 3
  no_empty       the defaults, but only features whose word holds full points
                 are searched (search_empty_words false)

Per scene, budget and variant it prints registered queries (and how many of
them are off the ground truth by more than 5 degrees), the median unique
matches per query, the median multi-matches, the median time per query
(`cpu_ms_total` of localization.csv, the localizing thread's CPU time, and
`ms_total`, wall-clock: words + matching + RANSAC + refinement; feature
extraction excluded; each query's minimum over --repeats runs, as the
machine may be shared) and the median wall-clock word-assignment, matching
and RANSAC times. The `*_ms` figures of the last line are CPU times. The last
line is machine-readable:

    scenes=<n> maps=<n> queries=<n> before_registered=<n> default_registered=<n> global_exact_registered=<n>
    before_unique_median=<m> default_unique_median=<m> default_median_ms=<ms> global_exact_median_ms=<ms>
    dtu_default_median_ms=<ms> dtu_default_registered=<n> dtu_exact_registered=<n>

(one line; "dtu" is the scene whose name contains "dtu", at all budgets).

Usage:
    .venv/bin/python tests/benchmarks/bench_matching.py [--results /work/cache/op/results]
        [--scenes fountain entry dtu temple] [--budgets 0.01 0.015 0.03 0.05] [--workdir /tmp/bench_matching]
        [--bin plugins/build/bin] [--variants default before ...]
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
TIMES = ["ms_words", "ms_matching", "ms_ransac", "ms_refinement", "ms_total", "cpu_ms_total"]

VARIANTS = {
    "before": ["--localization.ratio_test_scope=word", "--localization.query_assignment=forest"],
    "word_exact": ["--localization.ratio_test_scope=word", "--localization.query_assignment=exact"],
    "global_exact": ["--localization.ratio_test_scope=global", "--localization.query_assignment=exact"],
    "global_forest": ["--localization.ratio_test_scope=global", "--localization.query_assignment=forest"],
    "tree1": ["--localization.query_tree_beam=1"],
    "default": [],
    "tree3": ["--localization.query_tree_beam=3"],
    "no_empty": ["--localization.search_empty_words=false"],
}


def read_poses(path: Path) -> dict[str, np.ndarray]:
    poses = {}
    for line in path.read_text().splitlines():
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        poses[fields[0]] = np.array([float(v) for v in fields[1:8]])
    return poses


def rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    Re, Rt = rotation(estimate[:4]), rotation(truth[:4])
    ce, ct = -Re.T @ estimate[4:], -Rt.T @ truth[4:]
    angle = np.degrees(np.arccos(np.clip((np.trace(Re @ Rt.T) - 1) / 2, -1, 1)))
    return float(np.linalg.norm(ce - ct)), float(angle)


def ground_truth_of(results: Path) -> Path | None:
    """gt/poses.txt of the scene, from the workflow's config next to results/."""
    config = results.parent.parent / "config.yaml"
    if not config.is_file():
        return None
    import yaml

    scenes = yaml.safe_load(config.read_text()).get("scenes", {})
    gt = scenes.get(results.name, {}).get("ground_truth")
    return Path(gt) if gt else None


def scene_vocabulary(results: Path, scene: str) -> Path | None:
    """The vocabulary the workflow gave `scene` (workflow/rules/common.smk vocabulary_file): its own
    (vocabulary.policy per_scene) or the shared one (the default policy); None when neither exists."""
    for candidate in (results / scene / "vocabulary.h5", results / "_shared" / "vocabulary.h5"):
        if candidate.is_file():
            return candidate
    return None


def run(command: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(command, capture_output=True, text=True)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("/work/cache/op/results"))
    parser.add_argument("--scenes", nargs="+", default=["fountain", "entry", "dtu", "temple"])
    parser.add_argument("--budgets", nargs="+", type=float, default=[0.01, 0.015, 0.03, 0.05])
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/bench_matching"))
    parser.add_argument("--bin", type=Path, default=ROOT / "plugins" / "build" / "bin")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="runs per variant; times are each query's minimum (the machine is shared)",
    )
    parser.add_argument("--rebuild-maps", action="store_true", help="compress again even if the map exists")
    args = parser.parse_args(argv)

    print(
        f"results: {args.results}; budgets {args.budgets} (hybrid, compress defaults); localize --threads 1; "
        f"binaries {args.bin}"
    )
    table = []  # (scene, budget, variant, figures)
    for scene in args.scenes:
        results = args.results / scene
        needed = ["scene.h5", "descriptors.h5", "words.h5", "queries.h5"]
        vocabulary = scene_vocabulary(args.results, scene)
        missing = [n for n in needed if not (results / n).is_file()] + ([] if vocabulary else ["vocabulary.h5"])
        if missing:
            print(f"\n{scene}: missing inputs in {results} ({', '.join(missing)})")
            continue
        gt_path = ground_truth_of(results)
        truth = read_poses(gt_path) if gt_path and gt_path.is_file() else {}
        out = args.workdir / scene
        out.mkdir(parents=True, exist_ok=True)
        for budget in args.budgets:
            map_path = out / f"map_hybrid_{budget:g}.h5"
            if args.rebuild_maps or not map_path.is_file():
                proc = run(
                    [
                        str(args.bin / "compress"),
                        "--scene",
                        str(results / "scene.h5"),
                        "--descriptors",
                        str(results / "descriptors.h5"),
                        "--words",
                        str(results / "words.h5"),
                        "--vocabulary",
                        str(vocabulary),
                        "--output",
                        str(map_path),
                        "--compression.method=hybrid",
                        f"--compression.budget={budget}",
                    ]
                )
                if proc.returncode != 0:
                    print(f"\n{scene} {100 * budget:g}%: compress refused: {proc.stderr.strip().splitlines()[-1:]}")
                    continue
            import h5py

            with h5py.File(map_path, "r") as f:
                num_full, num_compressed = int(f.attrs["num_full_points"]), int(f.attrs["num_compressed_points"])
                bytes_used = int(f.attrs["bytes_used"])
            print(
                f"\n{scene} {100 * budget:g}%: {bytes_used / 1e3:.1f} kB, {num_full} full + {num_compressed} "
                f"compressed points"
            )
            print(
                f"  {'variant':14s} {'registered':>10s} {'off>5deg':>8s} {'unique':>7s} {'multi':>7s} "
                f"{'cpu ms/q':>9s} {'wall ms/q':>9s} {'ms words':>9s} {'ms match':>9s} {'ms ransac':>9s}"
            )
            for variant in args.variants:
                poses, csv_path = out / f"poses_{budget:g}_{variant}.txt", out / f"loc_{budget:g}_{variant}.csv"
                start = time.perf_counter()
                runs = []
                for _ in range(args.repeats):
                    proc = run(
                        [
                            str(args.bin / "localize"),
                            "--map",
                            str(map_path),
                            "--queries",
                            str(results / "queries.h5"),
                            "--vocabulary",
                            str(vocabulary),
                            "--poses",
                            str(poses),
                            "--csv",
                            str(csv_path),
                            "--threads",
                            "1",
                            *VARIANTS[variant],
                        ]
                    )
                    if proc.returncode != 0:
                        break
                    with open(csv_path, newline="") as handle:
                        runs.append([r for r in csv.DictReader(handle) if not r["error"]])
                if proc.returncode != 0:
                    print(f"  {variant}: localize failed: {proc.stderr.strip()[-300:]}")
                    continue
                wall = (time.perf_counter() - start) / args.repeats
                # Results are deterministic; times are the per-query minimum over the repeats.
                rows = runs[-1]
                for column in TIMES:
                    for k, row in enumerate(rows):
                        row[column] = min(float(r[k][column]) for r in runs)
                estimates = read_poses(poses)
                off = sum(1 for name, pose in estimates.items() if name in truth and errors(pose, truth[name])[1] > 5.0)
                figures = {
                    "queries": len(rows),
                    "registered": sum(int(r["registered"]) for r in rows),
                    "off": off,
                    "unique": float(np.median([int(r["unique_matches"]) for r in rows])),
                    "multi": float(np.median([int(r["multi_matches"]) for r in rows])),
                    "ms": float(np.median([float(r["cpu_ms_total"]) for r in rows])),
                    "wall_ms": float(np.median([float(r["ms_total"]) for r in rows])),
                    "ms_words": float(np.median([float(r["ms_words"]) for r in rows])),
                    "ms_matching": float(np.median([float(r["ms_matching"]) for r in rows])),
                    "ms_ransac": float(np.median([float(r["ms_ransac"]) for r in rows])),
                    "wall_s": wall,
                }
                table.append((scene, budget, variant, figures))
                print(
                    f"  {variant:14s} {figures['registered']:>5d}/{figures['queries']:<4d} {off:>8d} "
                    f"{figures['unique']:>7.0f} {figures['multi']:>7.0f} {figures['ms']:>9.2f} {figures['wall_ms']:>9.2f} "
                    f"{figures['ms_words']:>9.2f} {figures['ms_matching']:>9.2f} {figures['ms_ransac']:>9.2f}"
                )
    if not table:
        print("no scene produced a result", file=sys.stderr)
        return 1

    def total(variant: str, key: str, scene_part: str = "") -> int:
        return sum(int(f[key]) for s, _, v, f in table if v == variant and scene_part in s)

    def median(variant: str, key: str, scene_part: str = "") -> float:
        values = [f[key] for s, _, v, f in table if v == variant and scene_part in s]
        return float(np.median(values)) if values else float("nan")

    maps = len({(s, b) for s, b, _, _ in table})
    print(
        f"scenes={len({s for s, _, _, _ in table})} maps={maps} queries={total('default', 'queries')} "
        f"before_registered={total('before', 'registered')} default_registered={total('default', 'registered')} "
        f"global_exact_registered={total('global_exact', 'registered')} "
        f"before_unique_median={median('before', 'unique'):g} default_unique_median={median('default', 'unique'):g} "
        f"default_median_ms={median('default', 'ms'):.2f} global_exact_median_ms={median('global_exact', 'ms'):.2f} "
        f"dtu_default_median_ms={median('default', 'ms', 'dtu'):.2f} "
        f"dtu_default_registered={total('default', 'registered', 'dtu')} "
        f"dtu_exact_registered={total('global_exact', 'registered', 'dtu')}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
