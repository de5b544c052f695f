"""Defaults of every config block, read from schemas/config.schema.yaml.

The schema is the one place defaults live; CLI entries of the Python stages
use this module so that they agree with a Snakemake run.
"""

from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "schemas" / "config.schema.yaml"


@lru_cache(maxsize=1)
def load_schema() -> dict[str, Any]:
    with open(SCHEMA_PATH) as handle:
        return yaml.safe_load(handle)


def _defaults_of(node: dict[str, Any]) -> dict[str, Any]:
    return {key: prop["default"] for key, prop in node.get("properties", {}).items() if "default" in prop}


def block_defaults(block: str) -> dict[str, Any]:
    """Defaults of a top-level block (e.g. `sfm`) as a flat dict."""
    schema = load_schema()
    if block not in schema["properties"]:
        raise KeyError(f"{SCHEMA_PATH}: no config block {block!r}")
    return _defaults_of(schema["properties"][block])


def definition_defaults(name: str) -> dict[str, Any]:
    """Defaults of a schema definition (e.g. `synthetic`)."""
    return _defaults_of(load_schema()["definitions"][name])


def flag_text(value: Any) -> str:
    """A config value as a plugin's command line takes it (`--block.key=<text>`): YAML's
    booleans lower-case, as the plugins parse them; anything else as str() gives it."""
    return str(value).lower() if isinstance(value, bool) else str(value)
