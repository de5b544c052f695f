"""The sweep table: one row per eval.json of the sweep, the reference rows and
the ablation (layout in workflow/rules/sweep.smk), as CSV, Markdown and HTML.

A row's kind, method, budget and ablation switches come from its path:
  results/{scene}/sweep/{method}/{budget}/eval.json          kind sweep
  results/{scene}/reference/{active_search,exhaustive}/...   kind reference
  results/{scene}/ablation/{budget}/{grid,nogrid}/{mr,nomr}/ kind ablation
A variant that failed (eval.json `status: failed`) is a row with status
`failed` and its reason; its figures are empty.

Map size is `bytes_used` of map.h5 (fixed + full + compressed bytes, what the
budget counts; the vocabulary is reported apart). `vs_uncompressed` compares a
row with its scene's uncompressed active-search reference.
"""

import argparse
import csv
import html
import io
import json
from pathlib import Path

from stage_io import get_logger, run_stage, setup_logging
from text_formats import atomic_write_text

COLUMNS = [
    "scene",
    "kind",
    "method",
    "budget",
    "grid",
    "multi_matches",
    "status",
    "reason",
    "map_mb",
    "fixed_mb",
    "budget_mb",
    "full_points",
    "compressed_points",
    "compression_ratio",
    "queries",
    "registered",
    "registered_fraction",
    "median_position_error",
    "median_rotation_error_deg",
    "recall",
    "median_time_ms",
    "reference_registered",
    "reference_median_position_error",
]


class TableError(ValueError):
    pass


def labels_from_path(path: Path) -> dict:
    """kind / scene / method / budget / grid / multi_matches of an eval.json path."""
    parts = Path(path).parts
    for kind in ("sweep", "reference", "ablation"):
        if kind in parts[:-1]:
            i = len(parts) - 1 - parts[::-1].index(kind)
            break
    else:
        raise TableError(f"{path}: not a sweep, reference or ablation eval.json")
    scene, rest = parts[i - 1], parts[i + 1 : -1]
    labels = {"scene": scene, "kind": kind, "method": "", "budget": "", "grid": "", "multi_matches": ""}
    if kind == "sweep" and len(rest) == 2:
        labels.update(method=rest[0], budget=rest[1], grid="on", multi_matches="on")
    elif kind == "reference" and len(rest) == 1:
        labels.update(method=rest[0])
    elif kind == "ablation" and len(rest) == 3:
        labels.update(
            method="hybrid",
            budget=rest[0],
            grid="on" if rest[1] == "grid" else "off",
            multi_matches="on" if rest[2] == "mr" else "off",
        )
    else:
        raise TableError(f"{path}: unexpected layout below {kind}/")
    return labels


def _recall_text(recall: dict) -> str:
    return " ".join(f"{name}:{value:.3f}" for name, value in recall.items())


def budget_bytes(budget: float, uncompressed: int, fixed: int, basis: str) -> float:
    """Bytes a budget allows: a fraction of the whole map (`map`) or fixed
    bytes plus a fraction of the point bytes (`points`)."""
    return budget * uncompressed if basis == "map" else fixed + budget * (uncompressed - fixed)


def table_row(path: Path, result: dict, reference_mode: str = "", basis: str = "map") -> dict:
    row = dict.fromkeys(COLUMNS, "")
    row.update(labels_from_path(path))
    if row["kind"] == "reference" and row["method"] == "active_search" and reference_mode:
        row["method"] = (
            f"active_search (mode {reference_mode})" if reference_mode != "active_search" else "active_search"
        )
    if result.get("status", "ok") != "ok":
        stage, reason = result.get("stage", "?"), result.get("reason", "")
        row.update(status="failed", reason=reason if reason.startswith(f"{stage}:") else f"{stage}: {reason}")
        return row
    row["status"] = "ok"
    row.update(
        queries=result["queries"],
        registered=result["registered"],
        registered_fraction=round(result["registered_fraction"], 4),
        median_position_error=result["position_error"]["p50"],
        median_rotation_error_deg=result["rotation_error_deg"]["p50"],
        recall=_recall_text(result["recall"]),
        median_time_ms=result["time_ms"]["median"],
    )
    b = result.get("map_bytes")
    if b:
        row.update(
            map_mb=b["total"] / 1e6,
            fixed_mb=b["fixed"] / 1e6,
            budget_mb=(
                budget_bytes(float(row["budget"]), b["uncompressed"], b["fixed"], basis)
                if row["budget"]
                else b["uncompressed"]
            )
            / 1e6,
            full_points=b["num_full_points"],
            compressed_points=b["num_compressed_points"],
            compression_ratio=b["compression_ratio"],
        )
    return row


def _sort_key(row: dict):
    kinds = {"reference": 0, "sweep": 1, "ablation": 2}
    budget = float(row["budget"]) if row["budget"] else 0.0
    return (row["scene"], kinds[row["kind"]], row["method"], budget, row["grid"] != "on", row["multi_matches"] != "on")


def build_rows(paths: list[Path], reference_mode: str = "", basis: str = "map") -> list[dict]:
    rows = [table_row(path, json.loads(Path(path).read_text()), reference_mode, basis) for path in paths]
    rows.sort(key=_sort_key)
    by_scene = {r["scene"]: r for r in rows if r["kind"] == "reference" and r["method"].startswith("active_search")}
    for row in rows:
        ref = by_scene.get(row["scene"])
        if ref and ref["status"] == "ok":
            row["reference_registered"] = ref["registered"]
            row["reference_median_position_error"] = ref["median_position_error"]
    return rows


def _cell(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


DISPLAY = [
    ("scene", "scene"),
    ("kind", "kind"),
    ("method", "method"),
    ("budget", "budget"),
    ("grid", "grid"),
    ("multi_matches", "MR"),
    ("status", "status"),
    ("map_mb", "MB"),
    ("fixed_mb", "fixed MB"),
    ("full_points", "full pts"),
    ("compressed_points", "compr. pts"),
    ("registered", "reg."),
    ("queries", "queries"),
    ("median_position_error", "median pos. err."),
    ("median_rotation_error_deg", "median rot. err. (deg)"),
    ("recall", "recall"),
    ("median_time_ms", "ms/query"),
    ("reason", "reason"),
]


def format_csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row[k] is None else row[k]) for k in COLUMNS})
    return buffer.getvalue()


BASIS_TEXT = {
    "map": "budget: a fraction of the whole uncompressed map, fixed bytes included (as `compress` counts it)",
    "points": "budget: a fraction of the uncompressed map's point bytes, on top of the fixed bytes",
}


def format_markdown(rows: list[dict], basis: str = "map") -> str:
    lines = [
        "# Compression sweep",
        "",
        BASIS_TEXT[basis] + ".",
        "MB: map bytes counted by the budget (fixed + full + compressed points; vocabulary apart).",
        "Position error in map units (metres for the aligned real scenes). Unregistered queries are",
        "failures in recall; errors are medians over registered queries.",
        "",
        "| " + " | ".join(title for _, title in DISPLAY) + " |",
        "|" + "---|" * len(DISPLAY),
    ]
    for row in rows:
        lines.append("| " + " | ".join(_cell(row[key]).replace("|", "/") for key, _ in DISPLAY) + " |")
    return "\n".join(lines) + "\n"


def format_html(rows: list[dict]) -> str:
    head = "".join(f"<th>{html.escape(title)}</th>" for _, title in DISPLAY)
    body = "\n".join(
        "<tr>" + "".join(f"<td>{html.escape(_cell(row[key]))}</td>" for key, _ in DISPLAY) + "</tr>" for row in rows
    )
    return (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>Compression sweep</title>"
        "<style>table{border-collapse:collapse;font:12px sans-serif}td,th{border:1px solid #ccc;padding:2px 5px}</style>"
        f"</head><body><table><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table></body></html>\n"
    )


def main(
    evals: list[Path],
    csv_out: Path,
    markdown_out: Path,
    html_out: Path | None = None,
    reference_mode: str = "",
    basis: str = "map",
) -> list[dict]:
    rows = build_rows(evals, reference_mode, basis)
    atomic_write_text(csv_out, format_csv(rows))
    atomic_write_text(markdown_out, format_markdown(rows, basis))
    if html_out is not None:
        atomic_write_text(html_out, format_html(rows))
    failed = [r for r in rows if r["status"] != "ok"]
    get_logger().info("%d rows (%d failed) -> %s", len(rows), len(failed), csv_out)
    return rows


if "snakemake" in globals():
    setup_logging(snakemake.log[0])  # noqa: F821
    run_stage(
        main,
        [Path(p) for p in snakemake.input.evals],  # noqa: F821
        Path(snakemake.output.csv),  # noqa: F821
        Path(snakemake.output.markdown),  # noqa: F821
        Path(snakemake.output.html),  # noqa: F821
        snakemake.params.reference_mode,  # noqa: F821
        snakemake.params.budget_basis,  # noqa: F821
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("evals", type=Path, nargs="+", help="eval.json files (sweep / reference / ablation layout)")
    parser.add_argument("--csv", type=Path, required=True)
    parser.add_argument("--markdown", type=Path, required=True)
    parser.add_argument("--html", type=Path)
    parser.add_argument("--reference-mode", default="")
    parser.add_argument("--budget-basis", choices=["map", "points"], default="map")
    args = parser.parse_args()
    setup_logging()
    run_stage(main, args.evals, args.csv, args.markdown, args.html, args.reference_mode, args.budget_basis)
