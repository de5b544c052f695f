"""The `compression:` and `localization:` config blocks of
schemas/config.schema.yaml: every key documented with a type and a default,
the papers' values as defaults, bad values rejected. (That the binaries' own
defaults agree is test_binary_defaults.py.)"""

import copy

import jsonschema
import pytest
import yaml

from conftest import ROOT

SCHEMA = yaml.safe_load((ROOT / "schemas" / "config.schema.yaml").read_text())


def schema_defaults(block: str) -> dict:
    return {key: prop["default"] for key, prop in SCHEMA["properties"][block].get("properties", {}).items()}


def config_with(block: str, **values) -> dict:
    return {"scenes": {"s": {"images": "photos"}}, block: values}


@pytest.mark.parametrize("block", ["compression", "localization"])
def test_every_property_is_documented(block):
    node = SCHEMA["properties"][block]
    assert node["additionalProperties"] is False
    for key, prop in node["properties"].items():
        assert "type" in prop and "default" in prop and "description" in prop, key


def test_paper_values_are_the_localization_defaults():
    d = schema_defaults("localization")
    assert d["mode"] == "hybrid"
    assert d["ratio_test"] == 0.7  # tau, Sattler et al. 2017
    assert d["max_num_matches"] == 100  # N_t
    assert d["min_inlier_ratio"] == 0.0  # R: the bound follows the best hypothesis (issue #13)
    assert d["min_num_inliers"] == 12
    assert abs(d["inlier_threshold"] - 10**0.5) < 1e-12


# Values the schema must reject, and non-default values it must accept, per block.
BAD_VALUES = {
    "compression": [
        {"budget": 0},
        {"budget": 1},
        {"budget": 1.5},
        {"cells_per_image": 0},
        {"K": 0},
        {"beta": 0},
        {"full_share": 0},
        {"method": "fancy"},
        {"kcd_distance": 0},
        {"unknown": 1},
    ],
    "localization": [
        {"ratio_test": 0},
        {"ratio_test": 1.5},
        {"mode": "fancy"},
        {"min_inlier_ratio": 2},
        {"inlier_threshold": 0},
        {"max_ransac_iterations": 0},
        {"refine_loss": "l1"},
        {"p4pf_focal_samples": 1},
        {"unknown": 1},
    ],
}
GOOD_VALUES = {"compression": [], "localization": [{"max_num_matches": 0}]}  # N_t = infinity


@pytest.mark.parametrize("block", sorted(BAD_VALUES))
def test_schema_accepts_defaults_and_rejects_bad_values(block):
    validator = jsonschema.Draft202012Validator(SCHEMA)
    validator.validate(config_with(block, **schema_defaults(block)))
    for good in GOOD_VALUES[block]:
        validator.validate(config_with(block, **good))
    for bad in BAD_VALUES[block]:
        with pytest.raises(jsonschema.ValidationError):
            validator.validate(config_with(block, **copy.deepcopy(bad)))
