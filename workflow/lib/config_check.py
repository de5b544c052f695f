"""Readable config validation: one line per problem, naming the key.

Snakemake's own `validate` (which also fills in defaults) prints the whole
schema on failure; this check runs first so that a typo reads as
`config error at sfm.max_imge_size: ...`.
"""

from pathlib import Path

import jsonschema
import yaml

SCENE_KINDS = "`images`, `synthetic`, or `images` + `colmap_model` + `database`"


def _location(error: jsonschema.ValidationError) -> str:
    return ".".join(str(part) for part in error.absolute_path) or "<top level>"


def _describe(error: jsonschema.ValidationError) -> str:
    if error.validator == "oneOf" and len(error.absolute_path) == 2 and error.absolute_path[0] == "scenes":
        return f"a scene needs exactly one source: {SCENE_KINDS}"
    if error.validator == "additionalProperties":
        return error.message.replace(" were unexpected", " are not known keys").replace(
            " was unexpected", " is not a known key"
        )
    return error.message


def config_errors(config: dict, schema_path: Path) -> list[str]:
    with open(schema_path) as handle:
        schema = yaml.safe_load(handle)
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(config), key=lambda e: [str(p) for p in e.absolute_path])
    return [f"config error at {_location(e)}: {_describe(e)}" for e in errors]
