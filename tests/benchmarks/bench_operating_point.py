#!/usr/bin/env python3
"""Operating point: which map budget localizes, per method, on the real scenes.

On the four scenes of ../shared/data (strecha-fountain-P11, strecha-entry-P10,
dtu-scan37, middlebury-templeRing; every third image, names[2::3] of the
sorted names (`--query-split K`: names[K::3]), held out as a query, the rest mapped with the given intrinsics
and aligned to the ground truth), the workflow runs at its DEFAULT settings
(SIFT at 1,600 px, the default vocabulary policy and localizer) with the
compression sweep (workflow/rules/sweep.smk): hybrid, kcover, kcd and random
at budgets 0.5, 0.75, 1, 1.5, 2, 3, 5, 7.5 and 10% of the uncompressed map's
bytes (as `compress` counts them), plus the uncompressed reference rows
(Active Search on the method-none map, and exhaustive matching).

Printed per scene: registered queries, median position / rotation error and
median ms per query (features excluded, one localization thread) for every
method and budget; then per method the B90: the smallest budget at which the
method registers at least 90% of what the uncompressed map registers (the
Active Search reference row; '-' when no budget reaches it). The last line is
machine-readable:

    scenes=4 hybrid_b90_max_pct= best_baseline_b90_min_pct= hybrid_device_kb_at_b90= median_ms= registered_at_1.5pct= hybrid_poses_off=

hybrid_b90_max_pct is the largest hybrid B90 over the scenes,
best_baseline_b90_min_pct the smallest B90 of the best baseline (kcover, kcd
or random) over the scenes, hybrid_device_kb_at_b90 the largest device bytes
(map plus its share of the vocabulary, eval.json `device_bytes`) of a hybrid
map at its B90, median_ms the median ms per query of the hybrid maps at 1.5%
(the upper middle of the scenes' medians; timed again after the sweep, see
below), registered_at_1.5pct the hybrid queries registered at 1.5%
over all scenes ("n/N"), hybrid_poses_off the registered hybrid poses of the
sweep farther than 0.5 m or 5 degrees from the ground truth over all its
registered poses ("n/N"). The B90 counts registered queries, as the issue
defines it; the `off` column and hybrid_poses_off show whether wrong poses
are part of that count.

Also printed per scene: each variant's device bytes (eval.json
`device_bytes.total`: the map plus its share of the shared vocabulary);
the fixed bytes and each method's point bytes (map minus fixed) at its B90;
hybrid's B90 over the best baseline's in budget and in point bytes, and
which budgets of the grid are <= 0.6 x the best baseline's B90 ("none": the
ratio target cannot be met on this grid whatever hybrid does); and whether
hybrid meets the issue-#13 targets (B90 <= 3% and <= 0.6 x the best
baseline's B90).

The sweep localizes while Snakemake runs other jobs (`--cores`), so its
times measure the machine's load as much as the localizer. After the sweep
the hybrid maps at 1.5% are therefore localized again, one at a time, on one
thread, `--timing-reps` times (default 3; 0 keeps the sweep's times): per
query the least total time of the runs (features excluded: localize's
`ms_total`), the median over the scene's queries of all splits. Printed per
scene beside the sweep's own median (and whether the runs wrote the sweep's
poses, as they should), and used for median_ms. Then the floor of that
scene's queries (bench_query_speed's `floor_ms`: the descriptor products of
its median query at this CPU's peak multiply rate, bench_score_kernels) and
the median over it: the shared host's speed moves by ~10% from hour to hour,
the floor with it, and the ratio stays (DTU scan37 at 1.5%, issue grid:
13.04 ms at a floor of 7.13 ms, 1.83x, 2026-12-18).

`--budget-basis points` counts the budgets on the point bytes instead
(sweep.budget_basis: the paper's budget, fixed bytes apart; every map still
holds the fixed bytes), e.g. with a finer grid:
    --budget-basis points --budgets 0.0005 0.00075 0.001 0.00125 0.0015 0.002 \
        0.0025 0.003 0.0035 0.004 0.005 0.006 0.0075 0.01 0.0125 0.015 0.02 0.03
registered_at_1.5pct then counts the maps at 1.5% of the point bytes.

Usage:
    .venv/bin/python tests/benchmarks/bench_operating_point.py [--workdir DIR]
        [--scenes fountain entry dtu temple] [--cores 2] [--seed-from DIR]
        [--rerun-triggers ...] [--budget-basis map|points] [--budgets B ...]
        [--query-split 0|1|2|all] [--timing-reps 3] [--report-only]
        [--set BLOCK.KEY=VALUE ...]

`--set` runs the sweep with another value of a config key (every stage; the
timing pass localizes with the work dir's `localization` keys as well), to
measure a default against an alternative on the same photos. Give it a fresh
work dir, seeded from a run at the defaults, so that only the stages after SfM
run again. E.g. searching only the features whose word holds full points
(`localization.search_empty_words`, default true):
    --query-split all --seed-from DEFAULTS_RUN --workdir DIR --set localization.search_empty_words=false

`--query-split all` runs the three splits, names[0::3], names[1::3] and
names[2::3], each in WORKDIR/split<K> with its own SfM (`--seed-from DIR`
seeds from DIR/split<K>), so that every image is a query once; the tables
are pooled per method and budget (queries, registrations and poses off
summed, bytes averaged, medians the median of the splits') and the B90 is
taken on the pooled counts. With 10-11 images (fountain, entry) one split
holds 3-4 queries and its B90 is decided by one query. (Before
`sfm.mapping_threads` and the seeded verification, the SfM itself differed
from run to run, which moved a one-split B90 by a grid step; a split now
repeats exactly.) Each split's own B90s are printed beside the pooled ones.

The work dir keeps the SfM results: a second run only redoes what changed.
`--seed-from DIR` copies the SfM results of an earlier run of the same
scenes and split (DIR/results/{scene}/{sfm,scene.h5,queries.h5}) into a
fresh work dir, stamps the copies as made just now (SfM first, then
scene.h5 and queries.h5) and runs with `--rerun-triggers mtime`, so that only
the stages after SfM run (vocabulary, words, maps, localization) even when
the photos were copied again since that run (../shared/data's files get new
times when the data is refreshed). The seed is trusted to come from the
same photos: seed only from a run of these scenes.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))  # its sibling benchmarks, also when loaded by path
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "workflow" / "lib"))
from bench_query_speed import LOCALIZE, kernel_floor, localize, variant_dir  # noqa: E402
from config_defaults import flag_text  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
SCENES = {
    "fountain": "strecha-fountain-P11",
    "entry": "strecha-entry-P10",
    "dtu": "dtu-scan37",
    "temple": "middlebury-templeRing",
}
METHODS = ["hybrid", "kcover", "kcd", "random"]
BUDGETS = [0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1]
BASELINES = ["kcover", "kcd", "random"]
TIMED_BUDGET = 0.015  # the default compression.budget: the hybrid maps the timing pass localizes again
BENCH_BLOCKS = ("scenes", "sweep")  # config blocks the benchmark writes itself (--scenes, --budgets, ...)


def config_override(text: str) -> tuple[str, str, object]:
    """`block.key=value` of --set as (block, key, YAML value); the workflow's schema checks the key."""
    name, sep, value = text.partition("=")
    block, dot, key = name.partition(".")
    if not sep or not dot or not block or not key or "." in key:
        raise argparse.ArgumentTypeError(f"expected BLOCK.KEY=VALUE (e.g. localization.ratio_test=0.8), got {text!r}")
    if block in BENCH_BLOCKS:
        raise argparse.ArgumentTypeError(f"{block} is the benchmark's own block (--scenes, --budgets, ...)")
    return block, key, yaml.safe_load(value)


def workdir_overrides(workdir: Path) -> list[str]:
    """The keys --set gave the work dir's config, as `block.key=value` (a value as the workflow
    passes it to a plugin, workflow/rules/common.smk plugin_flags); [] at the defaults."""
    config_path = workdir / "bench-config.yaml"
    config = (yaml.safe_load(config_path.read_text()) if config_path.is_file() else None) or {}
    return [
        f"{block}.{key}={flag_text(value)}"
        for block, keys in sorted(config.items())
        if block not in BENCH_BLOCKS
        for key, value in sorted((keys or {}).items())
    ]


def localization_flags(workdir: Path) -> list[str]:
    """localize's flags for the `localization` keys of the work dir's config (--set)."""
    return [f"--{o}" for o in workdir_overrides(workdir) if o.startswith("localization.")]


def query_list(key: str, query_split: int) -> str:
    """The query file's text: names[query_split::3] of the scene's sorted image names."""
    names = sorted(p.name for p in (DATA / SCENES[key] / "images").iterdir())
    return "\n".join(names[query_split::3]) + "\n"


def scene_config(key: str, workdir: Path, query_split: int) -> dict:
    folder = DATA / SCENES[key]
    queries = workdir / f"{key}-queries.txt"
    text = query_list(key, query_split)
    if not queries.is_file() or queries.read_text() != text:  # unchanged: SfM stays cached
        queries.write_text(text)
    gt = folder / "gt"
    return {
        "images": str(folder / "images"),
        "queries": str(queries),
        "intrinsics": str(gt / "intrinsics.txt"),
        "reference_poses": str(gt / "poses.txt"),
        "ground_truth": str(gt / "poses.txt"),
    }


def b90(rows: list[dict], method: str, reference: int) -> float | None:
    """Smallest budget at which `method` registers >= 90% of `reference`."""
    for row in sorted((r for r in rows if r["method"] == method), key=lambda r: float(r["budget"])):
        if row["status"] == "ok" and int(row["registered"]) >= 0.9 * reference:
            return float(row["budget"])
    return None


def b90_point_kb(rows: list[dict], method: str, budget: float) -> float:
    """Point bytes (map minus fixed bytes) of `method`'s map at `budget`, in kB."""
    row = next(r for r in rows if r["method"] == method and float(r["budget"]) == budget)
    return 1e3 * (float(row["map_mb"]) - float(row["fixed_mb"]))


OFF_THRESHOLD = "0.5m_5deg"  # one of evaluation.thresholds (schemas/config.schema.yaml)


def poses_off(row: dict) -> int | None:
    """Registered poses of a sweep row outside OFF_THRESHOLD (its recall counts all queries);
    None when the evaluation did not use that threshold."""
    recall = dict(item.split(":") for item in row["recall"].split())
    if OFF_THRESHOLD not in recall:
        return None
    return int(row["registered"]) - round(float(recall[OFF_THRESHOLD]) * int(row["queries"]))


def pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:g}"


def device_bytes(workdir: Path, scene: str, method: str, budget: str) -> int | None:
    path = variant_dir(workdir / "results", scene, method, budget) / "eval.json"
    if not path.is_file():
        return None
    result = json.loads(path.read_text())
    device = result.get("device_bytes")
    if isinstance(device, dict):
        device = device.get("total")
    return int(device) if device is not None else None


def table_rows(table: Path) -> list[dict]:
    """The rows of a sweep table, each with `off` (poses_off; None for a failed row)."""
    rows = list(csv.DictReader(table.open()))
    for row in rows:
        row["off"] = poses_off(row) if row["status"] == "ok" else None
    return rows


def pooled_rows(per_split: list[list[dict]]) -> list[dict]:
    """One scene's table_rows, one list per query split, pooled: per (kind, method, budget) the
    queries, registrations and poses off summed, the map's bytes and points averaged, median errors
    and times the median of the splits' medians; a row failed in any split is failed. One split:
    its rows."""
    if len(per_split) == 1:
        return per_split[0]
    keyed = [{(r["kind"], r["method"], r["budget"]): r for r in rows} for rows in per_split]
    pooled = []
    for key, first in keyed[0].items():
        group = [rows.get(key) for rows in keyed]
        if None in group:
            continue
        row = dict(first)
        failed = [r for r in group if r["status"] != "ok"]
        if failed:
            row["status"], row["reason"] = "failed", failed[0]["reason"]
            pooled.append(row)
            continue
        for name in ("queries", "registered"):
            row[name] = str(sum(int(r[name]) for r in group))
        offs = [r["off"] for r in group]
        row["off"] = None if None in offs else sum(offs)
        for name in ("map_mb", "fixed_mb", "full_points", "compressed_points"):
            row[name] = f"{statistics.mean(float(r[name]) for r in group):g}"
        for name in ("median_position_error", "median_rotation_error_deg", "median_time_ms"):
            values = [float(r[name]) for r in group if r[name] not in ("", "nan")]
            row[name] = str(statistics.median(values)) if values else "nan"
        pooled.append(row)
    return pooled


def active_search_reference(rows: list[dict]) -> dict | None:
    """The uncompressed Active Search reference row of a table."""
    return next((r for r in rows if r["kind"] == "reference" and r["method"].split(" ")[0] == "active_search"), None)


def method_b90s(rows: list[dict], reference: int) -> tuple[dict, float | None]:
    """Each method's B90 over a table's sweep rows, and the best baseline's."""
    sweep = [r for r in rows if r["kind"] == "sweep"]
    b90s = {method: b90(sweep, method, reference) for method in METHODS}
    best = min((b for m, b in b90s.items() if m in BASELINES and b is not None), default=None)
    return b90s, best


def split_b90s(names: list[str], per_split: list[list[dict]]) -> list[str]:
    """'<split> hybrid% / best baseline%' of each query split's rows on their own."""
    out = []
    for name, rows in zip(names, per_split):
        b90s, best = method_b90s(rows, int(active_search_reference(rows)["registered"]))
        out.append(f"{name} {pct(b90s['hybrid'])}% / {pct(best)}%")
    return out


def mean_device_bytes(workdirs: list[Path], scene: str, method: str, budget: str) -> float | None:
    """device_bytes of a variant, averaged over the query splits' work dirs that have it."""
    found = [d for d in (device_bytes(w, scene, method, budget) for w in workdirs) if d is not None]
    return statistics.mean(found) if found else None


class TimingPass(NamedTuple):
    """quiet_query_ms' runs: per query the least time and its features, how many runs wrote poses other
    than the sweep's, and the (results folder, map.h5) of each map timed."""

    times: list[float]
    features: list[int]
    differing: int
    maps: list[tuple[Path, Path]]


def quiet_query_ms(
    workdirs: list[Path], scene: str, budget: str, reps: int, flags: dict[Path, list[str]]
) -> TimingPass:
    """Per query of the hybrid maps at `budget` (every split's), the least localize `ms_total` of
    `reps` runs of the workflow's localize binary with each work dir's `flags` (localization_flags),
    one at a time on one thread ([] without a map or with reps 0), the query's features, how many of
    the maps' runs wrote poses other than the sweep's poses.txt (0: the same localization, only timed
    again), and the maps with their results folders."""
    times, features, differing, maps = [], [], 0, []
    if reps <= 0:
        return TimingPass(times, features, differing, maps)
    with tempfile.TemporaryDirectory(prefix="bench-operating-point-") as tmp:
        for workdir in workdirs:
            results = workdir / "results"
            variant = variant_dir(results, scene, "hybrid", budget)
            if not (variant / "map.h5").is_file():
                continue
            sweep_poses = (variant / "poses.txt").read_bytes()
            runs = []
            for rep in range(reps):
                rows, poses, _ = localize(
                    LOCALIZE, results, scene, "hybrid", budget, None, Path(tmp) / f"run-{rep}", flags[workdir]
                )
                runs.append(rows)
                differing += poses.read_bytes() != sweep_poses
            times += [min(float(run[q]["ms_total"]) for run in runs) for q in range(len(runs[0]))]
            features += [int(row["features"]) for row in runs[0]]
            maps.append((results, variant / "map.h5"))
    return TimingPass(times, features, differing, maps)


def print_floor(timing: TimingPass, median_ms: float) -> None:
    """The timed maps' descriptor products at this CPU's peak multiply rate (bench_query_speed's
    `floor_ms`, on the first timed map and the median query's features) and the median time over it:
    the host's speed moves by ~10% from hour to hour, the time over the floor stays."""
    results, timed = timing.maps[0]
    # A failing tool is reported: it does not end the report of a sweep.
    floor = kernel_floor(LOCALIZE, timed, results, None, round(statistics.median(timing.features)), required=False)
    if "floor_ms" in floor:
        floor_ms = float(floor["floor_ms"])
        print(f"  floor {floor_ms:.2f} ms a query at this CPU's peak; median over floor {median_ms / floor_ms:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/hybridmap-bench-operating-point"))
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument(
        "--rerun-triggers",
        nargs="+",
        default=None,
        help="passed to snakemake (e.g. `mtime params input` to keep SfM results across code edits)",
    )
    parser.add_argument("--seed-from", type=Path, help="work dir of an earlier run whose SfM results to reuse")
    parser.add_argument(
        "--query-split",
        choices=["0", "1", "2", "all"],
        default="2",
        help="queries are names[K::3] of the sorted names (default 2, the issue's split; 0 and 1 check "
        "that the defaults were not fitted to it; a different split needs its own SfM: a fresh work dir); "
        "all: the three splits, each in WORKDIR/split<K> (seeded from SEED_FROM/split<K>), counts pooled",
    )
    parser.add_argument(
        "--budget-basis",
        choices=["map", "points"],
        default="map",
        help="budgets as fractions of the whole uncompressed map (the issue's) or of its point bytes "
        "(sweep.budget_basis; the paper's budget, without the fixed bytes)",
    )
    parser.add_argument(
        "--budgets", type=float, nargs="+", default=BUDGETS, help="fractions (default: the issue's grid, 0.005 ... 0.1)"
    )
    parser.add_argument(
        "--timing-reps",
        type=int,
        default=3,
        help="localize the hybrid maps at 1.5%% again this many times after the sweep, one at a time, and take "
        "each query's least time for median_ms (0: the sweep's times)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        metavar="BLOCK.KEY=VALUE",
        action="append",
        default=[],
        type=config_override,
        help="a config key other than the defaults for every stage (YAML value, e.g. "
        "localization.search_empty_words=false); repeatable; the timing pass localizes with the "
        "work dir's localization keys too",
    )
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="do not run the workflow: report the tables an earlier run left in the work dir(s) (and time its maps)",
    )
    args = parser.parse_args()

    scenes = [s for s in args.scenes if (DATA / SCENES[s] / "images").is_dir()]
    if not scenes:
        sys.exit(f"none of {args.scenes} found in {DATA}")
    workdir = args.workdir.resolve()
    if args.query_split == "all":
        splits = [
            (k, workdir / f"split{k}", args.seed_from / f"split{k}" if args.seed_from else None) for k in range(3)
        ]
    else:
        splits = [(int(args.query_split), workdir, args.seed_from)]
    for split, split_workdir, seed_from in [] if args.report_only else splits:
        run_split(args, scenes, split, split_workdir, seed_from)
    report(args, scenes, [w for _, w, _ in splits])


def run_split(args, scenes: list[str], query_split: int, workdir: Path, seed_from: Path | None) -> None:
    """Runs the sweep of one query split in `workdir` (seeded from `seed_from`'s SfM)."""
    rerun_triggers = args.rerun_triggers
    workdir.mkdir(parents=True, exist_ok=True)
    if seed_from:
        made = time.time() - 2  # SfM's outputs, then 1 s later what is made from them
        for scene in scenes:
            source, target = seed_from / "results" / scene, workdir / "results" / scene
            target.mkdir(parents=True, exist_ok=True)
            queries = seed_from / f"{scene}-queries.txt"
            if queries.is_file():
                if queries.read_text() != query_list(scene, query_split):
                    sys.exit(
                        f"{seed_from} holds the SfM of another query split of {scene} ({queries}); "
                        "seed only from a run with the same --query-split"
                    )
                if not (workdir / queries.name).exists():
                    shutil.copy2(queries, workdir / queries.name)
                    os.utime(workdir / queries.name, (made - 1, made - 1))
            for name, stamp in (("sfm", made), ("scene.h5", made + 1), ("queries.h5", made + 1)):
                if (source / name).exists() and not (target / name).exists():
                    copy = shutil.copytree if (source / name).is_dir() else shutil.copy2
                    copy(source / name, target / name)
                    copied = target / name
                    for path in [copied, *(copied.rglob("*") if copied.is_dir() else [])]:
                        os.utime(path, (stamp, stamp))
        rerun_triggers = rerun_triggers or ["mtime"]
    config = {
        "scenes": {s: scene_config(s, workdir, query_split) for s in scenes},
        "sweep": {
            "methods": METHODS,
            "budgets": args.budgets,
            "budget_basis": args.budget_basis,
            "references": True,
            "ablation_budget": None,
            "picture_budget": None,
        },
    }
    for block, key, value in args.overrides:
        config.setdefault(block, {})[key] = value
    config_path = workdir / "bench-config.yaml"
    config_path.write_text(yaml.safe_dump(config))
    print(
        f"data: {', '.join(SCENES[s] for s in scenes)} from {DATA}; queries = names[{query_split}::3] (every third image); "
        f"default settings (schemas/config.schema.yaml) but for the sweep"
        f"{''.join(f' and {o}' for o in workdir_overrides(workdir))}; methods {', '.join(METHODS)}; "
        f"budgets {', '.join(pct(b) for b in args.budgets)} % of the uncompressed map's "
        f"{'bytes' if args.budget_basis == 'map' else 'point bytes'}; localize on 1 thread"
    )
    command = [
        sys.executable, "-m", "snakemake", *[f"results/sweep/{s}/table.csv" for s in scenes],
        "-s", str(ROOT / "Snakefile"), "-d", str(workdir),
        "--configfile", str(config_path), "--cores", str(args.cores), "--keep-going",
        "--set-threads", "localize=1", "sweep_localize=1", "reference_localize=1", "exhaustive_localize=1",
    ]  # fmt: skip
    if rerun_triggers:
        command += ["--rerun-triggers", *rerun_triggers]
    subprocess.run(command, check=False)


def report(args, scenes: list[str], workdirs: list[Path]) -> None:
    """Per scene the sweep table (pooled over `workdirs`, one per query split), the B90s and the last line."""
    hybrid_b90s, baseline_b90s, device_at_b90, ms_at_15, registered_15, queries_15 = [], [], [], [], 0, 0
    hybrid_off, hybrid_registered = 0, 0
    overrides = sorted({o for w in workdirs for o in workdir_overrides(w)})
    flags = {w: localization_flags(w) for w in workdirs}  # the timing pass's, as the sweep's localize
    print(f"\nsettings: the defaults{''.join(f', but {o}' for o in overrides)} (the work dirs' bench-config.yaml)")
    for scene in scenes:
        tables = [w / "results" / "sweep" / scene / "table.csv" for w in workdirs]
        missing = [t for t in tables if not t.is_file()]
        if missing:
            print(f"\n{scene}: no table {missing[0]} (see its work dir's logs)")
            continue
        per_split = [table_rows(t) for t in tables]
        rows = pooled_rows(per_split)
        references = {r["method"].split(" ")[0]: r for r in rows if r["kind"] == "reference"}
        reference = active_search_reference(rows)
        if not reference or reference["status"] != "ok":
            print(f"\n{scene}: the uncompressed reference failed")
            continue
        ref_registered = int(reference["registered"])
        print(
            f"\n{scene} ({SCENES[scene]}): uncompressed map {float(reference['map_mb']):.3f} MB, "
            f"{reference['queries']} queries; Active Search registers {ref_registered}, "
            f"exhaustive {references.get('exhaustive', {}).get('registered', 'n/a')}"
        )
        print(
            f"  {'method':8s} {'budget%':>7s} {'map kB':>8s} {'dev. kB':>8s} {'full':>5s} {'compr.':>6s} "
            f"{'reg.':>5s} {'off':>4s} {'pos.err m':>9s} {'rot.deg':>8s} {'ms/q':>7s}"
            f"   (off: registered but beyond {OFF_THRESHOLD.replace('_', ' / ')})"
        )
        sweep = [r for r in rows if r["kind"] == "sweep"]
        sweep_ms_at_15 = None
        for row in sorted(sweep, key=lambda r: (METHODS.index(r["method"]), float(r["budget"]))):
            if row["status"] != "ok":
                print(f"  {row['method']:8s} {pct(float(row['budget'])):>7s}   failed: {row['reason']}")
                continue
            device = mean_device_bytes(workdirs, scene, row["method"], f"{float(row['budget']):g}")
            off = row["off"]
            if row["method"] == "hybrid" and off is not None:
                hybrid_off += off
                hybrid_registered += int(row["registered"])
            print(
                f"  {row['method']:8s} {pct(float(row['budget'])):>7s} {1e3 * float(row['map_mb']):8.1f} "
                f"{'-' if device is None else f'{device / 1e3:.1f}':>8s} {float(row['full_points']):>5.0f} "
                f"{float(row['compressed_points']):>6.0f} "
                f"{row['registered']:>5s} {'-' if off is None else off:>4} {float(row['median_position_error'] or 'nan'):9.4f} "
                f"{float(row['median_rotation_error_deg'] or 'nan'):8.3f} {float(row['median_time_ms']):7.2f}"
            )
            if row["method"] == "hybrid" and float(row["budget"]) == TIMED_BUDGET:
                sweep_ms_at_15 = float(row["median_time_ms"])
                registered_15 += int(row["registered"])
                queries_15 += int(row["queries"])
        if sweep_ms_at_15 is not None:
            timing = quiet_query_ms(workdirs, scene, f"{TIMED_BUDGET:g}", args.timing_reps, flags)
            if timing.times:
                ms_at_15.append(statistics.median(timing.times))
                poses = f"DIFFER from the sweep's in {timing.differing} runs" if timing.differing else "as in the sweep"
                how = (
                    f"least of {args.timing_reps} runs after the sweep, one at a time, one thread, "
                    f"{len(timing.times)} queries; during the sweep {sweep_ms_at_15:.2f}; poses {poses}"
                )
            else:
                ms_at_15.append(sweep_ms_at_15)
                how = "during the sweep"
            print(f"  hybrid at 1.5%: median {ms_at_15[-1]:.2f} ms a query ({how})")
            if timing.times:
                print_floor(timing, ms_at_15[-1])
        scene_b90, best = method_b90s(rows, ref_registered)
        print("  B90: " + ", ".join(f"{m} {pct(b)}%" for m, b in scene_b90.items()) + f"; best baseline {pct(best)}%")
        if len(tables) > 1:
            names = [w.name for w in workdirs]
            print("  B90 of each split alone (hybrid / best baseline): " + "; ".join(split_b90s(names, per_split)))
        point_kb = {m: b90_point_kb(sweep, m, b) for m, b in scene_b90.items() if b is not None}
        best_point_kb = min((kb for m, kb in point_kb.items() if m in BASELINES), default=None)
        print(
            f"  fixed bytes {1e3 * float(reference['fixed_mb']):.2f} kB "
            f"({100 * float(reference['fixed_mb']) / float(reference['map_mb']):.2f}% of the uncompressed map); "
            "point bytes at the B90: " + ", ".join(f"{m} {kb:.2f} kB" for m, kb in point_kb.items())
        )
        h = scene_b90["hybrid"]
        if h is not None and best is not None:
            on_grid = [b for b in args.budgets if b <= 0.6 * best + 1e-12]
            print(
                f"  hybrid / best baseline: {h / best:.3f} in budget, "
                f"{point_kb['hybrid'] / best_point_kb:.3f} in point bytes; budgets <= 0.6 x {pct(best)}% on the "
                f"grid: {', '.join(pct(b) + '%' for b in on_grid) if on_grid else 'none'}"
            )
        print(
            f"  targets: hybrid B90 <= 3%: {'yes' if h is not None and h <= 0.03 else 'NO'}; "
            f"<= 0.6 x best baseline ({'-' if best is None else pct(0.6 * best) + '%'}): "
            f"{'yes' if h is not None and (best is None or h <= 0.6 * best + 1e-12) else 'NO'}"
            + (" (no baseline reaches 90%)" if best is None else "")
        )
        hybrid_b90s.append(scene_b90["hybrid"])
        baseline_b90s.append(best)
        if scene_b90["hybrid"] is not None:
            device_at_b90.append(mean_device_bytes(workdirs, scene, "hybrid", f"{scene_b90['hybrid']:g}"))

    def worst(values):
        return None if not values or None in values else max(values)

    known_baselines = [b for b in baseline_b90s if b is not None]
    devices = [d for d in device_at_b90 if d is not None]
    print(
        f"scenes={len(hybrid_b90s)} hybrid_b90_max_pct={pct(worst(hybrid_b90s))} "
        f"best_baseline_b90_min_pct={pct(min(known_baselines) if known_baselines else None)} "
        f"hybrid_device_kb_at_b90={f'{max(devices) / 1e3:.3f}' if devices else '-'} "
        f"median_ms={sorted(ms_at_15)[len(ms_at_15) // 2] if ms_at_15 else '-'} "
        f"registered_at_1.5pct={registered_15}/{queries_15} "
        f"hybrid_poses_off={hybrid_off}/{hybrid_registered}"
    )


if __name__ == "__main__":
    main()
