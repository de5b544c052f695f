#!/usr/bin/env python3
"""SfM at scale: the street preset at 100, 250, 500 and 1,000 photos.

The synthetic street (workflow/scripts/render_synthetic.py, preset `street`:
a winding street wall of facades with their own textures, mapping cameras
walking along it, held-out queries, exact ground truth) is rendered once per
size by the workflow's `render_synthetic` rule. Then the workflow's `sfm`
rule runs on those same photos once per variant (sfm.matcher x sfm.mapper),
each in its own work dir, through Snakemake with a generated config, like
bench_operating_point.py. The photos are given to SfM as an ordinary scene
(images, queries folder, the known intrinsics, reference_poses = the ground
truth), so that every variant maps the same files.

Settings (printed): photos --width x --height (default 1024 x 768),
--supersampling 1 (4x faster rendering than the default 2), SIFT features at
the schema's defaults (sfm.max_num_features 8192, and
sfm.large_set_max_num_features 4096 above sfm.exhaustive_max_images = 100
photos: every size here) unless --max-num-features N sets both to N; the rest
are the schema's defaults except sfm.max_alignment_error /
max_alignment_rotation_error, relaxed so that a poor model is measured here
instead of failing the stage. Matching cost grows with features^2: a pair cost
~0.03 s of CPU at 2048 features, ~0.09 s at 4096 and ~0.13-0.25 s at 8192.

Variants: `retrieval` (sfm.matcher: retrieval) at every size and `exhaustive`
up to --exhaustive-max images (default 250) on the same photos; --mappers adds
sfm.mapper values (incremental, global). An option that the checkout's schema
does not have is reported as unavailable and its variant skipped; without the
retrieval matcher the scalable variant is `sequential` (sfm.sequential_overlap).

Printed per size and variant: wall time per stage from the SfM log's
timestamps (features: extraction; pairs: retrieval ranking, when the log has
a `retrieval: N pairs` line; matching: matching and geometric verification;
mapping: mapping up to the largest model; rest: alignment and writing), the
stage's wall time and peak memory (Snakemake benchmark file: s, max_rss),
pairs matched and verified (the database), registered fraction of the mapping
photos, and the camera-centre error after a Sim3 fit (centres only,
run_sfm.sim3_from_poses) of the registered photos to the ground truth, as a
percentage of the scene extent (gt/scene.json `extent`, the diagonal of the
planes' bounding box), max and median, and in metres. Render time per photo
comes from the render log. PNG plots (time per stage vs photos) are written
next to the work dir's results when matplotlib is installed.

--to-map runs the workflow on to `map.h5` (export_scene, average_descriptors,
train_vocabulary, assign_words, compress at the schema's defaults: hybrid at
1.5%) and prints every stage's wall time and peak memory from its benchmark
file, and their sum: photos to map.h5 (rendering excluded).

--add A measures adding photos (run_sfm's incremental update): each size n
is rendered with n + A mapping photos, the first build maps n of them (A
held out, spread evenly along the street), then the A photos are added to
the images folder and the same targets are rebuilt. Printed: the rebuild's
wall time per stage, its share of the first build, and registered photos and
centre error after the addition. The images folders are folders of links
in the variant's work dir.

The last line is machine-readable, for the largest size of the scalable
variant (retrieval, or sequential without it):

    images= wall_s= pairs= registered_pct= centre_err_pct_extent= retrieval_vs_exhaustive_registered= peak_mb=

wall_s is the sfm stage's wall time, pairs the matched pairs, centre_err the
max over registered photos, retrieval_vs_exhaustive_registered the ratio of
registered photos at the largest size both variants ran ("na" when none),
peak_mb the sfm stage's max_rss. With --to-map, `to_map_s=` (sum of the
stages' wall times) is appended; with --add, `add_s=` and `add_pct_of_build=`
(the rebuild's sum over the first build's, both to the same target).

Usage:
    .venv/bin/python tests/benchmarks/bench_sfm_scale.py [--sizes 100 250 500 1000]
        [--workdir DIR] [--cores 2] [--exhaustive-max 250] [--mappers incremental global]
        [--to-map] [--add 20]

A second run reuses what the work dir holds (Snakemake only redoes what changed).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT / "workflow" / "lib"), str(ROOT / "workflow" / "scripts")]

from run_sfm import sim3_from_poses  # noqa: E402
from text_formats import read_poses  # noqa: E402

# Marker lines of the SfM log (workflow/scripts/run_sfm.py), in order.
MARKERS = {
    "extract": re.compile(r"extracting SIFT features"),
    "match": re.compile(r"matching features \("),
    "pairs": re.compile(r"retrieval: (\d+) pairs"),
    "matched": re.compile(r"matched (\d+) new image pairs"),
    "mapped": re.compile(r"largest of \d+ model"),
    "done": re.compile(r"SfM done in"),
}
LOG_LINE = re.compile(r"^(\d\d):(\d\d):(\d\d) \w+ (.*)$")
STAGES = ("features", "pairs", "matching", "mapping", "rest")


@dataclass
class Result:
    size: int
    variant: str
    ok: bool = False
    reason: str = ""
    stages: dict = field(default_factory=dict)
    wall_s: float = float("nan")
    cpu_s: float = float("nan")
    peak_mb: float = float("nan")
    pairs: int = 0
    verified: int = 0
    registered: int = 0
    centre_max_pct: float = float("nan")
    centre_median_pct: float = float("nan")
    centre_rms_m: float = float("nan")
    # --to-map / --add: rule -> (wall s, peak MB) from the benchmark files
    rules: dict = field(default_factory=dict)


def sfm_schema(checkout: Path) -> dict:
    return yaml.safe_load((checkout / "schemas" / "config.schema.yaml").read_text())["properties"]["sfm"]["properties"]


def variants(checkout: Path, matchers: list[str], mappers: list[str]) -> list[tuple[str, str]]:
    """(matcher, mapper) pairs the checkout supports; reports the others."""
    schema = sfm_schema(checkout)
    known_matchers = schema["matcher"]["enum"]
    known_mappers = schema["mapper"]["enum"] if "mapper" in schema else ["incremental"]
    chosen_matchers = []
    for matcher in matchers:
        if matcher in known_matchers:
            chosen_matchers.append(matcher)
        else:
            print(f"sfm.matcher {matcher}: unavailable on this checkout (schema: {', '.join(known_matchers)}); skipped")
            if matcher == "retrieval" and "sequential" not in matchers:
                print("  scalable variant instead: sfm.matcher sequential")
                chosen_matchers.insert(0, "sequential")
    chosen_mappers = []
    for mapper in mappers:
        if mapper in known_mappers:
            chosen_mappers.append(mapper)
        else:
            print(f"sfm.mapper {mapper}: unavailable on this checkout (schema: {', '.join(known_mappers)}); skipped")
    return [(matcher, mapper) for matcher in chosen_matchers for mapper in chosen_mappers]


def snakemake(checkout: Path, workdir: Path, config: dict, targets: list[str], cores: int, triggers=None) -> None:
    workdir.mkdir(parents=True, exist_ok=True)
    config_path = workdir / "bench-config.yaml"
    config_path.write_text(yaml.safe_dump(config, sort_keys=False))
    command = [
        sys.executable, "-m", "snakemake", *targets, "-s", str(checkout / "Snakefile"), "-d", str(workdir),
        "--configfile", str(config_path), "--cores", str(cores), "--keep-going", "--quiet", "rules",
    ]  # fmt: skip
    if triggers:
        command += ["--rerun-triggers", *triggers]
    subprocess.run(command, check=False)


def log_times(path: Path) -> dict[str, tuple[float, re.Match]]:
    """Seconds since midnight (monotonic across midnight) of the first line of each marker."""
    found, offset, last = {}, 0.0, None
    for line in path.read_text(errors="replace").splitlines():
        parsed = LOG_LINE.match(line)
        if not parsed:
            continue
        seconds = int(parsed[1]) * 3600 + int(parsed[2]) * 60 + int(parsed[3]) + offset
        if last is not None and seconds < last:
            offset += 86400
            seconds += 86400
        last = seconds
        for name, pattern in MARKERS.items():
            match = pattern.search(parsed[4])
            if match and name not in found:
                found[name] = (seconds, match)
    return found


def stage_times(found: dict) -> dict[str, float | None]:
    t = {name: value[0] for name, value in found.items()}
    if not {"extract", "match", "matched", "mapped", "done"} <= set(t):
        return {}
    after_pairs = t.get("pairs", t["match"])
    return {
        "features": t["match"] - t["extract"],
        "pairs": t["pairs"] - t["match"] if "pairs" in t else None,
        "matching": t["matched"] - after_pairs,
        "mapping": t["mapped"] - t["matched"],
        "rest": t["done"] - t["mapped"],
    }


def benchmark_row(path: Path) -> dict:
    with path.open() as handle:
        return next(csv.DictReader(handle, delimiter="\t"))


def evaluate(result: Result, workdir: Path, scene: str, data: Path) -> None:
    import pycolmap

    model, database = workdir / "results" / scene / "sfm" / "model", workdir / "results" / scene / "sfm" / "database.db"
    log = workdir / "logs" / "sfm" / f"{scene}.log"
    if not (model / "images.bin").is_file():
        tail = log.read_text(errors="replace").strip().splitlines()[-1:] if log.is_file() else ["no log"]
        result.reason = f"no model ({tail[0][:160]})"
        return
    result.stages = stage_times(log_times(log))
    row = benchmark_row(workdir / "benchmarks" / "sfm" / f"{scene}.tsv")
    result.wall_s, result.cpu_s, result.peak_mb = float(row["s"]), float(row["cpu_time"]), float(row["max_rss"])
    with pycolmap.Database.open(database) as db:
        result.pairs, result.verified = db.num_matched_image_pairs(), db.num_verified_image_pairs()
    rec = pycolmap.Reconstruction(model)
    truth = read_poses(data / "gt" / "poses.txt")
    registered = sorted(image.name for image in rec.images.values() if image.has_pose)
    result.registered = len(registered)
    by_name = {image.name: image for image in rec.images.values()}
    src = np.array([by_name[name].projection_center() for name in registered])
    tgt = np.array([truth[name].center() for name in registered])
    scale, rotation, translation = sim3_from_poses(src, tgt)
    errors = np.linalg.norm(scale * src @ rotation.T + translation - tgt, axis=1)
    extent = json.loads((data / "gt" / "scene.json").read_text())["extent"]
    result.centre_max_pct = 100.0 * float(errors.max()) / extent
    result.centre_median_pct = 100.0 * float(np.median(errors)) / extent
    result.centre_rms_m = float(np.sqrt(np.mean(errors**2)))
    result.ok = True


# Rules from photos to map.h5, in order (workflow/rules/*.smk benchmark paths).
MAP_RULES = ("sfm", "export_scene", "average_descriptors", "train_vocabulary", "assign_words", "compress")


def rule_rows(workdir: Path, scene: str) -> dict[str, tuple[float, float]]:
    """(wall s, peak MB) of each rule in MAP_RULES that has run for `scene`
    (train_vocabulary: the scene's own or the config's shared vocabulary)."""
    rows = {}
    for rule in MAP_RULES:
        for name in (scene, "_shared"):
            path = workdir / "benchmarks" / rule / f"{name}.tsv"
            if path.is_file():
                row = benchmark_row(path)
                rows[rule] = (float(row["s"]), float(row["max_rss"]))
                break
    return rows


def print_rules(title: str, rows: dict, reference: dict | None = None) -> None:
    print(title)
    for rule, (wall, peak) in rows.items():
        share = (
            f"  ({100.0 * wall / reference[rule][0]:5.1f}% of the first build)"
            if reference and rule in reference
            else ""
        )
        print(f"  {rule:20s} {wall:8.1f} s  peak {peak:6.0f} MB{share}")
    print(f"  {'sum':20s} {sum(wall for wall, _ in rows.values()):8.1f} s")


def held_out(total: int, count: int) -> set[int]:
    """`count` photo indices spread evenly over `total` (none at the ends)."""
    return {int((i + 0.5) * total / count) for i in range(count)}


def link_images(source: Path, folder: Path, names: list[str]) -> None:
    """`folder` holds links to exactly `names` of `source` (added or removed as needed)."""
    folder.mkdir(parents=True, exist_ok=True)
    wanted = set(names)
    for link in folder.iterdir():
        if link.name not in wanted:
            link.unlink()
    for name in names:
        link = folder / name
        if not link.is_symlink():
            link.symlink_to(source / name)


def render_summary(workdir: Path, scene: str) -> str:
    log = workdir / "logs" / "render_synthetic" / f"{scene}.log"
    text = log.read_text(errors="replace") if log.is_file() else ""
    match = re.search(
        r"rendered (\d+) images of (\d+x\d+) in ([\d.]+) s(?: with (\d+) process\(es\))? \(([\d.]+) s per image", text
    )
    tsv = workdir / "benchmarks" / "render_synthetic" / f"{scene}.tsv"
    if not match or not tsv.is_file():
        return "render: no log"
    row = benchmark_row(tsv)
    return (
        f"render: {match[1]} photos of {match[2]} in {float(row['s']):.1f} s wall with {match[4] or 1} process(es) "
        f"({match[5]} s per photo and process, textures included), cpu {float(row['cpu_time']):.1f} s "
        f"({float(row['cpu_time']) / int(match[1]):.2f} s per photo), peak {float(row['max_rss']):.0f} MB"
    )


def fmt(value, spec=".1f") -> str:
    return "-" if value is None or (isinstance(value, float) and np.isnan(value)) else format(value, spec)


def plot(results: list[Result], path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for variant in sorted({r.variant for r in results}):
        rows = sorted((r for r in results if r.variant == variant and r.ok), key=lambda r: r.size)
        if not rows:
            continue
        sizes = [r.size for r in rows]
        axes[0].plot(sizes, [r.wall_s / 60 for r in rows], "o-", label=variant)
        for stage, style in zip(("features", "pairs", "matching", "mapping"), ("s--", "x-", "^:", "d-.")):
            if all(r.stages.get(stage) is None for r in rows):
                continue  # no such stage in the log (pairs: retrieval only)
            axes[1].plot(sizes, [(r.stages.get(stage) or 0) / 60 for r in rows], style, label=f"{variant} {stage}")
    axes[0].set(xlabel="mapping photos", ylabel="sfm stage wall time (min)", title="SfM wall time")
    axes[1].set(xlabel="mapping photos", ylabel="wall time (min)", title="per stage (SfM log)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"plot: {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", nargs="+", type=int, default=[100, 250, 500, 1000])
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/hybridmap-bench-sfm-scale"))
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--num-queries", type=int, default=10)
    parser.add_argument("--width", type=int, default=1024)
    parser.add_argument("--height", type=int, default=768)
    parser.add_argument("--supersampling", type=int, default=1)
    parser.add_argument(
        "--max-num-features", type=int, default=None, help="SIFT features per photo (default: the schema's)"
    )
    parser.add_argument("--exhaustive-max", type=int, default=250, help="largest size also matched exhaustively")
    parser.add_argument("--matchers", nargs="+", default=["retrieval", "exhaustive"])
    parser.add_argument("--mappers", nargs="+", default=["incremental"])
    parser.add_argument("--retrieval-neighbours", type=int, help="sfm.retrieval_neighbours (default: the schema's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--to-map", action="store_true", help="run on to map.h5 and time every stage")
    parser.add_argument("--add", type=int, default=0, help="photos added after the first build (0: none)")
    parser.add_argument(
        "--rerun-triggers", nargs="+", help="passed to snakemake (e.g. `mtime` to keep results across code edits)"
    )
    parser.add_argument(
        "--workflow", type=Path, default=ROOT, help="checkout whose Snakefile runs the sfm stage (default: this one)"
    )
    args = parser.parse_args()
    workdir = args.workdir.resolve()
    started = time.time()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; {args.cores} cores")

    sizes = sorted(set(args.sizes))
    synthetic = {
        "preset": "street",
        "num_queries": args.num_queries,
        "width": args.width,
        "height": args.height,
        "supersampling": args.supersampling,
        "seed": args.seed,
    }
    rendered = {n: f"street{n}" + (f"add{args.add}" if args.add else "") for n in sizes}
    scenes = {rendered[n]: {"synthetic": {**synthetic, "num_mapping": n + args.add}} for n in sizes}
    render_dir = workdir / "render"
    print(
        f"scene: street preset, {synthetic}; sizes {sizes} (+{args.add} to add); data in {render_dir}/results/<scene>/data"
    )
    snakemake(
        ROOT,
        render_dir,
        {"scenes": scenes},
        [f"results/{scene}/data/gt/scene.json" for scene in scenes],
        args.cores,
        args.rerun_triggers,
    )
    for scene in scenes:
        print(f"  {scene}: {render_summary(render_dir, scene)}")

    checkout = args.workflow.resolve()
    if checkout != ROOT:
        print(f"sfm stage from the checkout {checkout} (rendering from {ROOT})")
    chosen = variants(checkout, args.matchers, args.mappers)
    schema = sfm_schema(checkout)
    sfm = {
        "seed": args.seed,
        "max_alignment_error": 1000.0,
        "max_alignment_rotation_error": 180.0,
    }
    if args.max_num_features is not None:
        sfm["max_num_features"] = args.max_num_features
        if "large_set_max_num_features" in schema:
            sfm["large_set_max_num_features"] = args.max_num_features
    if args.retrieval_neighbours is not None:
        if "retrieval_neighbours" in schema:
            sfm["retrieval_neighbours"] = args.retrieval_neighbours
        else:
            print("sfm.retrieval_neighbours: unavailable on this checkout; ignored")
    print(f"sfm settings (others: schema defaults): {sfm}")
    results = []
    for matcher, mapper in chosen:
        variant = matcher if mapper == "incremental" else f"{matcher}+{mapper}"
        run_sizes = [n for n in sizes if matcher != "exhaustive" or n <= args.exhaustive_max]
        if not run_sizes:
            continue
        config = {"sfm": {**sfm, "matcher": matcher, **({"mapper": mapper} if "mapper" in schema else {})}}
        config["scenes"] = {}
        variant_dir = workdir / f"sfm-{variant}"
        additions = {}
        for n in run_sizes:
            data = render_dir / "results" / rendered[n] / "data"
            images = data / "images"
            if args.add:
                names = sorted(path.name for path in images.iterdir())
                drop = held_out(len(names), args.add)
                additions[n] = (images, variant_dir / "images" / f"street{n}", names)
                link_images(images, additions[n][1], [name for i, name in enumerate(names) if i not in drop])
                images = additions[n][1]
            config["scenes"][f"street{n}"] = {
                "images": str(images),
                "queries": str(data / "queries"),
                "intrinsics": str(data / "gt" / "intrinsics.txt"),
                "reference_poses": str(data / "gt" / "poses.txt"),
            }
        targets = [f"results/street{n}/{'map.h5' if args.to_map else 'sfm/model'}" for n in run_sizes]
        print(f"\nvariant {variant}: sizes {run_sizes} in {variant_dir}", flush=True)
        snakemake(checkout, variant_dir, config, targets, args.cores, args.rerun_triggers)
        for n in run_sizes:
            data = render_dir / "results" / rendered[n] / "data"
            result = Result(n, variant)
            evaluate(result, variant_dir, f"street{n}", data)
            result.rules = rule_rows(variant_dir, f"street{n}") if args.to_map or args.add else {}
            results.append(result)
            if args.to_map or args.add:
                print_rules(f"  {variant} {n} photos, first build to {targets[0].split('/', 2)[2]}:", result.rules)
        if not args.add:
            continue
        for n, (source, folder, names) in additions.items():
            link_images(source, folder, names)
        print(f"variant {variant}: adding {args.add} photos to each size", flush=True)
        snakemake(checkout, variant_dir, config, targets, args.cores, args.rerun_triggers)
        for n in run_sizes:
            data = render_dir / "results" / rendered[n] / "data"
            added = Result(n + args.add, f"{variant}+add{args.add}")
            evaluate(added, variant_dir, f"street{n}", data)
            added.rules = rule_rows(variant_dir, f"street{n}")
            first = next(r for r in results if r.size == n and r.variant == variant)
            print_rules(f"  {variant} {n} + {args.add} photos, rebuild:", added.rules, first.rules)
            results.append(added)

    print(
        f"\n{'images':>6s} {'variant':22s} {'wall s':>7s} {'cpu s':>7s} {'feat.':>6s} {'pairs':>6s} {'match':>6s} {'map':>6s} "
        f"{'rest':>5s} {'#pairs':>7s} {'verif.':>7s} {'reg.':>9s} {'err max%':>8s} {'err med%':>8s} "
        f"{'rms m':>6s} {'peak MB':>8s}"
    )
    for r in sorted(results, key=lambda r: (r.size, r.variant)):
        if not r.ok:
            print(f"{r.size:6d} {r.variant:22s} failed: {r.reason}")
            continue
        s = r.stages
        print(
            f"{r.size:6d} {r.variant:22s} {r.wall_s:7.1f} {r.cpu_s:7.1f} {fmt(s.get('features'), '.0f'):>6s} "
            f"{fmt(s.get('pairs'), '.0f'):>6s} {fmt(s.get('matching'), '.0f'):>6s} {fmt(s.get('mapping'), '.0f'):>6s} "
            f"{fmt(s.get('rest'), '.0f'):>5s} {r.pairs:7d} {r.verified:7d} "
            f"{r.registered:4d}/{r.size:<4d} {r.centre_max_pct:8.4f} {r.centre_median_pct:8.4f} "
            f"{r.centre_rms_m:6.3f} {r.peak_mb:8.0f}"
        )
    plot(results, workdir / "sfm_scale_time.png")

    scalable = chosen[0][0] if chosen else None
    primary = sorted((r for r in results if r.variant == scalable and r.ok), key=lambda r: r.size)
    additions = {r.size - args.add: r for r in results if r.variant == f"{scalable}+add{args.add}" and r.ok}
    ratio = "na"
    for n in reversed(sizes):
        by_variant = {r.variant: r for r in results if r.size == n and r.ok}
        if "retrieval" in by_variant and "exhaustive" in by_variant and by_variant["exhaustive"].registered:
            ratio = f"{by_variant['retrieval'].registered / by_variant['exhaustive'].registered:.3f}"
            print(
                f"at {n} images: retrieval registers {by_variant['retrieval'].registered}, exhaustive "
                f"{by_variant['exhaustive'].registered}, with {by_variant['exhaustive'].pairs / max(by_variant['retrieval'].pairs, 1):.1f}x "
                "fewer pairs"
            )
            break
    print(
        f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
        f"benchmark wall time {time.time() - started:.0f} s"
    )
    if not primary:
        print(f"images=0 wall_s=na pairs=na registered_pct=na centre_err_pct_extent=na "
              f"retrieval_vs_exhaustive_registered={ratio} peak_mb=na")  # fmt: skip
        return
    last = primary[-1]
    extra = ""
    if args.to_map or args.add:
        build_s = sum(wall for wall, _ in last.rules.values())
        extra += f" to_map_s={build_s:.1f}" if args.to_map else ""
        if last.size in additions:
            add_s = sum(wall for wall, _ in additions[last.size].rules.values())
            extra += f" add_s={add_s:.1f} add_pct_of_build={100.0 * add_s / build_s:.2f}"
    print(
        f"images={last.size} wall_s={last.wall_s:.1f} pairs={last.pairs} "
        f"registered_pct={100.0 * last.registered / last.size:.1f} centre_err_pct_extent={last.centre_max_pct:.4f} "
        f"retrieval_vs_exhaustive_registered={ratio} peak_mb={last.peak_mb:.0f}{extra}"
    )


if __name__ == "__main__":
    main()
