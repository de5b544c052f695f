# Config validation, scene resolution and every input function.
import functools
import re
import shlex
import subprocess
import sys
from pathlib import Path

import yaml

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

# The one import path of the workflow's shared helpers (workflow/lib): for this
# file and, through PYTHONPATH, for every script and command a job runs.
WORKFLOW_LIB = os.path.join(workflow.basedir, "workflow", "lib")
sys.path.insert(0, WORKFLOW_LIB)
os.environ.update(PYTHONPATH=os.pathsep.join(p for p in (WORKFLOW_LIB, os.environ.get("PYTHONPATH")) if p))
import scene_sources as scenes
from config_check import config_errors, duplicate_key_errors
from config_defaults import definition_defaults, flag_text

SCHEMA = os.path.join(workflow.basedir, "schemas", "config.schema.yaml")
PLUGIN_BIN = os.path.join(workflow.basedir, "plugins", "build", "bin")

# The config files as written (Snakemake's loader keeps the last of duplicated keys), then the config.
_config_errors = duplicate_key_errors(workflow.configfiles) or config_errors(config, SCHEMA)
if _config_errors:
    raise WorkflowError("\n".join(_config_errors))
validate(config, SCHEMA)  # fills in the schema's defaults

SCENES = sorted(config["scenes"])

_unknown = sorted(set(config["vocabulary"]["train_scenes"]) - set(SCENES))
if _unknown:
    raise WorkflowError(f"config error at vocabulary.train_scenes: unknown scene(s) {', '.join(_unknown)}")
if config["vocabulary"]["policy"] == "per_scene" and config["vocabulary"]["train_scenes"]:
    raise WorkflowError(
        "config error at vocabulary.train_scenes: policy per_scene trains each scene on its own photos;"
        " train_scenes needs policy shared"
    )


def scenes_where(predicate):
    """Alternation regex of the scenes for which predicate(scene_config) holds
    (a regex that matches nothing when there are none)."""
    names = [s for s in SCENES if predicate(config["scenes"][s])]
    return "|".join(re.escape(s) for s in names) if names else "(?!x)x"


SYNTHETIC_SCENES = scenes_where(lambda s: "synthetic" in s)
SFM_SCENES = scenes_where(lambda s: "colmap_model" not in s)
IMPORTED_SCENES = scenes_where(lambda s: "colmap_model" in s)


wildcard_constraints:
    scene="|".join(re.escape(s) for s in SCENES),


# Scene sources (workflow/lib/scene_sources.py, shared with the nightly
# rebuild), for a scene of this config.


def scene_sources(scene):
    """Resolved data paths of a scene (str or None), relative to the working directory."""
    return scenes.scene_sources(scene, config["scenes"][scene])


def has_queries(scene):
    return scenes.has_queries(config["scenes"][scene])


def has_ground_truth(scene):
    return scenes.has_ground_truth(config["scenes"][scene])


def existing_inputs(scene, keys):
    """The scene's data paths that exist (or that a rule produces), as named
    inputs; missing ones are reported by the stage itself so that a bad scene
    fails alone instead of stopping the whole DAG."""
    sources = scene_sources(scene)
    synthetic = "synthetic" in config["scenes"][scene]
    inputs = {key: sources[key] for key in keys if sources.get(key) and (synthetic or os.path.exists(sources[key]))}
    # Photos as files, not their folder: Snakemake does not see a folder's
    # contents change, but it does see a new or modified file.
    for key in ("images", "queries"):
        if not synthetic and key in inputs and os.path.isdir(inputs[key]):
            inputs[key] = [os.path.join(inputs[key], name) for name in scenes.list_images(Path(inputs[key]))]
    return inputs


def sfm_inputs(wildcards):
    return existing_inputs(wildcards.scene, ["images", "queries", "intrinsics", "reference_poses"])


def query_inputs(wildcards):
    return existing_inputs(wildcards.scene, ["images", "queries", "intrinsics"])


def import_inputs(wildcards):
    return existing_inputs(wildcards.scene, ["colmap_model", "database", "reference_poses"])


def ground_truth_input(wildcards):
    """The scene's ground truth, as an input when it exists: a missing file is
    reported by the evaluation of that scene alone (params.ground_truth)."""
    return existing_inputs(wildcards.scene, ["ground_truth"])


def ground_truth_path(wildcards):
    return scene_sources(wildcards.scene)["ground_truth"]


def scene_targets(scene):
    targets = [f"results/{scene}/sfm/model", f"results/{scene}/scene.h5", f"results/{scene}/map.h5"]
    if has_queries(scene):
        targets += [f"results/{scene}/queries.h5", f"results/{scene}/poses.txt"]
    if has_ground_truth(scene):
        targets.append(f"results/{scene}/eval.json")
    return targets


def all_targets():
    """Every target of the default run: each scene's outputs, and the sweep's
    table, plots and map pictures when it is configured."""
    return [target for scene in SCENES for target in scene_targets(scene)] + sweep_targets()


# ---- native plugins -------------------------------------------------------


def plugin(tool):
    """Path of a plugin binary; a clear error when the plugins are not built."""
    path = os.path.join(PLUGIN_BIN, tool)
    if not os.access(path, os.X_OK):
        raise WorkflowError(f"plugin binary {path} not found: build the plugins with `make build`")
    return path


@functools.cache
def plugin_config_flags(tool):
    """{(block, key): flag} of a plugin, read from its own --print-defaults
    (YAML {block: {key: default}}), so that the binary is the one place that
    says which config keys it takes; the flag of a key is --block.key."""
    text = subprocess.run([plugin(tool), "--print-defaults"], capture_output=True, text=True, check=True).stdout
    defaults = yaml.safe_load(text) or {}
    return {(block, key): f"--{block}.{key}" for block, keys in defaults.items() for key in keys}


def plugin_flags(tool, overrides=None):
    """Command-line flags of `tool` for the current config (validated, so
    every key has its schema default), with per-job `overrides`."""
    overrides = overrides or {}
    args = []
    for (block, key), flag in sorted(plugin_config_flags(tool).items(), key=lambda item: item[1]):
        value = overrides.get((block, key), config[block].get(key))
        if value is None:
            continue
        args.append(f"{flag}={shlex.quote(flag_text(value))}")
    return " ".join(args)


# One command line per plugin: a shell template over the job's named inputs
# and outputs, `params.flags` (plugin_flags) and `threads`. The stage rules run
# it with their log, the sweep and ablation rules through sweep_variant.py, the
# reference rows with other flags; a new option or file is added here once.
# Every path is shell-quoted (`:q`, shlex.quote): a checkout, working directory,
# scene name or config path with spaces, quotes, `$()` or backticks reaches the
# binary as one argument and is never run (README, bad input). `params.*`
# fragments (flags, --vocabulary, --points-basis) are quoted where they are built.
_PLUGIN_COMMANDS = {
    "average_descriptors": "{input.binary:q} --input {input.scene:q} --output {output.descriptors:q}"
    " {params.vocabulary} {params.flags} --threads {threads}",
    "train_vocabulary": "{input.binary:q} --input {input.scenes:q} --output {output.vocabulary:q}"
    " --previous {params.previous:q} {params.flags} --threads {threads}",
    "assign_words": "{input.binary:q} --input {input.descriptors:q} --vocabulary {input.vocabulary:q}"
    " --output {output.words:q} {params.flags} --threads {threads}",
    "compress": "{input.binary:q} --scene {input.scene:q} --descriptors {input.descriptors:q}"
    " --words {input.words:q} --vocabulary {input.vocabulary:q} --output {output.map:q} {params.flags}",
    "localize": "{input.binary:q} --map {input.map:q} --queries {input.queries:q} --vocabulary {input.vocabulary:q}"
    " --poses {output.poses:q} --csv {output.csv:q} {params.flags} --threads {threads}",
}


def plugin_command(tool):
    """The command line of plugin `tool` (a shell template, see above)."""
    return _PLUGIN_COMMANDS[tool]


def quoted_option(flag, path):
    """`flag path` as a shell fragment for a params.* value (path quoted)."""
    return f"{flag} {shlex.quote(str(path))}"


def logged(command):
    """`command` with its output and errors going to the job's log."""
    return f"{command} > {{log:q}} 2>&1"


def sweep_step_command(tool, step_options):
    """The command line of plugin `tool` run as a failure-tolerant sweep step
    (workflow/scripts/sweep_variant.py: status JSON, log, placeholder outputs)."""
    return (
        f"{{params.python:q}} {{params.script:q}} run --stage {tool} --status {{output.status:q}} --log {{log:q}}"
        f" {step_options} -- {plugin_command(tool)}"
    )


# ---- vocabulary, maps, localization ---------------------------------------


SHARED_VOCABULARY = "results/_shared/vocabulary.h5"


def previous_vocabulary(vocabulary):
    """The copy train_vocabulary keeps of `vocabulary` between runs, to keep
    it instead of retraining (vocabulary.retrain_growth)."""
    return str(Path(vocabulary).with_suffix(".previous.h5"))


# The vocabulary policy, decided here only (schemas/config.schema.yaml
# vocabulary.policy): which file each scene uses, which scenes train the shared
# one, and how many scenes share a file (eval.json device_bytes counts 1/N).


def vocabulary_file(scene):
    """The vocabulary of `scene`: a given file (vocabulary.path), the shared
    one (policy shared, default) or the scene's own (policy per_scene)."""
    vocabulary = config["vocabulary"]
    if vocabulary.get("path"):
        return vocabulary["path"]
    if vocabulary["policy"] == "shared":
        return SHARED_VOCABULARY
    return f"results/{scene}/vocabulary.h5"


def shared_vocabulary_scenes():
    """Scenes whose photos train the shared vocabulary: vocabulary.train_scenes,
    or every scene of the config."""
    return list(config["vocabulary"]["train_scenes"]) or SCENES


def vocabulary_users(scene):
    """N, the scenes of the config using the vocabulary file of `scene`."""
    own = vocabulary_file(scene)
    return sum(1 for other in SCENES if vocabulary_file(other) == own)


def descriptor_inputs(wildcards):
    inputs = {"scene": f"results/{wildcards.scene}/scene.h5"}
    if config["descriptors"]["mode"] == "integer_mean_per_word":
        inputs["vocabulary"] = vocabulary_file(wildcards.scene)
    return inputs


# ---- sweeps, reference rows, ablation (workflow/rules/sweep.smk) ----------


def budget_label(budget):
    """A budget as it appears in paths: 0.015 -> "0.015" (shortest %g form)."""
    return f"{float(budget):g}"


def reference_mode():
    """localization.mode of the uncompressed reference row (sweep.reference_mode,
    by default active_search)."""
    return config["sweep"].get("reference_mode") or "active_search"


def variant_overrides(wildcards):
    """plugin_flags overrides of a sweep or ablation variant, from its wildcards."""
    names = wildcards.keys()
    overrides = {
        ("compression", "method"): wildcards.method if "method" in names else "hybrid",
        ("compression", "budget"): float(wildcards.budget),
    }
    if "grid" in names and wildcards.grid == "nogrid":
        overrides[("compression", "cells_per_image")] = 1
    if "ransac" in names:
        overrides[("localization", "multi_matches")] = wildcards.ransac == "mr"
    return overrides


def sweep_scenes():
    """Scenes the sweep runs on: with queries and ground truth, when sweep.methods is set."""
    if not config["sweep"]["methods"]:
        return []
    return [scene for scene in SCENES if has_ground_truth(scene)]


def sweep_eval_files(scene):
    """Every eval.json the sweep table of `scene` reads."""
    sweep = config["sweep"]
    files = []
    if scene in sweep_scenes():
        files += [
            f"results/{scene}/sweep/{method}/{budget_label(budget)}/eval.json"
            for method in sweep["methods"]
            for budget in sweep["budgets"]
        ]
        if sweep["references"]:
            files += [f"results/{scene}/reference/{ref}/eval.json" for ref in ("active_search", "exhaustive")]
        if sweep["ablation_budget"] is not None:
            b = budget_label(sweep["ablation_budget"])
            files += [
                f"results/{scene}/ablation/{b}/{grid}/{ransac}/eval.json"
                for grid in ("grid", "nogrid")
                for ransac in ("mr", "nomr")
            ]
    return files


def sweep_targets():
    """Table, plots and map pictures of the sweep (nothing when it is not configured)."""
    scenes = sweep_scenes()
    if not scenes:
        return []
    sweep = config["sweep"]
    targets = []
    for scene in scenes:
        targets += [f"results/sweep/{scene}/table.{ext}" for ext in ("csv", "md", "html")]
        targets += [
            f"results/sweep/{scene}/registered_vs_size.png",
            f"results/sweep/{scene}/position_error_vs_size.png",
        ]
        if sweep["ablation_budget"] is not None:
            targets.append(f"results/sweep/{scene}/ablation.png")
        if sweep["picture_budget"] is not None:
            targets.append(f"results/sweep/{scene}/map.png")
    return targets


def sweep_compress_inputs(wildcards):
    """Inputs of a sweep / ablation map; with sweep.budget_basis `points` also
    the method-none map, whose fixed and uncompressed bytes convert the budget."""
    scene = wildcards.scene
    inputs = {
        "scene": f"results/{scene}/scene.h5",
        "descriptors": f"results/{scene}/descriptors.h5",
        "words": f"results/{scene}/words.h5",
        "vocabulary": vocabulary_file(scene),
    }
    if config["sweep"]["budget_basis"] == "points":
        inputs["reference"] = f"results/{scene}/reference/map.h5"
    return inputs


def uncompressed_map_flags():
    """compress flags of the reference map: method none ignores every other
    compression key, so none is passed (a budget change must not rebuild it)."""
    overrides = {key: None for key in plugin_config_flags("compress") if key[0] == "compression"}
    overrides[("compression", "method")] = "none"
    return plugin_flags("compress", overrides)


def render_minutes(wildcards):
    """Run-time bound of render_synthetic: 10 min, plus 4 s per million rays
    (6x the measured 0.67 s of CPU, 1.4x the wall time measured at a load
    of 12 on 2 cores; README, Synthetic scenes), whatever the threads."""
    options = {**definition_defaults("synthetic"), **config["scenes"][wildcards.scene]["synthetic"]}
    photos = options["num_mapping"] + options["num_queries"]
    rays = photos * options["width"] * options["height"] * options["supersampling"] ** 2
    return 10 + int(4.0 * rays / 1e6 / 60)
