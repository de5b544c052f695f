#!/usr/bin/env python3
"""Per-query localization time against hybrid maps of real scenes.

Runs the workflow on scenes of ../shared/data (every third image held out as
a query, the rest mapped with the given intrinsics and aligned to the ground
truth), compresses each to `--budget` (default 1.5%) with the hybrid method,
localizes the queries single-threaded and prints, per scene, registration,
errors and the per-query time breakdown from localization.csv (feature
extraction excluded). The last line is machine-readable:

    median_ms=<ms> p90_ms=<ms> queries=<n> registered=<n> features=<mean per query>

Usage: .venv/bin/python tests/benchmarks/bench_localization.py [--workdir DIR] [--scenes a b] [--budget 0.015]
"""

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
TIMING_COLUMNS = ["ms_words", "ms_matching", "ms_ransac", "ms_refinement", "ms_total"]


def scene_config(name: str, workdir: Path) -> dict:
    folder = DATA / name
    names = sorted(p.name for p in (folder / "images").iterdir())
    queries = workdir / f"{name}-queries.txt"
    queries.write_text("\n".join(names[2::3]) + "\n")
    return {
        "images": str(folder / "images"),
        "queries": str(queries),
        "intrinsics": str(folder / "gt" / "intrinsics.txt"),
        "reference_poses": str(folder / "gt" / "poses.txt"),
        "ground_truth": str(folder / "gt" / "poses.txt"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/hybridmap-bench-localization"))
    parser.add_argument("--scenes", nargs="+", default=["strecha-fountain-P11", "strecha-entry-P10", "dtu-scan37"])
    parser.add_argument("--budget", type=float, default=0.015)
    parser.add_argument("--max-image-size", type=int, default=1600)
    parser.add_argument("--vocabulary-size", type=int, default=1000)
    parser.add_argument("--cores", type=int, default=2)
    args = parser.parse_args()

    scenes = [s for s in args.scenes if (DATA / s / "images").is_dir()]
    if not scenes:
        sys.exit(f"none of {args.scenes} found in {DATA}")
    args.workdir.mkdir(parents=True, exist_ok=True)
    config = {
        "scenes": {s: scene_config(s, args.workdir) for s in scenes},
        "sfm": {"max_image_size": args.max_image_size, "max_num_features": 8192},
        "vocabulary": {"size": args.vocabulary_size},
        "compression": {"method": "hybrid", "budget": args.budget},
    }
    config_path = args.workdir / "bench-config.yaml"
    config_path.write_text(yaml.safe_dump(config))
    print(
        f"data: {', '.join(scenes)} from {DATA}; queries = every third image; "
        f"SIFT max {args.max_image_size} px, 8192 features; vocabulary {args.vocabulary_size} words; "
        f"hybrid map at budget {args.budget:g}; localize with 1 thread (rule threads overridden)"
    )
    command = [
        sys.executable,
        "-m",
        "snakemake",
        "-s",
        str(ROOT / "Snakefile"),
        "-d",
        str(args.workdir),
        "--configfile",
        str(config_path),
        "--cores",
        str(args.cores),
        "--keep-going",
        *[f"results/{s}/eval.json" for s in scenes],
        "--set-threads",
        "localize=1",
    ]
    subprocess.run(command)

    all_times, all_features, registered, queries = [], [], 0, 0
    for scene in scenes:
        results = args.workdir / "results" / scene
        if not (results / "eval.json").is_file():
            # A small scene's budget can be below the map's fixed bytes: compress says so.
            logs = sorted((args.workdir / "logs").glob(f"*/{scene}.log"))
            errors = [line for log in logs for line in log.read_text().splitlines() if "error:" in line]
            print(f"\n{scene}: no result: {errors[-1] if errors else 'see logs'}")
            continue
        evaluation = json.loads((results / "eval.json").read_text())
        with open(results / "localization.csv", newline="") as handle:
            rows = list(csv.DictReader(handle))
        times = {c: np.array([float(r[c]) for r in rows]) for c in TIMING_COLUMNS}
        features = [int(r["features"]) for r in rows]
        b = evaluation["map_bytes"]
        print(
            f"\n{scene}: {evaluation['registered']}/{evaluation['queries']} registered, "
            f"median error {evaluation['position_error']['p50']} m / {evaluation['rotation_error_deg']['p50']} deg; "
            f"map {b['total'] / 1e3:.1f} kB of {b['uncompressed'] / 1e3:.1f} kB uncompressed "
            f"({b['num_full_points']} full + {b['num_compressed_points']} compressed points); "
            f"{np.mean(features):.0f} features per query"
        )
        for column in TIMING_COLUMNS:
            print(
                f"  {column:14s} median {np.median(times[column]):8.2f} ms   p90 {np.percentile(times[column], 90):8.2f} ms"
            )
        all_times += list(times["ms_total"])
        all_features += features
        registered += evaluation["registered"]
        queries += evaluation["queries"]
    if not all_times:
        sys.exit("no scene produced a result")
    print(
        f"median_ms={np.median(all_times):.2f} p90_ms={np.percentile(all_times, 90):.2f} "
        f"queries={queries} registered={registered} features={np.mean(all_features):.0f}"
    )


if __name__ == "__main__":
    main()
