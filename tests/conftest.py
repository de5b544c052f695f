"""Shared fixtures: the stage, helper and ops modules on sys.path, a Snakemake runner, and a
tiny synthetic scene run once per session through the whole workflow."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SNAKEFILE = ROOT / "Snakefile"
SHARED_DATA = ROOT.parent / "shared" / "data"
# Stage scripts, shared helpers and ops tools are imported by name; scripts
# run as subprocesses find the helpers through PYTHONPATH, as under Snakemake.
for _path in ("ops", "workflow/scripts", "workflow/lib", "python"):
    sys.path.insert(0, str(ROOT / _path))
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(ROOT / "workflow" / "lib"), os.environ.get("PYTHONPATH")) if p
)

# A few small images: enough for SfM to be well posed, fast enough for CI.
TINY_SYNTHETIC = {
    "num_mapping": 8,
    "num_queries": 3,
    "width": 400,
    "height": 300,
    "texture_size": 1024,
}


def run_workflow(
    workdir: Path, config: dict, *args: str, check: bool = True, config_name: str = "test-config.yaml"
) -> subprocess.CompletedProcess:
    """Runs the workflow in `workdir` with `config` written as a config file."""
    workdir.mkdir(parents=True, exist_ok=True)
    config_path = workdir / config_name
    config_path.write_text(yaml.safe_dump(config))
    command = [
        sys.executable,
        "-m",
        "snakemake",
        "-s",
        str(SNAKEFILE),
        "-d",
        str(workdir),
        "--configfile",
        str(config_path),
        "--cores",
        "2",
        *args,
    ]
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    if check and result.returncode != 0:
        pytest.fail(f"snakemake failed ({result.returncode}):\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}")
    return result


def read_logs(workdir: Path) -> str:
    return "\n".join(p.read_text(errors="replace") for p in sorted((workdir / "logs").rglob("*.log")))


@pytest.fixture(scope="session")
def tiny_workflow(tmp_path_factory) -> Path:
    """Working directory of one complete run on the tiny synthetic scene."""
    workdir = tmp_path_factory.mktemp("tiny-workflow")
    run_workflow(workdir, tiny_config())
    return workdir


def tiny_config(**blocks) -> dict:
    """Config of the tiny synthetic scene; `blocks` override whole config blocks."""
    config = {
        "scenes": {"tiny": {"synthetic": dict(TINY_SYNTHETIC)}},
        "sfm": {"max_image_size": 640},
        # The default vocabulary policy (shared, size rule: 250 words for the
        # ~1.7K points) and a small budget: 3% of the ~250 KB uncompressed map
        # is ~7.6 KB, of which ~4.8 KB is the fixed part (8 images), leaving
        # ~14 full + ~47 compressed points (words holding zero or one full
        # point). The default 1.5% is below this scene's fixed bytes (refused
        # by compress), 2% leaves room for one full point, 2.5% for 7 (it
        # registers 3/3 too, with no margin); 3% is the smallest with some.
        "compression": {"budget": 0.03},
    }
    config.update(blocks)
    return config


def requires_shared_data(scene: str):
    return pytest.mark.skipif(
        not (SHARED_DATA / scene / "images").is_dir(), reason=f"{SHARED_DATA / scene} not available"
    )
