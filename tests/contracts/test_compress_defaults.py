"""The `compression:` config block: schema defaults agree with the native
`compress` binary's own defaults, and the schema rejects bad values."""

import copy
import os
import subprocess
from pathlib import Path

import jsonschema
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = yaml.safe_load((ROOT / "schemas" / "config.schema.yaml").read_text())
BIN_DIR = Path(os.environ.get("HYBRIDMAP_BIN_DIR", ROOT / "plugins" / "build" / "bin"))
BLOCK = SCHEMA["properties"]["compression"]


def schema_defaults() -> dict:
    return {key: prop["default"] for key, prop in BLOCK["properties"].items()}


def test_every_property_is_documented():
    assert BLOCK["additionalProperties"] is False
    for key, prop in BLOCK["properties"].items():
        assert "type" in prop and "default" in prop and "description" in prop, key


@pytest.mark.skipif(not (BIN_DIR / "compress").exists(), reason=f"{BIN_DIR}/compress not built")
def test_binary_defaults_match_schema():
    out = subprocess.run([str(BIN_DIR / "compress"), "--print-defaults"],
                         capture_output=True, text=True, check=True).stdout
    printed = yaml.safe_load(out)["compression"]
    assert printed == schema_defaults()


def config_with(**compression) -> dict:
    return {"scenes": {"s": {"images": "photos"}}, "compression": compression}


def test_schema_accepts_defaults_and_rejects_bad_values():
    validator = jsonschema.Draft202012Validator(SCHEMA)
    validator.validate(config_with(**schema_defaults()))
    for bad in ({"budget": 0}, {"budget": 1}, {"budget": 1.5}, {"cells_per_image": 0},
                {"K": 0}, {"beta": 0}, {"full_share": 0}, {"method": "fancy"},
                {"kcd_distance": 0}, {"unknown": 1}):
        with pytest.raises(jsonschema.ValidationError):
            validator.validate(config_with(**copy.deepcopy(bad)))
