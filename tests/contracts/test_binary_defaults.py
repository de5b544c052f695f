"""Every stage binary's own defaults agree with schemas/config.schema.yaml.

The rules build a plugin's flags from its `--print-defaults` (YAML
`{block: {key: default}}`, one `--block.key` flag each), and the schema's
`default:` is the value a run passes; so each printed key must be a schema key
with that same default, or a run and a binary started by hand would differ.
The stage binaries are those the rules run (`plugin("...")` in
workflow/rules/*.smk), so a new stage is checked without being listed here.
"""

import os
import re
import subprocess
from pathlib import Path

import pytest
import yaml

from conftest import ROOT

SCHEMA = yaml.safe_load((ROOT / "schemas" / "config.schema.yaml").read_text())
BIN_DIR = Path(os.environ.get("HYBRIDMAP_BIN_DIR", ROOT / "plugins" / "build" / "bin"))
STAGE_BINARIES = sorted(
    set(re.findall(r'\bplugin\("(\w+)"\)', "".join(p.read_text() for p in (ROOT / "workflow" / "rules").glob("*.smk"))))
)
# Blocks that belong to one binary entirely: it takes every key of the block.
OWNED_BLOCKS = {"compression": "compress", "localization": "localize"}


def print_defaults(tool: str) -> dict:
    binary = BIN_DIR / tool
    if not binary.exists():
        pytest.skip(f"{binary} not built")
    out = subprocess.run([str(binary), "--print-defaults"], capture_output=True, text=True, check=True).stdout
    return yaml.safe_load(out) or {}


def schema_defaults(block: str) -> dict:
    return {key: prop["default"] for key, prop in SCHEMA["properties"][block].get("properties", {}).items()}


def test_the_rules_run_the_expected_binaries():
    assert set(STAGE_BINARIES) >= {"average_descriptors", "train_vocabulary", "assign_words", "compress", "localize"}


@pytest.mark.parametrize("tool", STAGE_BINARIES)
def test_binary_defaults_match_schema(tool):
    printed = print_defaults(tool)
    assert printed, f"{tool} --print-defaults printed no keys"
    for block, keys in printed.items():
        assert block in SCHEMA["properties"], f"{tool}: no config block {block!r} in the schema"
        schema = schema_defaults(block)
        for key, value in keys.items():
            assert key in schema, f"{tool}: {block}.{key} is not in the schema"
            default = schema[key]
            assert value == default and isinstance(value, bool) == isinstance(default, bool), (
                f"{tool}: {block}.{key} defaults to {value!r}, the schema to {default!r}"
            )


@pytest.mark.parametrize("block, tool", sorted(OWNED_BLOCKS.items()))
def test_owned_block_is_complete(block, tool):
    assert set(print_defaults(tool)[block]) == set(schema_defaults(block))
