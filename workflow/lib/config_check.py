"""Readable config validation: one line per problem, naming the key.

Snakemake's own `validate` (which also fills in defaults) prints the whole
schema on failure; this check runs first so that a typo reads as
`config error at sfm.max_imge_size: ...`. It is also stricter than JSON
Schema where a value would pass the schema and fail after SfM has run: an
`integer` key takes only integers (JSON Schema accepts 100.0), integers are
32-bit (what the stage binaries and COLMAP read), and keys that need another
key are checked together. `duplicate_key_errors` finds duplicated keys in the
config files themselves (YAML silently keeps the last one).
"""

import os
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


# Integers of the config are C++ `int` in the stage binaries and COLMAP.
INT_MIN, INT_MAX = -(2**31), 2**31 - 1


def _is_integer(checker, instance) -> bool:
    """Only a true integer, not 100.0 (which JSON Schema counts as one)."""
    return isinstance(instance, int) and not isinstance(instance, bool)


def _int_range(validator, is_integer, instance, schema):
    if is_integer and _is_integer(None, instance) and not INT_MIN <= instance <= INT_MAX:
        yield jsonschema.ValidationError(f"{instance} is out of range (integers are 32-bit: at most {INT_MAX})")


def _strict_validator(schema: dict):
    base = jsonschema.Draft202012Validator
    checker = base.TYPE_CHECKER.redefine("integer", _is_integer)

    def type_and_range(validator, types, instance, schema):
        yield from base.VALIDATORS["type"](validator, types, instance, schema)
        integer = types == "integer" or (isinstance(types, list) and "integer" in types)
        yield from _int_range(validator, integer, instance, schema)

    strict = jsonschema.validators.extend(base, {"type": type_and_range}, type_checker=checker)
    return strict(schema)


def _cross_key_errors(config: dict) -> list[str]:
    """Keys that need another key (checked once the schema passed)."""
    errors = []
    sfm = config.get("sfm") or {}
    if sfm.get("matcher") == "vocab_tree":
        path = sfm.get("vocab_tree_path")
        if not path:
            errors.append("config error at sfm.vocab_tree_path: required by sfm.matcher vocab_tree")
        elif not os.path.isfile(path):
            errors.append(
                f"config error at sfm.vocab_tree_path: {path} is not a file (needed by sfm.matcher vocab_tree)"
            )
    return errors


def config_errors(config: dict, schema_path: Path) -> list[str]:
    with open(schema_path) as handle:
        schema = yaml.safe_load(handle)
    validator = _strict_validator(schema)
    errors = sorted(validator.iter_errors(config), key=lambda e: [str(p) for p in e.absolute_path])
    messages = [f"config error at {_location(e)}: {_describe(e)}" for e in errors]
    return messages or _cross_key_errors(config)


def duplicate_key_errors(paths) -> list[str]:
    """A duplicated key in a YAML (or JSON) config file, at any depth, with
    its line and that of the first occurrence; YAML loaders keep only the last."""
    errors = []
    for path in paths:
        try:
            root = yaml.compose(Path(path).read_text(encoding="utf-8"), Loader=yaml.SafeLoader)
        except (OSError, UnicodeDecodeError, yaml.YAMLError):
            continue  # Snakemake's own loader reports unreadable files
        stack = [(root, "")]
        while stack:
            node, prefix = stack.pop()
            if isinstance(node, yaml.SequenceNode):
                stack.extend((item, prefix) for item in node.value)
            if not isinstance(node, yaml.MappingNode):
                continue
            first_line = {}
            for key_node, value_node in node.value:
                key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
                line = key_node.start_mark.line + 1
                if key is not None and key != "<<":
                    if key in first_line:
                        errors.append(
                            f"config error in {path}:{line}: duplicate key {prefix}{key} (first at line "
                            f"{first_line[key]}; YAML would silently keep only the last)"
                        )
                    first_line.setdefault(key, line)
                stack.append((value_node, f"{prefix}{key}."))
    return errors
