"""End to end: the tiny synthetic scene from photos to poses.txt and eval.json."""

import csv
import json

import pytest

from conftest import tiny_config
from text_formats import read_poses


@pytest.fixture(scope="module")
def tiny(tiny_workflow):
    return tiny_workflow / "results" / "tiny"


def test_queries_registered_with_small_errors(tiny):
    result = json.loads((tiny / "eval.json").read_text())
    extent = json.loads((tiny / "data" / "gt" / "scene.json").read_text())["extent"]
    assert result["queries"] == 3
    assert result["registered_fraction"] >= 0.9
    assert result["position_error"]["p50"] < 0.01 * extent
    assert result["rotation_error_deg"]["p50"] < 1.0
    assert (tiny / "eval.md").read_text().startswith("# Localization of scene `tiny`")


def test_outputs_follow_their_formats(tiny):
    poses = read_poses(tiny / "poses.txt")
    with open(tiny / "localization.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 3
    assert {row["name"] for row in rows if row["registered"] == "1"} == set(poses)
    for row in rows:
        assert int(row["features"]) > 100 and float(row["ms_total"]) > 0
        # Inliers via full points (unique matches) are among the inlier features.
        assert 0 <= int(row["unique_inliers"]) <= min(int(row["inliers"]), int(row["unique_matches"]))


def test_map_within_budget(tiny):
    result = json.loads((tiny / "eval.json").read_text())
    bytes_ = result["map_bytes"]
    assert bytes_["method"] == "hybrid"
    assert bytes_["total"] <= tiny_config()["compression"]["budget"] * bytes_["uncompressed"]
    assert bytes_["file"] <= bytes_["total"]
    assert bytes_["num_full_points"] > 0 and bytes_["num_compressed_points"] > 0
