"""The `localization:` config block: schema defaults agree with the native
`localize` binary's own defaults (and its word-assignment keys with the
`vocabulary:` block), and the schema rejects bad values."""

import copy
import os
import subprocess
from pathlib import Path

import jsonschema
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = yaml.safe_load((ROOT / "schemas" / "config.schema.yaml").read_text())
BIN_DIR = Path(os.environ.get("HYBRIDMAP_BIN_DIR", ROOT / "plugins" / "build" / "bin"))
BLOCK = SCHEMA["properties"]["localization"]


def schema_defaults(block: dict) -> dict:
    return {key: prop["default"] for key, prop in block.get("properties", {}).items()}


def test_every_property_is_documented():
    assert BLOCK["additionalProperties"] is False
    for key, prop in BLOCK["properties"].items():
        assert "type" in prop and "default" in prop and "description" in prop, key


def test_paper_values_are_the_defaults():
    d = schema_defaults(BLOCK)
    assert d["mode"] == "hybrid"
    assert d["ratio_test"] == 0.7  # tau, Sattler et al. 2017
    assert d["max_num_matches"] == 100  # N_t
    assert d["min_inlier_ratio"] == 0.0  # R: the bound follows the best hypothesis (issue #13)
    assert d["min_num_inliers"] == 12
    assert abs(d["inlier_threshold"] - 10 ** 0.5) < 1e-12


@pytest.mark.skipif(not (BIN_DIR / "localize").exists(), reason=f"{BIN_DIR}/localize not built")
def test_binary_defaults_match_schema():
    out = subprocess.run([str(BIN_DIR / "localize"), "--print-defaults"],
                         capture_output=True, text=True, check=True).stdout
    printed = yaml.safe_load(out)
    assert printed["localization"] == schema_defaults(BLOCK)
    vocabulary = schema_defaults(SCHEMA["properties"]["vocabulary"])
    for key, value in printed.get("vocabulary", {}).items():
        if key in vocabulary:
            assert value == vocabulary[key], key


def config_with(**localization) -> dict:
    return {"scenes": {"s": {"images": "photos"}}, "localization": localization}


def test_schema_accepts_defaults_and_rejects_bad_values():
    validator = jsonschema.Draft202012Validator(SCHEMA)
    validator.validate(config_with(**schema_defaults(BLOCK)))
    validator.validate(config_with(max_num_matches=0))  # N_t = infinity
    for bad in ({"ratio_test": 0}, {"ratio_test": 1.5}, {"mode": "fancy"}, {"min_inlier_ratio": 2},
                {"inlier_threshold": 0}, {"max_ransac_iterations": 0}, {"max_failed_draws": 0},
                {"refine_loss": "l1"}, {"p4pf_focal_samples": 1}, {"unknown": 1}):
        with pytest.raises(jsonschema.ValidationError):
            validator.validate(config_with(**copy.deepcopy(bad)))
