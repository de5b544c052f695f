"""Rerun only what changed, asserted from Snakemake's own dry-run plan."""

import os
import re
import time

import pytest
from conftest import ROOT, run_workflow, tiny_config


def planned_jobs(workdir, config) -> dict[str, int]:
    result = run_workflow(workdir, config, "-n", "--quiet", "rules", config_name="plan-config.yaml")
    text = result.stdout + result.stderr
    if "Nothing to be done" in text:
        return {}
    table = text.split("Job stats:", 1)[1].split("Reasons:", 1)[0]
    jobs = dict(re.findall(r"^(\w+)\s+(\d+)$", table, flags=re.M))
    jobs.pop("total", None)
    jobs.pop("all", None)
    return {rule: int(count) for rule, count in jobs.items()}


@pytest.fixture()
def base_config():
    return tiny_config()


def test_unchanged_config_plans_nothing(tiny_workflow, base_config):
    assert planned_jobs(tiny_workflow, base_config) == {}


@pytest.mark.parametrize("key, value", [("budget", 0.3), ("beta", 5), ("cells_per_image", 9), ("method", "kcover")])
def test_compression_change_reruns_compression_and_dependents_only(tiny_workflow, base_config, key, value):
    base_config["compression"][key] = value
    assert planned_jobs(tiny_workflow, base_config) == {"compress": 1, "localize": 1, "evaluate": 1}


def test_localization_change_reruns_localization_and_evaluation_only(tiny_workflow, base_config):
    base_config["localization"] = {"ratio_test": 0.8}
    assert planned_jobs(tiny_workflow, base_config) == {"localize": 1, "evaluate": 1}


def test_evaluation_change_reruns_evaluation_only(tiny_workflow, base_config):
    base_config["evaluation"] = {"thresholds": [[0.1, 1.0]]}
    assert planned_jobs(tiny_workflow, base_config) == {"evaluate": 1}


def test_vocabulary_change_reruns_from_the_vocabulary_on(tiny_workflow, base_config):
    base_config["vocabulary"] = {"size": 150}
    assert planned_jobs(tiny_workflow, base_config) == {
        "train_shared_vocabulary": 1,
        "assign_words": 1,
        "compress": 1,
        "localize": 1,
        "evaluate": 1,
    }


def test_rebuilt_plugin_reruns_its_stage_and_dependents(tiny_workflow, base_config):
    # Plugin binaries are rule inputs: results made by an older build are redone.
    binary = ROOT / "plugins" / "build" / "bin" / "localize"
    before = binary.stat()
    try:
        os.utime(binary, (before.st_atime, time.time() + 5))
        assert planned_jobs(tiny_workflow, base_config) == {"localize": 1, "evaluate": 1}
    finally:
        os.utime(binary, ns=(before.st_atime_ns, before.st_mtime_ns))
