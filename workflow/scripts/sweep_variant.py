"""One sweep variant's steps, failure-tolerant: a variant that cannot be
built (e.g. `compress` refuses a budget below the map's fixed bytes) is a
result of the sweep, recorded as `failed` with its reason, never a failed
workflow.

`run` (shell entry of rules sweep_compress / sweep_localize and their
ablation twins) runs one native command; on success it writes
`{"status": "ok"}` to the status file; on a non-zero exit it writes
`{"status": "failed", "stage": ..., "reason": <last lines of the log>}` and
leaves every declared output as an empty (0-byte) file so that the DAG stays
whole. With `--after STATUS`, a failed upstream step is propagated without
running the command.

The Snakemake `script:` entry (rules sweep_evaluate / ablation_evaluate)
scores a variant with evaluate.py, or writes a `failed` eval.json / eval.md
carrying the upstream reason.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

from evaluate import main as evaluate_main
from stage_io import get_logger, run_stage, setup_logging
from text_formats import atomic_write_text

REASON_LINES = 3


def map_basis_budget(points_budget: float, reference_map: Path) -> float:
    """compress's budget (a fraction of the uncompressed map, fixed bytes
    included) that leaves `points_budget` of the uncompressed map's point
    bytes for points, from the fixed and uncompressed bytes of the method-none
    map: (fixed + b (U - fixed)) / U, rounded up by a byte."""
    import h5py

    with h5py.File(reference_map, "r") as f:
        uncompressed = int(f.attrs["uncompressed_bytes"])
        fixed = int(f.attrs["fixed_bytes"])
    return (fixed + points_budget * (uncompressed - fixed) + 1) / uncompressed


def with_points_basis(command: list[str], reference_map: Path) -> list[str]:
    """`command` with its --compression.budget=b read as a fraction of the point bytes."""
    out = []
    for arg in command:
        if arg.startswith("--compression.budget="):
            arg = f"--compression.budget={map_basis_budget(float(arg.split('=', 1)[1]), reference_map):.12g}"
        out.append(arg)
    return out


def read_status(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def write_status(path: Path, status: dict) -> None:
    atomic_write_text(Path(path), json.dumps(status, indent=1) + "\n")


def failure_reason(log: Path, returncode: int) -> str:
    """The last line of a step's log that says `error`, else its last
    non-empty lines, else the exit code."""
    try:
        lines = [line.strip() for line in Path(log).read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        lines = []
    errors = [line for line in lines if "error" in line.lower()]
    tail = errors[-1] if errors else " | ".join(lines[-REASON_LINES:])
    return tail or f"exit code {returncode}"


def run_step(
    stage: str, command: list[str], status: Path, log: Path, outputs: list[Path], after: Path | None = None
) -> dict:
    """Runs `command` (stdout and stderr to `log`); returns the status written."""
    if after is not None:
        upstream = read_status(after)
        if upstream["status"] != "ok":
            for output in outputs:
                atomic_write_text(output, "")
            Path(log).write_text(f"{stage} not run: {upstream['stage']} failed: {upstream['reason']}\n")
            write_status(status, upstream)
            return upstream
    with open(log, "w") as handle:
        returncode = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT).returncode
    if returncode == 0:
        result = {"status": "ok", "stage": stage, "reason": ""}
    else:
        for output in outputs:
            atomic_write_text(output, "")
        result = {"status": "failed", "stage": stage, "reason": failure_reason(log, returncode)}
        get_logger().warning("%s failed: %s", stage, result["reason"])
    write_status(status, result)
    return result


def failed_markdown(scene: str, status: dict) -> str:
    return f"# Localization of scene `{scene}`\n\n- failed at {status['stage']}: {status['reason']}\n"


def evaluate_variant(
    scene: str,
    status_path: Path,
    poses: Path,
    ground_truth: Path,
    queries: Path,
    csv_path: Path,
    map_path: Path,
    json_out: Path,
    markdown_out: Path,
    thresholds: list[list[float]],
    vocabulary_scenes: int = 1,
) -> dict:
    """eval.json of a variant: evaluate.py's figures plus `status`, or the failure."""
    status = read_status(status_path)
    if status["status"] != "ok":
        result = {"scene": scene, "status": "failed", "stage": status["stage"], "reason": status["reason"]}
        atomic_write_text(json_out, json.dumps(result, indent=1) + "\n")
        atomic_write_text(markdown_out, failed_markdown(scene, status))
        return result
    result = evaluate_main(
        scene, poses, ground_truth, queries, csv_path, map_path, json_out, markdown_out, thresholds, vocabulary_scenes
    )
    result = {"status": "ok", **result}
    atomic_write_text(json_out, json.dumps(result, indent=1) + "\n")
    return result


if "snakemake" in globals():
    setup_logging(snakemake.log[0])  # noqa: F821
    run_stage(
        evaluate_variant,
        snakemake.wildcards.scene,  # noqa: F821
        Path(snakemake.input.status),  # noqa: F821
        Path(snakemake.input.poses),  # noqa: F821
        Path(snakemake.params.ground_truth),  # noqa: F821
        Path(snakemake.input.queries),  # noqa: F821
        Path(snakemake.input.csv),  # noqa: F821
        Path(snakemake.input.map),  # noqa: F821
        Path(snakemake.output.json),  # noqa: F821
        Path(snakemake.output.markdown),  # noqa: F821
        snakemake.params.thresholds,  # noqa: F821
        snakemake.params.vocabulary_scenes,  # noqa: F821
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one step, recording failure instead of failing")
    run.add_argument("--stage", required=True)
    run.add_argument("--status", type=Path, required=True, help="status JSON to write")
    run.add_argument("--log", type=Path, required=True)
    run.add_argument("--output", type=Path, action="append", default=[], help="declared output (emptied on failure)")
    run.add_argument("--after", type=Path, help="status JSON of the upstream step")
    run.add_argument(
        "--points-basis",
        type=Path,
        metavar="REFERENCE_MAP",
        help="read the command's --compression.budget=b as a fraction of the point bytes of this method-none map",
    )
    run.add_argument("step", nargs=argparse.REMAINDER, help="-- command and its arguments")
    args = parser.parse_args()
    step = args.step[1:] if args.step[:1] == ["--"] else args.step
    if not step:
        parser.error("no command given after --")
    if args.points_basis is not None:
        step = with_points_basis(step, args.points_basis)
    setup_logging()
    run_stage(run_step, args.stage, step, args.status, args.log, args.output, args.after)
    sys.exit(0)
