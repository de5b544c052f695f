"""The "what a user would pick instead" baseline, as hloc does it: exhaustive
nearest-neighbour matching of every query descriptor against every full
point's mean descriptor of a map, Lowe's ratio test, then COLMAP's LO-RANSAC
absolute pose with non-linear refinement
(`pycolmap.estimate_and_refine_absolute_pose`).

Writes the same `poses.txt` and `localization.csv` as the native localizer.
A query that fails (no features, unusable camera) is a row in the CSV with
`registered = 0` and an `error`; it never stops the other queries.
"""

import argparse
import csv
import io
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from h5layout import MAP_FORMAT_VERSIONS, LayoutError, open_checked, read_map_positions, read_strings
from stage_io import StageError, get_logger, run_stage, setup_logging
from text_formats import Pose, atomic_write_text, format_poses, rotation_to_quaternion

# The native localizer's columns (schemas/text_formats.md), so evaluation reads both.
CSV_COLUMNS = [
    "name",
    "registered",
    "features",
    "unique_matches",
    "multi_matches",
    "inliers",
    "ransac_iterations",
    "ms_words",
    "ms_matching",
    "ms_ransac",
    "ms_refinement",
    "ms_total",
    "cpu_ms_total",
    "focal_px",
    "error",
    "rejection",
]


@dataclass(frozen=True)
class ExhaustiveOptions:
    ratio: float = 0.8  # hloc's NN-ratio for SIFT
    max_error_px: float = 12.0  # COLMAP's default RANSAC threshold
    min_inliers: int = 12
    seed: int = 0


def load_map_points(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        # The formats differ in the image table and positions (schemas/map_h5.md).
        with open_checked(path, MAP_FORMAT_VERSIONS, ["full/xyz", "full/descriptor"]) as f:
            xyz = read_map_positions(f, "full/xyz")
            descriptors = f["full/descriptor"][()]
    except LayoutError as err:
        raise StageError(str(err)) from err
    if descriptors.ndim != 2 or descriptors.shape[1] != 128:
        raise StageError(f"{path}: full/descriptor has shape {descriptors.shape}, expected [n, 128]")
    if len(xyz) == 0:
        raise StageError(f"{path}: the map has no full points")
    return xyz, descriptors


def ratio_test_matches(
    query: np.ndarray, points: np.ndarray, points_sq: np.ndarray, ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Indices (query rows, point rows) of nearest neighbours passing the ratio test."""
    q = query.astype(np.float32)
    # Squared L2 via the dot-product expansion; the query norm does not change the ranking.
    dist = points_sq[None, :] - 2.0 * q @ points.T
    nearest2 = np.argpartition(dist, 1, axis=1)[:, :2]
    d2 = np.take_along_axis(dist, nearest2, axis=1) + np.sum(q * q, axis=1, keepdims=True)
    order = np.argsort(d2, axis=1)
    best = np.take_along_axis(nearest2, order, axis=1)
    d2 = np.maximum(np.take_along_axis(d2, order, axis=1), 0.0)
    keep = np.sqrt(d2[:, 0]) < ratio * np.sqrt(d2[:, 1])
    return np.nonzero(keep)[0], best[keep, 0]


def query_camera(f: h5py.File, row: int, sources: list[str]):
    import pycolmap

    model = f["queries/camera_model"][row].decode()
    count = int(f["queries/camera_num_params"][row])
    params = f["queries/camera_params"][row, :count]
    if sources[row] == "unreadable" or not np.all(np.isfinite(params)):
        raise ValueError("query camera unusable (image unreadable or parameters not finite)")
    return pycolmap.Camera(
        model=model, width=int(f["queries/width"][row]), height=int(f["queries/height"][row]), params=params.tolist()
    )


def localize_query(
    f: h5py.File,
    row: int,
    name: str,
    sources: list[str],
    offsets: np.ndarray,
    map_points: tuple[np.ndarray, np.ndarray, np.ndarray],
    options: ExhaustiveOptions,
) -> tuple[dict, Pose | None]:
    """Query `row` of the open queries.h5: its CSV row, and its pose when it
    registers. A query that fails is an `error` in its row, not an exception."""
    import pycolmap

    xyz, points, points_sq = map_points
    start, cpu_start = time.perf_counter(), time.thread_time()
    record = dict.fromkeys(CSV_COLUMNS, 0)
    record.update(name=name, error="", rejection="")
    pose = None
    try:
        camera = query_camera(f, row, sources)
        keypoints = f["features/keypoint"][offsets[row] : offsets[row + 1]].astype(np.float64)
        query_desc = f["features/descriptor"][offsets[row] : offsets[row + 1]]
        record["features"] = len(keypoints)
        if len(keypoints) < 2:
            raise ValueError(f"query has {len(keypoints)} features")
        t0 = time.perf_counter()
        q_idx, p_idx = ratio_test_matches(query_desc, points, points_sq, options.ratio)
        t1 = time.perf_counter()
        record["ms_matching"] = 1e3 * (t1 - t0)
        record["unique_matches"] = len(q_idx)
        estimation = pycolmap.AbsolutePoseEstimationOptions()
        estimation.ransac.max_error = options.max_error_px
        estimation.ransac.random_seed = options.seed
        estimation.estimate_focal_length = sources[row] == "guessed"
        result = None
        if len(q_idx) >= 4:
            result = pycolmap.estimate_and_refine_absolute_pose(
                keypoints[q_idx], xyz[p_idx], camera, estimation_options=estimation
            )
        record["ms_ransac"] = 1e3 * (time.perf_counter() - t1)
        if result is not None:
            record["inliers"] = int(result["num_inliers"])
            record["focal_px"] = camera.mean_focal_length()
            if record["inliers"] >= options.min_inliers:
                cam_from_world = result["cam_from_world"]
                record["registered"] = 1
                pose = Pose(
                    rotation_to_quaternion(cam_from_world.rotation.matrix()),
                    np.asarray(cam_from_world.translation),
                )
            else:
                record["rejection"] = f"inliers: {record['inliers']} < {options.min_inliers}"
        else:
            record["rejection"] = "ransac: no pose"
    except ValueError as err:
        record["error"] = str(err)
        get_logger().warning("query %s: %s", name, err)
    record["ms_total"] = 1e3 * (time.perf_counter() - start)
    record["cpu_ms_total"] = 1e3 * (time.thread_time() - cpu_start)
    return record, pose


def write_csv(path: Path, rows: list[dict]) -> None:
    """localization.csv: one row per query, times with three decimals."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS)
    writer.writeheader()
    for record in rows:
        writer.writerow({k: (f"{v:.3f}" if isinstance(v, float) else v) for k, v in record.items()})
    atomic_write_text(path, buffer.getvalue())


def localize_exhaustive(
    map_path: Path, queries_path: Path, poses_out: Path, csv_out: Path, options: ExhaustiveOptions
) -> dict[str, int]:
    logger = get_logger()
    xyz, descriptors = load_map_points(map_path)
    points = descriptors.astype(np.float32)
    map_points = (xyz, points, np.sum(points * points, axis=1))
    try:
        queries = open_checked(
            queries_path, 1, ["queries/name", "features/offsets", "features/keypoint", "features/descriptor"]
        )
    except LayoutError as err:
        raise StageError(str(err)) from err
    poses: dict[str, Pose] = {}
    rows = []
    with queries as f:
        names = read_strings(f["queries"], "name")
        sources = read_strings(f["queries"], "camera_source")
        offsets = f["features/offsets"][()]
        for row, name in enumerate(names):
            record, pose = localize_query(f, row, name, sources, offsets, map_points, options)
            if pose is not None:
                poses[name] = pose
            rows.append(record)
            logger.info(
                "query %d/%d %s: %s (%d inliers)",
                row + 1,
                len(names),
                name,
                "registered" if record["registered"] else "not registered",
                record["inliers"],
            )
    write_csv(csv_out, rows)
    atomic_write_text(poses_out, format_poses(poses))
    logger.info("registered %d/%d queries against %d points", len(poses), len(rows), len(xyz))
    return {"queries": len(rows), "registered": len(poses)}


if "snakemake" in globals():
    setup_logging(snakemake.log[0])  # noqa: F821
    run_stage(
        localize_exhaustive,
        Path(snakemake.input.map),  # noqa: F821
        Path(snakemake.input.queries),  # noqa: F821
        Path(snakemake.output.poses),  # noqa: F821
        Path(snakemake.output.csv),  # noqa: F821
        ExhaustiveOptions(**snakemake.params.options),  # noqa: F821
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("map", type=Path)
    parser.add_argument("queries", type=Path)
    parser.add_argument("poses", type=Path, help="poses.txt to write")
    parser.add_argument("csv", type=Path, help="localization.csv to write")
    parser.add_argument("--ratio", type=float, default=ExhaustiveOptions.ratio)
    parser.add_argument("--max-error-px", type=float, default=ExhaustiveOptions.max_error_px)
    parser.add_argument("--min-inliers", type=int, default=ExhaustiveOptions.min_inliers)
    parser.add_argument("--seed", type=int, default=ExhaustiveOptions.seed)
    args = parser.parse_args()
    setup_logging()
    run_stage(
        localize_exhaustive,
        args.map,
        args.queries,
        args.poses,
        args.csv,
        ExhaustiveOptions(args.ratio, args.max_error_px, args.min_inliers, args.seed),
    )
