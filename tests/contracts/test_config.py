"""Config handling: the embedded default, defaults from the schema, the DAG."""

import dataclasses
import subprocess
import sys

from conftest import ROOT, SNAKEFILE
from config_defaults import block_defaults, definition_defaults
from render_synthetic import SyntheticOptions
from run_sfm import SfmOptions


def dry_run(workdir, *args):
    command = [sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), "-d", str(workdir), "--cores", "1", "-n", *args]
    return subprocess.run(command, capture_output=True, text=True)


def test_embedded_default_runs_from_any_directory(tmp_path):
    result = dry_run(tmp_path)
    assert result.returncode == 0, result.stderr
    plan = result.stdout + result.stderr
    for rule in ("render_synthetic", "sfm", "export_scene", "extract_query_features"):
        assert f"rule {rule}:" in plan, rule
    assert "results/synthetic/scene.h5" in plan


def test_python_option_defaults_match_schema():
    assert {f.name: f.default for f in dataclasses.fields(SyntheticOptions)} == definition_defaults("synthetic")
    assert set(f.name for f in dataclasses.fields(SfmOptions)) == set(block_defaults("sfm"))


def test_default_config_is_valid():
    from config_check import config_errors
    import yaml

    config = yaml.safe_load((ROOT / "config.yaml").read_text())
    assert config_errors(config, ROOT / "schemas" / "config.schema.yaml") == []
