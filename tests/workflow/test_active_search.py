"""Active Search localization (`localization.mode: active_search`, Sattler et
al., TPAMI 2017) end to end: the workflow on the tiny synthetic scene with an
uncompressed map (`compression.method: none`) registers the queries
accurately."""

import json
from pathlib import Path

import jsonschema
import pytest
import yaml

from conftest import TINY_SYNTHETIC, run_workflow

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = yaml.safe_load((ROOT / "schemas" / "config.schema.yaml").read_text())
BLOCK = SCHEMA["properties"]["localization"]["properties"]


def test_paper_values_are_the_active_search_defaults():
    d = {key: prop["default"] for key, prop in BLOCK.items()}
    assert "active_search" in BLOCK["mode"]["enum"]
    assert d["active_search_strategy"] == "combined"
    assert d["active_search_num_neighbors"] == 200  # N_3D
    assert d["active_search_ratio_test"] == 0.6
    assert (d["active_search_level_small"], d["active_search_level_large"]) == (2, 3)
    assert d["active_search_level_feature_threshold"] == 5000
    assert d["active_search_point_filter"] and d["active_search_ransac_prefilter"] and d["active_search_camera_sets"]
    assert d["active_search_camera_set_k"] == 10
    assert d["active_search_camera_set_max_angle"] == 60
    # Shared with VPS: N_t, R, the registration threshold and sqrt(10) px.
    assert (d["max_num_matches"], d["min_inlier_ratio"], d["min_num_inliers"]) == (100, 0.0, 12)
    assert abs(d["inlier_threshold"] - 10**0.5) < 1e-12


@pytest.mark.parametrize(
    "bad",
    [
        {"active_search_strategy": "sideways"},
        {"active_search_num_neighbors": -1},
        {"active_search_ratio_test": 0},
        {"active_search_level_small": 0},
        {"active_search_camera_set_max_angle": 200},
    ],
)
def test_schema_rejects_bad_active_search_values(bad):
    validator = jsonschema.Draft202012Validator(SCHEMA)
    validator.validate({"scenes": {"s": {"images": "photos"}}, "localization": {"mode": "active_search"}})
    with pytest.raises(jsonschema.ValidationError):
        validator.validate({"scenes": {"s": {"images": "photos"}}, "localization": bad})


def test_active_search_registers_tiny_scene(tmp_path):
    workdir = tmp_path / "active-search"
    config = {
        "scenes": {"tiny": {"synthetic": dict(TINY_SYNTHETIC)}},
        "sfm": {"max_image_size": 640},
        "compression": {"method": "none"},
        "localization": {"mode": "active_search"},
    }
    run_workflow(workdir, config, "results/tiny/eval.json")
    result = json.loads((workdir / "results/tiny/eval.json").read_text())
    extent = json.loads((workdir / "results/tiny/data/gt/scene.json").read_text())["extent"]
    assert result["registered_fraction"] >= 0.95, result
    assert result["position_error"]["p50"] < 0.01 * extent, (result["position_error"], extent)
    assert result["rotation_error_deg"]["p50"] < 1.0, result["rotation_error_deg"]
    log = (workdir / "logs/localize/tiny.log").read_text()
    assert "queries registered" in log
