#!/usr/bin/env python3
"""SfM mappers and matchers side by side on the same database (run_sfm.py).

One COLMAP database is built once (SIFT at --max-image-size, known
intrinsics from gt/intrinsics.txt, matches by --matcher with the schema's
other sfm defaults), then each mapper of sfm.mapper (incremental, global) maps
a copy of it with the same options as the sfm rule (fixed known intrinsics,
sfm.seed) and is Sim3-aligned to gt/poses.txt by run_sfm.align_to_reference.
Printed per mapper: wall time of the mapping alone, registered images,
points, camera-centre error after Sim3 (RMS and max, as a fraction of the
ground-truth cameras' extent), load average before and after. Then, with
--add N, the cost of adding photos: the last N images (by name) are left out
of a full build (extraction + matching + mapping, timed) and then added as
the workflow adds them (run_sfm.main with the previous state), timed too.

Scenes: a folder of ../shared/data (images/ and gt/), or --synthetic, which
renders the embedded default scene of config.yaml (workflow/scripts/
render_synthetic.py) into the work dir first.

Usage:
    .venv/bin/python tests/benchmarks/bench_sfm_mappers.py [--scene strecha-fountain-P11 | --synthetic]
        [--max-image-size 800] [--matcher exhaustive] [--add 3] [--workdir /tmp/bench_sfm_mappers]

The last line is

    scene=<name> images=<n> incremental_s=<s> global_s=<s> incremental_registered=<n> global_registered=<n>
    incremental_centre_err=<fraction of extent> global_centre_err=<fraction> full_build_s=<s> add_s=<s> add_pct=<%>
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for sub in ("workflow/lib", "workflow/scripts"):
    sys.path.insert(0, str(ROOT / sub))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import yaml  # noqa: E402

import run_sfm  # noqa: E402
from config_defaults import block_defaults  # noqa: E402
from scene_sources import list_images  # noqa: E402
from stage_io import setup_logging  # noqa: E402
from text_formats import read_intrinsics, read_poses  # noqa: E402

SHARED_DATA = ROOT.parent / "shared" / "data"


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def render_default_synthetic(workdir: Path) -> Path:
    """Renders config.yaml's synthetic scene; returns its data folder."""
    config = yaml.safe_load((ROOT / "config.yaml").read_text())
    scene = next(iter(config["scenes"]))
    out = workdir / "synthetic-data"
    if not (out / "gt" / "scene.json").is_file():
        flags = [f"--{key.replace('_', '-')}={value}" for key, value in config["scenes"][scene]["synthetic"].items()]
        subprocess.run(
            [sys.executable, str(ROOT / "workflow/scripts/render_synthetic.py"), str(out), *flags],
            check=True,
            env={**os.environ, "PYTHONPATH": str(ROOT / "workflow/lib")},
        )
    return out


def centre_errors(rec, poses) -> np.ndarray:
    return np.array(
        [np.linalg.norm(image.projection_center() - poses[image.name].center()) for image in rec.images.values()]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default="strecha-fountain-P11")
    parser.add_argument("--synthetic", action="store_true", help="the embedded default scene of config.yaml")
    parser.add_argument("--max-image-size", type=int, default=800)
    parser.add_argument("--matcher", default="exhaustive")
    parser.add_argument("--add", type=int, default=3, help="photos to add after a full build (0: skip)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/bench_sfm_mappers"))
    args = parser.parse_args()
    setup_logging()

    args.workdir.mkdir(parents=True, exist_ok=True)
    data = render_default_synthetic(args.workdir) if args.synthetic else SHARED_DATA / args.scene
    name = "synthetic-default" if args.synthetic else args.scene
    images, intrinsics_path, poses_path = data / "images", data / "gt" / "intrinsics.txt", data / "gt" / "poses.txt"
    names = list_images(images)
    poses = read_poses(poses_path)
    extent = max(np.linalg.norm(poses[a].center() - poses[b].center()) for a in names for b in names)
    block = {**block_defaults("sfm"), "max_image_size": args.max_image_size, "matcher": args.matcher}
    options = run_sfm.SfmOptions(**block)
    print(f"scene {name}: {len(names)} images from {images}; sfm settings {block}; threads {args.threads}")

    work = args.workdir / name
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    database = work / "database.db"
    start = time.time()
    run_sfm.extract_features(database, images, names, options, args.threads, per_image_cameras=True)
    known = read_intrinsics(intrinsics_path)
    run_sfm.apply_known_intrinsics(name, database, known, intrinsics_path)
    features_s = time.time() - start
    start = time.time()
    matcher = options.resolved_matcher(len(names))
    if matcher == "retrieval":
        run_sfm.match_by_retrieval(name, database, options, args.threads, None, None)
    else:
        run_sfm.match_features(database, matcher, options, args.threads)
    matching_s = time.time() - start
    import pycolmap

    with pycolmap.Database.open(database) as db:
        pairs, verified = db.num_matched_image_pairs(), db.num_verified_image_pairs()
    print(f"features {features_s:.1f} s, matching ({matcher}) {matching_s:.1f} s: {pairs} pairs, {verified} verified")

    results = {}
    print("mapper       wall_s  registered  points  centre_err_rms/extent  centre_err_max/extent  load")
    for mapper in ("incremental", "global"):
        copy = work / f"{mapper}.db"
        shutil.copyfile(database, copy)
        out = work / mapper
        out.mkdir()
        mapper_options = run_sfm.SfmOptions(**{**block, "mapper": mapper})
        before = load()
        start = time.time()
        rec, _ = run_sfm.map_largest_model(name, copy, images, out, mapper_options, args.threads, True, len(names))
        wall = time.time() - start
        run_sfm.align_to_reference(name, rec, poses, poses_path)
        errors = centre_errors(rec, poses)
        rms, worst = float(np.sqrt(np.mean(errors**2))) / extent, float(errors.max()) / extent
        results[mapper] = (wall, rec.num_reg_images(), rms)
        print(
            f"{mapper:<12} {wall:6.1f}  {rec.num_reg_images():4d}/{len(names):<5d}  {rec.num_points3D():6d}  "
            f"{rms:21.2e}  {worst:21.2e}  {before} -> {load()}"
        )

    full_s = add_s = float("nan")
    if args.add:
        photos = work / "photos"
        photos.mkdir()
        for n in names[: -args.add]:
            os.symlink(images / n, photos / n)
        out = work / "grow"
        start = time.time()
        run_sfm.main(
            name, photos, out / "model", out / "database.db", options, None, intrinsics_path, poses_path, args.threads
        )
        full_s = time.time() - start
        for n in names[-args.add :]:
            os.symlink(images / n, photos / n)
        start = time.time()
        run_sfm.main(
            name, photos, out / "model", out / "database.db", options, None, intrinsics_path, poses_path, args.threads
        )
        add_s = time.time() - start
        print(
            f"adding {args.add} photos to {len(names) - args.add}: full build {full_s:.1f} s, adding {add_s:.1f} s "
            f"({100 * add_s / full_s:.0f}% of the full build); load {load()}"
        )
    print(
        f"scene={name} images={len(names)} incremental_s={results['incremental'][0]:.1f} "
        f"global_s={results['global'][0]:.1f} incremental_registered={results['incremental'][1]} "
        f"global_registered={results['global'][1]} incremental_centre_err={results['incremental'][2]:.2e} "
        f"global_centre_err={results['global'][2]:.2e} full_build_s={full_s:.1f} add_s={add_s:.1f} "
        f"add_pct={100 * add_s / full_s:.0f}"
    )


if __name__ == "__main__":
    main()
