#!/usr/bin/env python3
"""Active Search benchmark: VPS alone, Active Search and exhaustive matching on a real scene.

On a scene of ../shared/data (default strecha-fountain-P11; also
strecha-entry-P10), every third image (names[2::3] of the sorted names) is
held out as a query and the rest mapped by the workflow (snakemake, config
written here into the work dir) into an uncompressed map
(`compression.method: none`: every SfM point is a full point). On that one
map, in one run:

  vps         localization.mode hybrid (no compressed points, so VPS + P3P
              RANSAC; the native `localize`)
  as          localization.mode active_search (the native `localize`)
  exhaustive  exhaustive nearest-neighbour matching of every query descriptor
              against every point + pycolmap.estimate_and_refine_absolute_pose
              (workflow/scripts/localize_exhaustive.py, in-process)

Each is scored by workflow/scripts/evaluate.py (registered queries, median
position / rotation error against gt/poses.txt, median per-query time from
localization.csv: `ms_total`, i.e. word assignment + matching + RANSAC +
refinement for the native modes, matching + pose for exhaustive; one core
each, see below) and the median time of each part. The data and
settings are printed; the last line is

    as_registered=<n> exhaustive_registered=<n> vps_registered=<n> as_median_ms=<ms> exhaustive_median_ms=<ms> queries=<n>

Usage:
    .venv/bin/python tests/benchmarks/bench_active_search.py [--scene strecha-entry-P10]
        [--workdir /tmp/bench_active_search/<scene>] [--max-image-size 1024] [--vocabulary-size 1000]
        [--snakefile Snakefile] [--checks N] [--cores 2] [--check]

`--check` exits 1 unless Active Search registers at least as many queries as
exhaustive matching and is at least 10x faster per query (median).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

# Per-query times are compared on one core each: the native localizer runs
# with --threads 1 (snakemake --cores 1 for the localization jobs) and numpy's
# BLAS (exhaustive matching) single-threaded; set before numpy is imported.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

ROOT = Path(__file__).resolve().parents[2]
SHARED_DATA = ROOT.parent / "shared" / "data"


def run_snakemake(snakefile: Path, workdir: Path, config: dict, cores: int, *args: str) -> float:
    config_path = workdir / "bench-config.yaml"
    config_path.write_text(yaml.safe_dump(config, sort_keys=False))
    command = [
        sys.executable,
        "-m",
        "snakemake",
        "-s",
        str(snakefile),
        "-d",
        str(workdir),
        "--configfile",
        str(config_path),
        "--cores",
        str(cores),
        *args,
    ]
    start = time.perf_counter()
    proc = subprocess.run(command, capture_output=True, text=True)
    if proc.returncode != 0:
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n", file=sys.stderr)
        raise SystemExit(f"snakemake failed ({proc.returncode}): {' '.join(command)}")
    return time.perf_counter() - start


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="strecha-fountain-P11", help="folder of ../shared/data")
    parser.add_argument("--data", type=Path, default=SHARED_DATA, help="folder holding the scenes")
    parser.add_argument(
        "--workdir", type=Path, default=None, help="work dir of the workflow (default /tmp/bench_active_search/<scene>)"
    )
    parser.add_argument("--snakefile", type=Path, default=ROOT / "Snakefile")
    parser.add_argument("--max-image-size", type=int, default=1024, help="sfm.max_image_size (SfM time)")
    parser.add_argument("--vocabulary-size", type=int, default=1000, help="vocabulary.size")
    parser.add_argument(
        "--checks",
        type=int,
        default=None,
        help="vocabulary.checks (kd-forest leaves checked per descriptor, map and query word "
        "assignment alike); default: the schema's",
    )
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--check", action="store_true", help="exit 1 if the targets are missed")
    parser.add_argument("--no-ablation", action="store_true", help="skip the Active Search variants")
    args = parser.parse_args(argv)

    scene_dir = (args.data / args.scene).resolve()
    if not (scene_dir / "images").is_dir():
        print(f"bench_active_search: {scene_dir}/images not found", file=sys.stderr)
        return 2
    workdir = (args.workdir or Path("/tmp/bench_active_search") / args.scene).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    names = sorted(p.name for p in (scene_dir / "images").iterdir() if p.is_file())
    queries = names[2::3]
    (workdir / "queries.txt").write_text("".join(f"{n}\n" for n in queries))
    scene = "scene"
    gt = scene_dir / "gt" / "poses.txt"
    config = {
        "scenes": {
            scene: {
                "images": str(scene_dir / "images"),
                "queries": str(workdir / "queries.txt"),
                "intrinsics": str(scene_dir / "gt" / "intrinsics.txt"),
                "reference_poses": str(gt),
                "ground_truth": str(gt),
            }
        },
        "sfm": {"max_image_size": args.max_image_size, "matcher": "exhaustive"},
        "vocabulary": {"size": args.vocabulary_size, **({"checks": args.checks} if args.checks else {})},
        "compression": {"method": "none"},
        "localization": {"mode": "hybrid"},
    }
    results = workdir / "results" / scene
    vocabulary_flags = [f"--localization.query_checks={args.checks}"] if args.checks else []
    out = workdir / ("bench" if args.checks is None else f"bench-checks{args.checks}")
    out.mkdir(exist_ok=True)
    figures: dict[str, dict] = {}
    wall: dict[str, float] = {}
    # SfM, vocabulary, words, map and query features on all cores, once.
    wall["build"] = run_snakemake(
        args.snakefile, workdir, config, args.cores, f"results/{scene}/map.h5", f"results/{scene}/queries.h5"
    )
    for label, mode in (("vps", "hybrid"), ("as", "active_search")):
        config["localization"] = {"mode": mode}
        wall[label] = run_snakemake(
            args.snakefile, workdir, config, 1, f"results/{scene}/eval.json", "--forcerun", "localize"
        )
        for name in ("poses.txt", "localization.csv", "eval.json"):
            shutil.copy(results / name, out / f"{label}_{name}")
        shutil.copy(workdir / "logs" / "localize" / f"{scene}.log", out / f"{label}_localize.log")
        figures[label] = json.loads((out / f"{label}_eval.json").read_text())

    # Exhaustive baseline on the same map, in-process.
    sys.path[:0] = [str(args.snakefile.resolve().parent / "workflow" / d) for d in ("scripts", "lib")]
    from evaluate import evaluate  # noqa: E402
    from localize_exhaustive import ExhaustiveOptions, localize_exhaustive  # noqa: E402

    options = ExhaustiveOptions()
    start = time.perf_counter()
    localize_exhaustive(
        results / "map.h5",
        results / "queries.h5",
        out / "exhaustive_poses.txt",
        out / "exhaustive_localization.csv",
        options,
    )
    wall["exhaustive"] = time.perf_counter() - start
    thresholds = yaml.safe_load((args.snakefile.resolve().parent / "schemas" / "config.schema.yaml").read_text())[
        "properties"
    ]["evaluation"]["properties"]["thresholds"]["default"]
    figures["exhaustive"] = evaluate(
        scene,
        out / "exhaustive_poses.txt",
        gt,
        results / "queries.h5",
        out / "exhaustive_localization.csv",
        results / "map.h5",
        thresholds,
    )
    (out / "exhaustive_eval.json").write_text(json.dumps(figures["exhaustive"], indent=2))

    import h5py

    with h5py.File(results / "map.h5", "r") as f:
        num_points, num_images = int(f.attrs["num_full_points"]), int(f.attrs["num_images"])
        num_words = int(f.attrs["vocabulary_num_words"])
    with h5py.File(results / "queries.h5", "r") as f:
        offsets = f["features/offsets"][()]
        features = [int(b - a) for a, b in zip(offsets[:-1], offsets[1:])]
    print(
        f"scene {args.scene}: {len(names)} images, {len(queries)} queries held out (names[2::3]: "
        f"{' '.join(queries)}), map {num_images} images / {num_points} full points (method none), "
        f"vocabulary {num_words} words (checks {args.checks or 'schema default'}); query features {features}"
    )
    print(
        f"settings: sfm.max_image_size={args.max_image_size} matcher=exhaustive, schema defaults otherwise "
        f"(VPS tau 0.7, N_t 100, R 0.2, 12 inliers, sqrt(10) px; Active Search combined, N_3D 200, "
        f"ratio 0.6, level 2/3 at 5,000 features, point filter + RANSAC pre-filter on camera sets k=10, 60 deg); "
        f"exhaustive {options}; one core per method (localize --threads 1, BLAS 1 thread); "
        f"map build {wall['build']:.0f} s; work dir {workdir}"
    )
    print(
        f"{'method':<11} {'registered':>10} {'pos p50':>10} {'rot p50 deg':>12} {'ms p50':>9} {'ms p90':>9} "
        f"{'wall s':>8}"
    )
    for label in ("vps", "as", "exhaustive"):
        r = figures[label]
        print(
            f"{label:<11} {r['registered']:>4}/{r['queries']:<5} {r['position_error']['p50'] or float('nan'):>10.4f} "
            f"{r['rotation_error_deg']['p50'] or float('nan'):>12.4f} {r['time_ms']['median']:>9.2f} "
            f"{r['time_ms']['p90']:>9.2f} {wall[label]:>8.1f}"
        )
        for q in r["per_query"]:
            print(
                f"    {label:<10} {q['name']:<12} registered={int(q['registered'])} "
                f"pos={q['position_error']} rot_deg={q['rotation_error_deg']}"
            )
    import csv
    import statistics

    for label in ("vps", "as", "exhaustive"):
        with open(out / f"{label}_localization.csv", newline="") as handle:
            rows = list(csv.DictReader(handle))
        parts = {
            k: statistics.median(float(r[k] or 0) for r in rows)
            for k in ("ms_words", "ms_matching", "ms_ransac", "ms_refinement", "ms_total")
        }
        matches = statistics.median(int(r["unique_matches"]) for r in rows)
        print(
            f"{label:<11} median ms: words {parts['ms_words']:.2f} matching {parts['ms_matching']:.2f} "
            f"ransac {parts['ms_ransac']:.2f} refinement {parts['ms_refinement']:.2f} total {parts['ms_total']:.2f}; "
            f"median matches {matches}"
        )
    if not args.no_ablation:
        # Active Search variants on the same map: the native binary directly,
        # with the flags the workflow passed plus one change each.
        binary = args.snakefile.resolve().parent / "plugins" / "build" / "bin" / "localize"
        variants = {
            "direct": ["--localization.active_search_strategy=direct"],
            "afterwards": ["--localization.active_search_strategy=afterwards"],
            "no_point_filter": ["--localization.active_search_point_filter=false"],
            "no_prefilter": ["--localization.active_search_ransac_prefilter=false"],
            "no_camera_sets": ["--localization.active_search_camera_sets=false"],
            "n3d_0 (=VPS)": ["--localization.active_search_num_neighbors=0"],
        }
        print("Active Search ablation (native localize, --threads 1):")
        for label, extra in variants.items():
            tag = label.split()[0]
            poses, csv_path = out / f"ablation_{tag}_poses.txt", out / f"ablation_{tag}_localization.csv"
            subprocess.run(
                [
                    str(binary),
                    "--map",
                    str(results / "map.h5"),
                    "--queries",
                    str(results / "queries.h5"),
                    "--vocabulary",
                    str(results / "vocabulary.h5"),
                    "--poses",
                    str(poses),
                    "--csv",
                    str(csv_path),
                    "--localization.mode=active_search",
                    *vocabulary_flags,
                    *extra,
                    "--threads",
                    "1",
                ],
                check=True,
                capture_output=True,
                text=True,
            )
            r = evaluate(scene, poses, gt, results / "queries.h5", csv_path, None, thresholds)
            with open(csv_path, newline="") as handle:
                rows = list(csv.DictReader(handle))
            m3d2d = statistics.median(int(x["multi_matches"]) for x in rows)
            match_ms = statistics.median(float(x["ms_matching"]) for x in rows)
            print(
                f"    {label:<16} registered {r['registered']}/{r['queries']} pos p50 "
                f"{r['position_error']['p50'] or float('nan'):.4f} rot p50 "
                f"{r['rotation_error_deg']['p50'] or float('nan'):.4f} deg; matching {match_ms:.2f} ms, "
                f"median 3D-to-2D matches {m3d2d}"
            )
    as_r, ex_r, vps_r = figures["as"], figures["exhaustive"], figures["vps"]
    as_ms, ex_ms = as_r["time_ms"]["median"], ex_r["time_ms"]["median"]
    status = 0
    if args.check and (as_r["registered"] < ex_r["registered"] or not as_ms * 10.0 <= ex_ms):
        print(
            f"targets missed: as {as_r['registered']} vs exhaustive {ex_r['registered']} registered, "
            f"speed-up {ex_ms / as_ms:.1f}x (>= 10)",
            file=sys.stderr,
        )
        status = 1
    print(
        f"as_registered={as_r['registered']} exhaustive_registered={ex_r['registered']} "
        f"vps_registered={vps_r['registered']} as_median_ms={as_ms:.2f} exhaustive_median_ms={ex_ms:.2f} "
        f"queries={as_r['queries']}"
    )
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
