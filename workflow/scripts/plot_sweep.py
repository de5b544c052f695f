"""Plots of one scene's sweep table (results/sweep/{scene}/table.csv, sweep_table.py):

- registered queries vs map size (MB, log x), one line per method, the
  uncompressed references as points (Fig. 2 of Camposeco et al.);
- median position error of the registered queries vs map size;
- the hybrid ablation at one budget: grid cells on / off x multi-match RANSAC
  on / off (Table 1 of the paper), registered queries and median error.

Failed variants have no size and are not drawn; they are listed under the
axes. matplotlib with the Agg backend (no display).
"""

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from stage_io import StageError, atomic_output, get_logger, run_stage, setup_logging  # noqa: E402

METHOD_STYLE = {
    "hybrid": {"color": "tab:red", "marker": "o"},
    "kcd": {"color": "tab:blue", "marker": "s"},
    "kcover": {"color": "tab:green", "marker": "^"},
    "random": {"color": "tab:gray", "marker": "v"},
}
# (colour, marker, size): the exhaustive diamond is drawn first and larger so
# that an active-search star at the same point stays visible on top of it.
REFERENCE_STYLE = {"exhaustive": ("tab:purple", "D", 13), "active_search": ("k", "*", 10)}


def read_table(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _float(text: str) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def scene_rows(rows: list[dict], scene: str) -> list[dict]:
    selected = [r for r in rows if r["scene"] == scene]
    if not selected:
        raise StageError(f"the sweep table has no rows for scene {scene}")
    return selected


def _save(fig, path: Path) -> None:
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def _failed_note(ax, failed: list[dict]) -> None:
    if failed:
        text = "failed: " + ", ".join(f"{r['method']}@{r['budget']}" for r in failed)
        ax.annotate(text, xy=(0, -0.2), xycoords="axes fraction", fontsize=7, va="top", wrap=True)


def plot_versus_size(rows: list[dict], scene: str, column: str, ylabel: str, path: Path) -> Path:
    """One line per method of `column` against map MB; references as points."""
    rows = scene_rows(rows, scene)
    fig, ax = plt.subplots(figsize=(6, 4))
    sweep = [r for r in rows if r["kind"] == "sweep"]
    for method in sorted(
        {r["method"] for r in sweep}, key=lambda m: list(METHOD_STYLE).index(m) if m in METHOD_STYLE else 99
    ):
        points = sorted(
            (_float(r["map_mb"]), _float(r[column]))
            for r in sweep
            if r["method"] == method and r["status"] == "ok" and _float(r["map_mb"]) is not None
        )
        points = [(x, y) for x, y in points if y is not None]
        if points:
            style = METHOD_STYLE.get(method, {})
            ax.plot([p[0] for p in points], [p[1] for p in points], label=method, **style)
    references = [r for r in rows if r["kind"] == "reference" and r["status"] == "ok"]
    order = list(REFERENCE_STYLE)
    references.sort(key=lambda r: order.index(r["method"].split(" ")[0]) if r["method"].split(" ")[0] in order else 99)
    for r in references:
        x, y = _float(r["map_mb"]), _float(r[column])
        if x is not None and y is not None:
            color, marker, size = REFERENCE_STYLE.get(r["method"].split(" ")[0], ("k", "x", 10))
            ax.plot(
                [x],
                [y],
                linestyle="none",
                color=color,
                marker=marker,
                markersize=size,
                label=f"uncompressed: {r['method']}",
            )
    queries = {r["queries"] for r in rows if r["queries"]}
    if column == "registered" and queries:
        ax.axhline(max(int(q) for q in queries), color="k", linewidth=0.5, linestyle=":")
    ax.set_xscale("log")
    ax.set_xlabel("map size, MB (budgeted bytes: fixed + points; log scale)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{scene}: {ylabel} vs map size")
    ax.grid(True, which="both", linewidth=0.3)
    ax.legend(fontsize=7)
    _failed_note(ax, [r for r in rows if r["kind"] == "sweep" and r["status"] != "ok"])
    _save(fig, path)
    return path


def plot_ablation(rows: list[dict], scene: str, path: Path) -> Path:
    """Registered queries and median position error of the four ablation variants."""
    rows = [r for r in scene_rows(rows, scene) if r["kind"] == "ablation"]
    if not rows:
        raise StageError(f"the sweep table has no ablation rows for scene {scene}")
    rows.sort(key=lambda r: (r["grid"] != "on", r["multi_matches"] != "on"))
    labels = [f"grid {r['grid']}\nMR {r['multi_matches']}" for r in rows]
    registered = [_float(r["registered"]) or 0.0 for r in rows]
    errors = [_float(r["median_position_error"]) for r in rows]
    fig, (left, right) = plt.subplots(1, 2, figsize=(8, 3.5))
    left.bar(labels, registered, color="tab:red")
    queries = [int(r["queries"]) for r in rows if r["queries"]]
    if queries:
        left.axhline(max(queries), color="k", linewidth=0.5, linestyle=":")
    left.set_ylabel("registered queries")
    right.bar(labels, [e if e is not None else 0.0 for e in errors], color="tab:blue")
    known = [e for e in errors if e is not None]
    right.set_ylim(0, 1.15 * max(known) if known and max(known) > 0 else 1.0)
    for i, (r, e) in enumerate(zip(rows, errors)):
        note = "failed" if r["status"] != "ok" else ("none registered" if e is None else "")
        if note:
            right.annotate(note, (i, 0), ha="center", va="bottom", fontsize=8, rotation=90)
    right.set_ylabel("median position error (registered)")
    fig.suptitle(f"{scene}: hybrid ablation at budget {rows[0]['budget']}")
    _save(fig, path)
    return path


def main(
    table: Path,
    scene: str,
    registered_out: Path | None = None,
    error_out: Path | None = None,
    ablation_out: Path | None = None,
) -> list[Path]:
    rows = read_table(table)
    written = []
    if registered_out is not None:
        written.append(plot_versus_size(rows, scene, "registered", "registered queries", registered_out))
    if error_out is not None:
        written.append(plot_versus_size(rows, scene, "median_position_error", "median position error", error_out))
    if ablation_out is not None:
        written.append(plot_ablation(rows, scene, ablation_out))
    get_logger().info("scene %s: wrote %s", scene, ", ".join(map(str, written)))
    return written


if "snakemake" in globals():
    setup_logging(snakemake.log[0])  # noqa: F821
    _out = snakemake.output  # noqa: F821
    run_stage(
        main,
        Path(snakemake.input.table),  # noqa: F821
        snakemake.wildcards.scene,  # noqa: F821
        Path(_out.registered) if "registered" in _out.keys() else None,
        Path(_out.error) if "error" in _out.keys() else None,
        Path(_out.ablation) if "ablation" in _out.keys() else None,
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("table", type=Path, help="results/sweep/{scene}/table.csv")
    parser.add_argument("scene")
    parser.add_argument("--registered", type=Path, help="PNG: registered queries vs map size")
    parser.add_argument("--error", type=Path, help="PNG: median position error vs map size")
    parser.add_argument("--ablation", type=Path, help="PNG: the hybrid ablation")
    args = parser.parse_args()
    setup_logging()
    run_stage(main, args.table, args.scene, args.registered, args.error, args.ablation)
