"""Nightly rebuild (ops/nightly_rebuild.py) on a stand-in
Snakefile whose rules sleep and write fake maps, so that the real pipeline is
not needed: per-scene failure, publishing, refusal, the lock, kill -9."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import map_stub
import nightly_rebuild
import publish_map
from map_stub import stub_content

SCRIPT = Path(nightly_rebuild.__file__)
# The stand-in map rule writes a valid empty map.h5 carrying the photos' bytes.
os.environ["MAP_STUB"] = map_stub.__file__
os.environ["MAP_STUB_PYTHON"] = sys.executable

# A map rule that writes part of its output, sleeps NIGHTLY_TEST_SLEEP seconds
# (a stage in progress), then writes the whole map; eval.json copies the
# scene's fake figures.
STAND_IN_SNAKEFILE = """
rule map:
    input:
        images="data/{scene}/images",
    output:
        map="results/{scene}/map.h5",
    log:
        "logs/map/{scene}.log",
    shell:
        "if [ -e data/{wildcards.scene}/broken ]; then "
        "echo '03:15:00 ERROR scene {wildcards.scene}: no model' > {log}; exit 1; fi; "
        "echo partial > {output.map}; touch results/{wildcards.scene}.started; "
        "sleep ${{NIGHTLY_TEST_SLEEP:-0}}; cat {input.images}/* | $MAP_STUB_PYTHON $MAP_STUB {output.map}"


rule evaluate:
    input:
        map="results/{scene}/map.h5",
        figures="data/{scene}/eval.json",
    output:
        "results/{scene}/eval.json",
    shell:
        "cp {input.figures} {output}"
"""


def write_scene(workdir: Path, scene: str, content: str, registered: float | None = 0.9) -> None:
    images = workdir / "data" / scene / "images"
    images.mkdir(parents=True, exist_ok=True)
    (images / "0001.jpg").write_text(content)
    os.utime(images)  # the rule's input is the folder: mark it changed
    if registered is not None:
        figures = {"registered_fraction": registered, "recall": {"0.25m_2deg": registered - 0.1}}
        (workdir / "data" / scene / "eval.json").write_text(json.dumps(figures))


@pytest.fixture
def workdir(tmp_path) -> Path:
    (tmp_path / "Snakefile").write_text(STAND_IN_SNAKEFILE)
    write_scene(tmp_path, "alpha", "alpha v1")
    write_scene(tmp_path, "beta", "beta v1", registered=None)
    config = {
        "scenes": {
            "alpha": {"images": "data/alpha/images", "queries": "q.txt", "ground_truth": "gt.txt"},
            "beta": {"images": "data/beta/images"},
        },
        "publish": {"keep": 2},
    }
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    return tmp_path


def nightly_command(workdir: Path, *args: str) -> list[str]:
    return [
        sys.executable, str(SCRIPT), "--configfile", str(workdir / "config.yaml"),
        "--snakefile", str(workdir / "Snakefile"), "--directory", str(workdir), "--cores", "1", *args,
    ]  # fmt: skip


def run_nightly(workdir: Path, *args: str, sleep: int = 0) -> subprocess.CompletedProcess:
    env = {**os.environ, "NIGHTLY_TEST_SLEEP": str(sleep)}
    return subprocess.run(nightly_command(workdir, *args), capture_output=True, text=True, env=env, timeout=300)


def start_nightly(workdir: Path, *args: str, sleep: int) -> subprocess.Popen:
    """A nightly rebuild in its own process group (as cron or systemd starts it)."""
    env = {**os.environ, "NIGHTLY_TEST_SLEEP": str(sleep)}
    return subprocess.Popen(
        nightly_command(workdir, *args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        start_new_session=True,
    )  # fmt: skip


def wait_for(path: Path, process: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.1)


def current(workdir: Path, scene: str) -> str:
    return os.readlink(workdir / "maps" / scene / "current")


def summary_row(stdout: str, scene: str) -> str:
    return next(line for line in stdout.splitlines() if line.split()[:1] == [scene])


def test_rebuild_publish_and_summary(workdir):
    config = yaml.safe_load((workdir / "config.yaml").read_text())
    config["scenes"]["gone"] = {"images": "data/gone/images"}  # a missing scene folder
    (workdir / "config.yaml").write_text(yaml.safe_dump(config))

    first = run_nightly(workdir)
    assert first.returncode == 1, first.stderr  # one scene failed
    alpha, beta, gone = (summary_row(first.stdout, s) for s in ("alpha", "beta", "gone"))
    assert (
        "rebuilt (2 jobs)" in alpha
        and nightly_rebuild.human_bytes((workdir / "results" / "alpha" / "map.h5").stat().st_size) in alpha
        and "0.900" in alpha
        and "new 2" in alpha
    )
    assert "rebuilt (1 job)" in beta and " - " in beta
    assert "FAILED" in gone and "nothing published yet" in gone
    assert "gone: MissingInputException" in first.stdout and "data/gone/images" in first.stdout
    assert "alpha recall: 0.25m_2deg 0.800" in first.stdout
    assert "3 scenes: 2 rebuilt, 0 unchanged, 1 failed; 2 published, 0 refused" in first.stdout
    assert stub_content(workdir / "maps" / "alpha" / "current") == b"alpha v1"
    assert stub_content(workdir / "maps" / "beta" / "current") == b"beta v1"
    version = current(workdir, "alpha")
    sidecar = json.loads((workdir / "maps" / "alpha" / version.replace(".h5", ".json")).read_text())
    assert sidecar["eval"]["registered_fraction"] == 0.9
    summaries = list((workdir / "logs" / "nightly").glob("*/summary.txt"))
    assert len(summaries) == 1 and summaries[0].read_text().strip() == first.stdout.strip()
    assert (summaries[0].parent / "gone.log").read_text().count("MissingInputException") >= 1

    second = run_nightly(workdir, "--scene", "alpha", "--scene", "beta")
    assert second.returncode == 0, second.stdout + second.stderr
    assert "unchanged" in summary_row(second.stdout, "alpha")
    assert "same checksum" in summary_row(second.stdout, "alpha")
    assert current(workdir, "alpha") == version


def test_worse_rebuild_keeps_the_published_map(workdir):
    assert run_nightly(workdir, "--scene", "alpha").returncode == 0
    good = current(workdir, "alpha")
    write_scene(workdir, "alpha", "alpha v2 worse", registered=0.6)
    worse = run_nightly(workdir, "--scene", "alpha")
    assert worse.returncode == 1
    row = summary_row(worse.stdout, "alpha")
    assert "rebuilt" in row and "0.600" in row and "refused: registered fraction 0.600" in row
    assert "1 refused" in worse.stdout
    assert current(workdir, "alpha") == good
    assert stub_content(workdir / "maps" / "alpha" / "current") == b"alpha v1"

    # A failed rebuild: the published map stays.
    write_scene(workdir, "alpha", "alpha v3 broken")
    (workdir / "data" / "alpha" / "broken").touch()
    failed = run_nightly(workdir, "--scene", "alpha")
    assert failed.returncode == 1
    row = summary_row(failed.stdout, "alpha")
    assert "FAILED" in row and f"kept {good.removesuffix('.h5')}" in row
    assert "scene alpha: no model (log logs/map/alpha.log)" in failed.stdout  # the stage's own message
    assert current(workdir, "alpha") == good
    (workdir / "data" / "alpha" / "broken").unlink()

    write_scene(workdir, "alpha", "alpha v3 better", registered=0.95)
    better = run_nightly(workdir, "--scene", "alpha")
    assert better.returncode == 0, better.stdout
    assert stub_content(workdir / "maps" / "alpha" / "current") == b"alpha v3 better"


def test_two_rebuilds_never_overlap(workdir):
    first = start_nightly(workdir, "--scene", "alpha", sleep=4)
    try:
        wait_for(workdir / "results" / "alpha.started", first)
        second = run_nightly(workdir)
        assert second.returncode == nightly_rebuild.EXIT_LOCKED
        assert "another nightly rebuild holds" in second.stderr and f"pid {first.pid}" in second.stderr
        assert not (workdir / "results" / "beta").exists()  # the second one built nothing
    finally:
        stdout, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stdout + stderr
    # Released with the first process: the next rebuild runs.
    assert run_nightly(workdir, "--scene", "beta").returncode == 0


def test_kill_9_mid_stage_leaves_the_published_map_and_next_run_completes(workdir):
    assert run_nightly(workdir, "--scene", "alpha").returncode == 0
    published = current(workdir, "alpha")
    (workdir / "results" / "alpha.started").unlink()
    write_scene(workdir, "alpha", "alpha v2")

    victim = start_nightly(workdir, "--scene", "alpha", sleep=60)
    wait_for(workdir / "results" / "alpha.started", victim)
    os.killpg(victim.pid, signal.SIGKILL)
    victim.communicate(timeout=30)
    assert victim.returncode == -signal.SIGKILL
    # Half-written output in results/, the published map untouched.
    assert (workdir / "results" / "alpha" / "map.h5").read_text().strip() == "partial"
    assert current(workdir, "alpha") == published
    assert stub_content(workdir / "maps" / "alpha" / "current") == b"alpha v1"
    assert publish_map.verify(workdir / "maps") == []

    rerun = run_nightly(workdir, "--scene", "alpha")
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert "rebuilt" in summary_row(rerun.stdout, "alpha")
    # Snakemake's own lock, left by the killed run, was removed (we hold the nightly lock).
    log = sorted((workdir / "logs" / "nightly").glob("*/alpha.log"))[-1].read_text()
    assert "[nightly_rebuild] stale Snakemake lock" in log
    assert stub_content(workdir / "maps" / "alpha" / "current") == b"alpha v2"
    assert current(workdir, "alpha") != published


def test_helpers():
    output = "Building DAG\nFinished jobid: 1 (Rule: map)\nFinished jobid: 0 (Rule: evaluate)\n"
    assert nightly_rebuild.rules_that_ran(output) == ["map", "evaluate"]
    assert nightly_rebuild.has_ground_truth({"synthetic": {}})  # 4 queries by default
    assert not nightly_rebuild.has_ground_truth({"synthetic": {"num_queries": 0}})
    assert not nightly_rebuild.has_ground_truth({"images": "x", "ground_truth": "gt.txt"})
    assert nightly_rebuild.human_bytes(3 * 1024 * 1024) == "3.0 MiB"
    assert nightly_rebuild.human_duration(3725) == "1h02m"


def test_snakemake_command():
    options = nightly_rebuild.NightlyOptions(configfile=Path("c.yaml"), workdir=Path("/w"))
    command = nightly_rebuild.snakemake_command(options, ["results/a/map.h5"], Path("/w/c.yaml"))
    assert command[2:4] == ["snakemake", "results/a/map.h5"]
    assert "--rerun-incomplete" in command and "--keep-going" in command
    assert command[command.index("--cores") + 1] == "2"
    on_cluster = nightly_rebuild.NightlyOptions(
        configfile=Path("c.yaml"), snakemake_args=("--profile", "profiles/slurm")
    )
    command = nightly_rebuild.snakemake_command(on_cluster, ["t"], Path("c.yaml"))
    assert "--cores" not in command and command[-2:] == ["--profile", "profiles/slurm"]


def test_nightly_never_unlocks_a_live_manual_run(workdir):
    """Issue #14 case 10: a manual Snakemake run holds the working directory's
    lock; the nightly must leave it alone (no --unlock, no parallel run) and
    report the scene, naming the live run."""
    write_scene(workdir, "alpha", "alpha manual")
    manual = subprocess.Popen(
        [sys.executable, "-m", "snakemake", "-s", str(workdir / "Snakefile"), "-d", str(workdir), "--cores", "1",
         "results/alpha/map.h5"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env={**os.environ, "NIGHTLY_TEST_SLEEP": "30"},
    )  # fmt: skip
    try:
        wait_for(workdir / "results" / "alpha.started", manual)
        nightly = run_nightly(workdir, "--scene", "alpha")
    finally:
        output, _ = manual.communicate(timeout=120)
    assert manual.returncode == 0, output
    assert stub_content(workdir / "results" / "alpha" / "map.h5") == b"alpha manual"
    assert nightly.returncode == 1
    row = [line for line in nightly.stdout.splitlines() if line.strip().startswith("alpha:")]
    assert row and f"locked by a running Snakemake (pid {manual.pid}" in row[0], nightly.stdout
    log = sorted((workdir / "logs" / "nightly").glob("*/alpha.log"))[-1].read_text()
    assert "stale Snakemake lock" not in log and "not unlocking" in log


def test_live_snakemake_runs_sees_only_main_processes_on_the_workdir(tmp_path):
    assert nightly_rebuild.is_snakemake(["/v/bin/python", "-m", "snakemake", "-d", "w"])
    assert nightly_rebuild.is_snakemake(["/v/bin/python3", "/v/bin/snakemake", "--cores", "1"])
    assert not nightly_rebuild.is_snakemake(["/v/bin/python", "-m", "snakemake", "--mode", "subprocess"])
    assert not nightly_rebuild.is_snakemake(["/v/bin/python", "-m", "snakemake", "--unlock"])
    assert not nightly_rebuild.is_snakemake(["/v/bin/python", "x.py", "snakemake"])
    assert nightly_rebuild.snakemake_directory(["snakemake", "--directory=w"], tmp_path) == tmp_path / "w"
    assert nightly_rebuild.snakemake_directory(["snakemake", "-d", str(tmp_path)], Path("/")) == tmp_path
    assert nightly_rebuild.live_snakemake_runs(tmp_path) == []
