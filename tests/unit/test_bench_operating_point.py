"""The operating-point benchmark's pooling of query splits (tests/benchmarks/bench_operating_point.py).

The benchmark itself runs on ../shared/data; its B90 over the pooled splits is
computed from sweep tables, which these tests write by hand.
"""

import argparse
import csv
import importlib.util
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location(
    "bench_operating_point", ROOT / "tests/benchmarks/bench_operating_point.py"
)
bench = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(bench)

COLUMNS = [
    "scene", "kind", "method", "budget", "status", "reason", "map_mb", "fixed_mb", "full_points",
    "compressed_points", "queries", "registered", "median_position_error", "median_rotation_error_deg",
    "recall", "median_time_ms",
]  # fmt: skip


def row(kind, method, budget, registered, queries, off=0, status="ok", map_mb=1.0):
    correct = registered - off
    return {
        "scene": "s", "kind": kind, "method": method, "budget": budget, "status": status,
        "reason": "" if status == "ok" else "compress: error: budget below the fixed bytes",
        "map_mb": map_mb, "fixed_mb": 0.004, "full_points": 10, "compressed_points": 40,
        "queries": queries, "registered": registered, "median_position_error": 0.01,
        "median_rotation_error_deg": 0.2, "recall": f"0.25m_2deg:0 0.5m_5deg:{correct / queries:.6f}",
        "median_time_ms": 3.0,
    }  # fmt: skip


def write_table(path: Path, rows) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_pooled_b90_counts_every_split_and_differs_from_one_split(tmp_path):
    # Split 0 (3 queries): hybrid reaches 90% at 0.5%. Split 1 (4 queries):
    # only at 1%. Pooled (7 queries, 90% = 6.3): 0.5% gives 3 + 2 = 5, 1%
    # gives 7, so the pooled B90 is 1%, not split 0's 0.5%.
    split0 = [
        row("reference", "active_search", "", 3, 3),
        row("sweep", "hybrid", "0.005", 3, 3, off=1),
        row("sweep", "hybrid", "0.01", 3, 3),
        row("sweep", "kcover", "0.005", 0, 3, status="failed"),
        row("sweep", "kcover", "0.01", 3, 3),
    ]
    split1 = [
        row("reference", "active_search", "", 4, 4, map_mb=3.0),
        row("sweep", "hybrid", "0.005", 2, 4),
        row("sweep", "hybrid", "0.01", 4, 4),
        row("sweep", "kcover", "0.005", 1, 4),
        row("sweep", "kcover", "0.01", 4, 4),
    ]
    tables = [
        write_table(tmp_path / f"split{k}" / "results/sweep/s/table.csv", rows)
        for k, rows in enumerate([split0, split1])
    ]
    per_split = [bench.table_rows(t) for t in tables]
    pooled = {(r["kind"], r["method"], r["budget"]): r for r in bench.pooled_rows(per_split)}
    reference = pooled[("reference", "active_search", "")]
    assert (reference["registered"], reference["queries"]) == ("7", "7")
    assert float(reference["map_mb"]) == 2.0  # averaged
    hybrid = pooled[("sweep", "hybrid", "0.005")]
    assert (hybrid["registered"], hybrid["off"]) == ("5", 1)
    # A variant that failed in one split is failed pooled (no partial counts).
    assert pooled[("sweep", "kcover", "0.005")]["status"] == "failed"

    sweep = [r for r in pooled.values() if r["kind"] == "sweep"]
    assert bench.b90(sweep, "hybrid", 7) == 0.01
    assert bench.b90(sweep, "kcover", 7) == 0.01
    one = [r for r in bench.pooled_rows(per_split[:1]) if r["kind"] == "sweep"]
    assert bench.b90(one, "hybrid", 3) == 0.005
    assert bench.split_b90s(["split0", "split1"], per_split) == ["split0 0.5% / 1%", "split1 1% / 1%"]


def test_set_parses_a_yaml_value_and_refuses_malformed_or_owned_keys():
    assert bench.config_override("localization.search_empty_words=false") == (
        "localization", "search_empty_words", False
    )  # fmt: skip
    assert bench.config_override("compression.budget=50KB") == ("compression", "budget", "50KB")
    assert bench.config_override("localization.ratio_test=0.8") == ("localization", "ratio_test", 0.8)
    for text in ["localization.ratio_test", "ratio_test=0.8", "=1", "a.b.c=1", "sweep.budgets=[0.1]"]:
        with pytest.raises(argparse.ArgumentTypeError):
            bench.config_override(text)


def test_timing_pass_flags_and_report_are_the_work_dirs_overrides(tmp_path):
    # The timing pass localizes again after the sweep: with --set it must run
    # what the sweep ran, so it reads the keys back from the work dir's config.
    assert bench.localization_flags(tmp_path) == []
    config = {
        "scenes": {},
        "localization": {"search_empty_words": False, "ratio_test": 0.8},
        "compression": {"budget": 0.01},
    }
    (tmp_path / "bench-config.yaml").write_text(yaml.safe_dump(config))
    assert bench.localization_flags(tmp_path) == [
        "--localization.ratio_test=0.8",
        "--localization.search_empty_words=false",
    ]
    # The report names every key that is not the default, the benchmark's own blocks apart.
    assert bench.workdir_overrides(tmp_path) == [
        "compression.budget=0.01",
        "localization.ratio_test=0.8",
        "localization.search_empty_words=false",
    ]
