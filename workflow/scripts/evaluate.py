"""Score one localization run against ground truth: eval.json + eval.md.

Figures: queries, registered (count and fraction), position and rotation
error percentiles over registered queries, recall at the configured
(distance, angle) thresholds over all queries (an unregistered query fails
every threshold), per-query time (median, 90th percentile, from
localization.csv), and the map's bytes (full points, compressed points, fixed
part, vocabulary) with the compression ratio against the uncompressed map.

Device bytes (`device_bytes`): what a device needs to localize with the map,
i.e. the map (`bytes_used`, an upper bound of its file size) plus its share
of the vocabulary file (needed for the query words): the whole file when one
scene uses the vocabulary, 1/N of it when N scenes share it. N comes from the
rule (`params.vocabulary_scenes`, workflow/rules/common.smk `vocabulary_users`,
where the vocabulary policy is decided); the CLI takes `--vocabulary-scenes`.
Layout of eval.json: schemas/eval_json.md.
"""

import argparse
import csv
import json
from pathlib import Path

import h5py
import numpy as np

from h5layout import LayoutError, read_strings
from pose_metrics import percentiles, pose_errors, recall
from stage_io import StageError, get_logger, run_stage, setup_logging
from text_formats import FormatError, atomic_write_text, read_poses


def threshold_name(distance: float, angle: float) -> str:
    return f"{distance:g}m_{angle:g}deg"


def read_times(csv_path: Path) -> list[float]:
    with open(csv_path, newline="") as handle:
        return [float(row["ms_total"]) for row in csv.DictReader(handle)]


def _text(value) -> str:
    """An HDF5 string attribute (fixed-length ones arrive as bytes)."""
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode("utf-8")
    return str(value)


def device_bytes(bytes_used: int, vocabulary_file_bytes: int, vocabulary_scenes: int = 1) -> dict:
    """Map bytes plus this scene's share of the vocabulary file."""
    if vocabulary_scenes < 1:
        raise ValueError(f"vocabulary_scenes must be >= 1, got {vocabulary_scenes}")
    share = vocabulary_file_bytes / vocabulary_scenes
    return {
        "total": int(round(bytes_used + share)),
        "map": bytes_used,
        "vocabulary": int(round(share)),
        "vocabulary_file": vocabulary_file_bytes,
        "vocabulary_shared_by": vocabulary_scenes,
    }


def map_bytes(map_path: Path) -> dict:
    with h5py.File(map_path, "r") as f:
        attrs = {key: f.attrs[key] for key in f.attrs}
    used = int(attrs["bytes_used"])
    return {
        "method": _text(attrs["method"]),
        "budget": float(attrs["budget"]),
        "full": int(attrs["full_bytes"]),
        "compressed": int(attrs["compressed_bytes"]),
        "fixed": int(attrs["fixed_bytes"]),
        "total": used,
        "file": map_path.stat().st_size,
        "vocabulary": int(attrs["vocabulary_bytes"]),
        "uncompressed": int(attrs["uncompressed_bytes"]),
        "compression_ratio": int(attrs["uncompressed_bytes"]) / used if used else None,
        "num_full_points": int(attrs["num_full_points"]),
        "num_compressed_points": int(attrs["num_compressed_points"]),
    }


def evaluate(
    scene: str,
    poses_path: Path,
    ground_truth: Path,
    queries_h5: Path,
    csv_path: Path,
    map_path: Path | None,
    thresholds: list[list[float]],
    vocabulary_scenes: int = 1,
) -> dict:
    try:
        estimates = read_poses(poses_path)
        truth = read_poses(ground_truth)
    except FormatError as err:
        raise StageError(f"scene {scene}: {err}") from err
    try:
        with h5py.File(queries_h5, "r") as f:
            names = read_strings(f["queries"], "name")
    except LayoutError as err:
        raise StageError(f"scene {scene}: {err}") from err
    missing = [name for name in names if name not in truth]
    if missing:
        raise StageError(f"scene {scene}: {ground_truth} has no pose for {len(missing)} queries, e.g. {missing[0]}")
    errors = pose_errors(estimates, truth, names)
    registered = sum(e.registered for e in errors)
    times = read_times(csv_path)
    result = {
        "scene": scene,
        "queries": len(names),
        "registered": registered,
        "registered_fraction": registered / len(names) if names else 0.0,
        "position_error": percentiles([e.position for e in errors]),
        "rotation_error_deg": percentiles([e.rotation_deg for e in errors]),
        "recall": {threshold_name(d, a): recall(errors, d, a) for d, a in thresholds},
        "time_ms": {
            "median": float(np.median(times)) if times else None,
            "p90": float(np.percentile(times, 90)) if times else None,
        },
        "per_query": [
            {
                "name": e.name,
                "registered": e.registered,
                "position_error": e.position if e.registered else None,
                "rotation_error_deg": e.rotation_deg if e.registered else None,
            }
            for e in errors
        ],
    }
    if map_path is not None:
        result["map_bytes"] = map_bytes(map_path)
        b = result["map_bytes"]
        result["device_bytes"] = device_bytes(b["total"], b["vocabulary"], vocabulary_scenes)
    return result


def _fmt(value, digits=3) -> str:
    return "n/a" if value is None else f"{value:.{digits}g}"


def summary_markdown(result: dict) -> str:
    lines = [
        f"# Localization of scene `{result['scene']}`",
        "",
        f"- registered: {result['registered']}/{result['queries']} ({100 * result['registered_fraction']:.1f}%)",
        "- position error (p25/p50/p75/p90): "
        + " / ".join(_fmt(result["position_error"][k]) for k in ("p25", "p50", "p75", "p90")),
        "- rotation error, degrees (p25/p50/p75/p90): "
        + " / ".join(_fmt(result["rotation_error_deg"][k]) for k in ("p25", "p50", "p75", "p90")),
        "- recall: " + ", ".join(f"{name} {100 * value:.1f}%" for name, value in result["recall"].items()),
        f"- time per query: median {_fmt(result['time_ms']['median'])} ms, p90 {_fmt(result['time_ms']['p90'])} ms",
    ]
    if "map_bytes" in result:
        b = result["map_bytes"]
        lines.append(
            f"- map ({b['method']}, budget {b['budget']:g}): {b['total'] / 1e6:.3f} MB "
            f"(full {b['full'] / 1e6:.3f}, compressed {b['compressed'] / 1e6:.3f}, fixed {b['fixed'] / 1e6:.3f}; "
            f"vocabulary {b['vocabulary'] / 1e6:.3f} MB apart), "
            f"{b['num_full_points']} full + {b['num_compressed_points']} compressed points, "
            f"compression ratio {_fmt(b['compression_ratio'])}"
        )
    if "device_bytes" in result:
        d = result["device_bytes"]
        lines.append(
            f"- device bytes (map + vocabulary share): {d['total'] / 1e6:.3f} MB "
            f"(map {d['map'] / 1e6:.3f} + vocabulary {d['vocabulary'] / 1e6:.3f}: "
            f"1/{d['vocabulary_shared_by']} of {d['vocabulary_file'] / 1e6:.3f} MB)"
        )
    return "\n".join(lines) + "\n"


def main(
    scene: str,
    poses: Path,
    ground_truth: Path,
    queries: Path,
    csv_path: Path,
    map_path: Path | None,
    json_out: Path,
    markdown_out: Path,
    thresholds: list[list[float]],
    vocabulary_scenes: int = 1,
) -> dict:
    result = evaluate(scene, poses, ground_truth, queries, csv_path, map_path, thresholds, vocabulary_scenes)
    atomic_write_text(json_out, json.dumps(result, indent=1) + "\n")
    atomic_write_text(markdown_out, summary_markdown(result))
    get_logger().info("%s", summary_markdown(result))
    return result


if "snakemake" in globals():
    setup_logging(snakemake.log[0])  # noqa: F821
    run_stage(
        main,
        snakemake.wildcards.scene,  # noqa: F821
        Path(snakemake.input.poses),  # noqa: F821
        Path(snakemake.params.ground_truth),  # noqa: F821
        Path(snakemake.input.queries),  # noqa: F821
        Path(snakemake.input.csv),  # noqa: F821
        Path(snakemake.input.map) if "map" in snakemake.input.keys() else None,  # noqa: F821
        Path(snakemake.output.json),  # noqa: F821
        Path(snakemake.output.markdown),  # noqa: F821
        snakemake.params.thresholds,  # noqa: F821
        snakemake.params.vocabulary_scenes,  # noqa: F821
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("poses", type=Path)
    parser.add_argument("ground_truth", type=Path)
    parser.add_argument("queries", type=Path, help="queries.h5")
    parser.add_argument("csv", type=Path, help="localization.csv")
    parser.add_argument("json_out", type=Path)
    parser.add_argument("markdown_out", type=Path)
    parser.add_argument("--map", type=Path)
    parser.add_argument("--scene", default="scene")
    parser.add_argument("--threshold", type=float, nargs=2, action="append", metavar=("METRES", "DEGREES"))
    parser.add_argument(
        "--vocabulary-scenes",
        type=int,
        default=1,
        help="scenes sharing the map's vocabulary (device bytes count 1/N of it)",
    )
    args = parser.parse_args()
    setup_logging()
    run_stage(
        main,
        args.scene,
        args.poses,
        args.ground_truth,
        args.queries,
        args.csv,
        args.map,
        args.json_out,
        args.markdown_out,
        args.threshold or [[0.25, 2], [0.5, 5], [5, 10]],
        args.vocabulary_scenes,
    )
