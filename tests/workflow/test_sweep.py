"""The sweep: its config expands to the expected jobs (dry run), the table
reads sweep / reference / ablation eval.json files (failed variants
included), and the plot scripts write non-empty PNGs from fake tables."""

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import ROOT, run_workflow
from h5layout import read_map_positions
from plot_map import plot_map
from plot_sweep import main as plot_sweep_main
from sweep_table import labels_from_path, main as table_main

PLUGINS = ROOT / "plugins" / "build" / "bin"
requires_plugins = pytest.mark.skipif(
    not (PLUGINS / "compress").exists() or not (PLUGINS / "localize").exists(),
    reason="plugin binaries not built (plugins/build/bin)",
)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

SWEEP_CONFIG = {
    "scenes": {"tiny": {"synthetic": {"num_mapping": 8, "num_queries": 3, "width": 400, "height": 300}}},
    "sweep": {
        "methods": ["hybrid", "random"],
        "budgets": [0.01, 0.05],
        "ablation_budget": 0.03,
        "picture_budget": 0.05,
    },
}


def dry_run_jobs(workdir: Path, config: dict) -> list[dict]:
    """(rule, wildcards, shell command) of every job of a dry run."""
    out = run_workflow(workdir, config, "-n", "-p").stdout
    jobs = []
    for block in re.split(r"\n(?=(?:local)?rule \w+:\n)", out):
        head = re.match(r"(?:local)?rule (\w+):\n", block)
        if not head:
            continue
        wildcards = re.search(r"^\s+wildcards: (.*)$", block, re.M)
        parsed = dict(kv.split("=", 1) for kv in wildcards.group(1).split(", ")) if wildcards else {}
        jobs.append({"rule": head.group(1), "wildcards": parsed, "text": block})
    return jobs


@requires_plugins
def test_sweep_config_expands_to_expected_jobs(tmp_path):
    jobs = dry_run_jobs(tmp_path, SWEEP_CONFIG)
    by_rule = {}
    for job in jobs:
        by_rule.setdefault(job["rule"], []).append(job)
    variants = {(j["wildcards"]["method"], j["wildcards"]["budget"]) for j in by_rule["sweep_compress"]}
    assert variants == {("hybrid", "0.01"), ("hybrid", "0.05"), ("random", "0.01"), ("random", "0.05")}
    for rule in ("sweep_localize", "sweep_evaluate"):
        assert {(j["wildcards"]["method"], j["wildcards"]["budget"]) for j in by_rule[rule]} == variants
    ablation = {(j["wildcards"]["grid"], j["wildcards"]["ransac"]) for j in by_rule["ablation_evaluate"]}
    assert ablation == {("grid", "mr"), ("grid", "nomr"), ("nogrid", "mr"), ("nogrid", "nomr")}
    assert {j["wildcards"]["grid"] for j in by_rule["ablation_compress"]} == {"grid", "nogrid"}
    assert {j["wildcards"]["reference"] for j in by_rule["reference_evaluate"]} == {"active_search", "exhaustive"}
    for rule in (
        "reference_compress",
        "reference_localize",
        "exhaustive_localize",
        "sweep_table",
        "plot_sweep",
        "plot_ablation",
        "plot_map",
    ):
        assert len(by_rule[rule]) == 1, rule
    # flags of a variant come from plugin_flags with the (block, key) overrides
    random_001 = next(
        j
        for j in by_rule["sweep_compress"]
        if j["wildcards"] == {"scene": "tiny", "method": "random", "budget": "0.01"}
    )
    assert "--compression.method=random" in random_001["text"] and "--compression.budget=0.01" in random_001["text"]
    nogrid = next(j for j in by_rule["ablation_compress"] if j["wildcards"]["grid"] == "nogrid")
    assert "--compression.cells_per_image=1" in nogrid["text"] and "--compression.budget=0.03" in nogrid["text"]
    nomr = next(j for j in by_rule["ablation_localize"] if j["wildcards"]["ransac"] == "nomr")
    assert "--localization.multi_matches=false" in nomr["text"]
    reference = by_rule["reference_compress"][0]["text"]
    assert "--compression.method=none" in reference
    # none ignores the other compression keys; passing them would rebuild the
    # reference map whenever, e.g., the budget changes
    assert not re.search(r"--compression\.(?!method=)\w+=", reference)


@requires_plugins
def test_no_sweep_by_default(tmp_path):
    config = {"scenes": SWEEP_CONFIG["scenes"]}
    rules = {job["rule"] for job in dry_run_jobs(tmp_path, config)}
    assert not rules & {"sweep_compress", "sweep_table", "reference_compress", "ablation_compress", "plot_map"}
    assert {"compress", "localize", "evaluate"} <= rules


# ---- table and plots on fake results --------------------------------------


def fake_eval(
    registered: int,
    queries: int,
    error: float | None,
    total_bytes: int,
    full: int,
    compressed: int,
    method: str = "hybrid",
) -> dict:
    return {
        "status": "ok",
        "scene": "s",
        "queries": queries,
        "registered": registered,
        "registered_fraction": registered / queries,
        "position_error": {"p25": error, "p50": error, "p75": error, "p90": error},
        "rotation_error_deg": {"p25": 0.1, "p50": 0.2, "p75": 0.3, "p90": 0.4},
        "recall": {"0.25m_2deg": registered / queries / 2},
        "time_ms": {"median": 5.0, "p90": 9.0},
        "map_bytes": {
            "method": method,
            "budget": 0.0,
            "full": full * 180,
            "compressed": compressed * 28,
            "fixed": 22064,
            "total": total_bytes,
            "file": total_bytes,
            "vocabulary": 512000,
            "uncompressed": 1_450_000,
            "compression_ratio": 1_450_000 / total_bytes,
            "num_full_points": full,
            "num_compressed_points": compressed,
        },
    }


def write_fake_results(root: Path) -> list[Path]:
    paths = []

    def put(rel: str, result: dict):
        path = root / "results" / "s" / rel / "eval.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result))
        paths.append(path)

    for i, method in enumerate(["hybrid", "kcd", "kcover", "random"]):
        put(f"sweep/{method}/0.01", {"status": "failed", "stage": "compress", "reason": "budget below fixed bytes"})
        put(
            f"sweep/{method}/0.03", fake_eval(2 - (i > 1), 3, 0.05 * (i + 1), 43000, 100 - 10 * i, 200 if i == 0 else 0)
        )
        put(f"sweep/{method}/0.05", fake_eval(3 - (i > 2), 3, 0.02 * (i + 1), 72000, 250, 400 if i == 0 else 0))
    put("reference/active_search", fake_eval(3, 3, 0.01, 1_450_000, 7946, 0, "none"))
    put("reference/exhaustive", fake_eval(3, 3, 0.008, 1_450_000, 7946, 0, "none"))
    for grid in ("grid", "nogrid"):
        for ransac in ("mr", "nomr"):
            put(
                f"ablation/0.03/{grid}/{ransac}",
                fake_eval(
                    1 + (grid == "grid") + (ransac == "mr") - 1,
                    3,
                    None if grid == "nogrid" and ransac == "nomr" else 0.1,
                    43000,
                    100,
                    200,
                ),
            )
    return paths


def test_labels_from_path():
    assert labels_from_path(Path("results/a/sweep/kcd/0.015/eval.json"))["method"] == "kcd"
    assert labels_from_path(Path("results/a/reference/exhaustive/eval.json"))["kind"] == "reference"
    ab = labels_from_path(Path("results/a/ablation/0.03/nogrid/mr/eval.json"))
    assert (ab["grid"], ab["multi_matches"], ab["budget"]) == ("off", "on", "0.03")


def test_table_keeps_failed_variants(tmp_path):
    paths = write_fake_results(tmp_path)
    rows = table_main(paths, tmp_path / "t.csv", tmp_path / "t.md", tmp_path / "t.html", "hybrid")
    assert len(rows) == len(paths) == 4 * 3 + 2 + 4
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 4 and all("budget below fixed bytes" in r["reason"] for r in failed)
    ref = next(r for r in rows if r["kind"] == "reference" and r["method"].startswith("active_search"))
    assert ref["method"] == "active_search (mode hybrid)"
    hybrid = next(r for r in rows if r["kind"] == "sweep" and r["method"] == "hybrid" and r["budget"] == "0.05")
    assert hybrid["map_mb"] == pytest.approx(0.072) and hybrid["reference_registered"] == 3
    assert "| failed |" in (tmp_path / "t.md").read_text()
    assert (tmp_path / "t.html").read_text().count("<tr>") == len(rows) + 1


def test_plots_are_written(tmp_path):
    paths = write_fake_results(tmp_path)
    table_main(paths, tmp_path / "t.csv", tmp_path / "t.md")
    outputs = [tmp_path / "registered.png", tmp_path / "error.png", tmp_path / "ablation.png"]
    written = plot_sweep_main(tmp_path / "t.csv", "s", *outputs)
    assert written == outputs
    for path in outputs:
        assert path.stat().st_size > 5000
        assert path.read_bytes()[:8] == PNG_MAGIC


def test_map_picture_is_written(tmp_path):
    rng = np.random.default_rng(0)
    with h5py.File(tmp_path / "scene.h5", "w") as f:
        f["points/xyz"] = rng.normal(size=(500, 3)) + [0, 0, 5]
        f["images/qvec"] = np.tile([1.0, 0, 0, 0], (4, 1))
        f["images/tvec"] = np.array([[x, 0, 0] for x in (-1.0, 0.0, 1.0, 2.0)])
    with h5py.File(tmp_path / "map.h5", "w") as f:
        f["full/xyz"] = rng.normal(size=(20, 3))
        f["compressed/xyz"] = rng.normal(size=(60, 3))
        for key, value in {
            "method": "hybrid",
            "budget": 0.03,
            "bytes_used": 43000,
            "uncompressed_bytes": 1_450_000,
        }.items():
            f.attrs[key] = value
    stats = plot_map(tmp_path / "scene.h5", tmp_path / "map.h5", tmp_path / "map.png")
    assert stats == {"scene_points": 500, "full": 20, "compressed": 60, "cameras": 4}
    assert (tmp_path / "map.png").read_bytes()[:8] == PNG_MAGIC
    # positions on a 16-bit grid (map format 4): origin + step * q
    with h5py.File(tmp_path / "grid.h5", "w") as f:
        f["full/xyz"] = np.array([[0, 0, 0], [65535, 2, 4]], np.uint16)
        f["compressed/xyz"] = np.zeros((3, 3), np.uint16)
        f.attrs["position_grid"] = "origin=-1,0,5 step=0.5,0.25,1"
        f.attrs.update({"method": "hybrid", "budget": 0.01, "bytes_used": 9000, "uncompressed_bytes": 900_000})
    with h5py.File(tmp_path / "grid.h5", "r") as f:
        np.testing.assert_array_equal(read_map_positions(f, "full/xyz"), [[-1, 0, 5], [32766.5, 0.5, 9]])
    stats = plot_map(tmp_path / "scene.h5", tmp_path / "grid.h5", tmp_path / "grid.png")
    assert stats == {"scene_points": 500, "full": 2, "compressed": 3, "cameras": 4}
    # a failed variant: 0-byte placeholder map, the scene alone
    (tmp_path / "empty.h5").write_bytes(b"")
    (tmp_path / "compress.json").write_text(
        json.dumps({"status": "failed", "stage": "compress", "reason": "too small"})
    )
    stats = plot_map(tmp_path / "scene.h5", tmp_path / "empty.h5", tmp_path / "failed.png", tmp_path / "compress.json")
    assert stats["full"] == 0 and (tmp_path / "failed.png").stat().st_size > 1000


def test_exhaustive_defaults_agree_with_schema():
    import dataclasses

    import yaml
    from localize_exhaustive import ExhaustiveOptions

    schema = yaml.safe_load((ROOT / "schemas" / "config.schema.yaml").read_text())
    block = schema["properties"]["sweep"]["properties"]["exhaustive"]["properties"]
    assert {k: v["default"] for k, v in block.items()} == dataclasses.asdict(ExhaustiveOptions())
