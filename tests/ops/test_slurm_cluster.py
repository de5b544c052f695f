"""The workflow on a real one-node SLURM cluster started on this machine.

Run with `make test-slurm` (sets HYBRIDMAP_SLURM=1; skipped otherwise). As
root, it installs Debian's slurm-wlm and munge when missing, writes
/etc/slurm/slurm.conf for this host (the plugin strips SLURM_CONF before its
inner srun, so the file must be at the default place; an existing one is
backed up and restored), starts munged, slurmctld and slurmd in the
foreground as children of the test, runs the tiny synthetic scene through
`results/tiny/scene.h5` with profiles/slurm, checks SLURM's own records of
the jobs, and stops the daemons it started by their PIDs.
"""

import os
import re
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from conftest import ROOT, TINY_SYNTHETIC, run_workflow

pytestmark = pytest.mark.skipif(
    os.environ.get("HYBRIDMAP_SLURM") != "1", reason="SLURM cluster test: run `make test-slurm` (HYBRIDMAP_SLURM=1)"
)

SLURM_CONF = Path("/etc/slurm/slurm.conf")
MARKER = "# Written by hybridmap tests/ops/test_slurm_cluster.py"
STATE = Path("/var/spool/hybridmap-slurm-test")  # kept after the run: logs to look at
PARTITION = "hybridmap"
MEMORY_MARGIN_MB = 1024
RULES = ("render_synthetic", "sfm", "export_scene")


def sh(*command: str, check: bool = True, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(command, capture_output=True, text=True, check=check, timeout=timeout)


def install_packages() -> None:
    if shutil.which("slurmctld") and shutil.which("slurmd") and shutil.which("munged"):
        return
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run(["apt-get", "update", "-q"], check=True, env=env, timeout=600)
    subprocess.run(
        ["apt-get", "install", "-y", "-q", "--no-install-recommends", "slurm-wlm", "munge"],
        check=True, env=env, timeout=1200,
    )  # fmt: skip


def slurm_conf(host: str, memory_mb: int) -> str:
    return f"""{MARKER}
# One local node for the test; state and logs under {STATE}.
ClusterName=hybridmap-test
SlurmctldHost={host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation={STATE}/ctld
SlurmdSpoolDir={STATE}/d
SlurmctldPidFile={STATE}/slurmctld.pid
SlurmdPidFile={STATE}/slurmd.pid
SlurmctldLogFile={STATE}/slurmctld.log
SlurmdLogFile={STATE}/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc={STATE}/jobcomp.log
MinJobAge=600
ReturnToService=2
MpiDefault=none
MailProg=/bin/true
NodeName={host} NodeAddr=127.0.0.1 CPUs=2 RealMemory={memory_mb} State=UNKNOWN
PartitionName={PARTITION} Nodes={host} Default=YES MaxTime=INFINITE State=UP
"""


def total_memory_mb() -> int:
    with open("/proc/meminfo") as handle:
        kib = int(next(line for line in handle if line.startswith("MemTotal:")).split()[1])
    return kib // 1024


def ensure_munge_key() -> None:
    key = Path("/etc/munge/munge.key")
    if key.exists():
        return
    key.parent.mkdir(parents=True, exist_ok=True)
    if shutil.which("mungekey"):
        sh("mungekey", "--create", "--keyfile", str(key))
    else:
        key.write_bytes(os.urandom(1024))
    shutil.chown(key, "munge", "munge")
    key.chmod(0o400)


class Daemons:
    """Daemons started by this test, in the foreground, stopped by PID."""

    def __init__(self) -> None:
        self.started: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, command: list[str], log: Path, **kwargs) -> subprocess.Popen:
        handle = open(log, "ab")
        process = subprocess.Popen(command, stdout=handle, stderr=subprocess.STDOUT, start_new_session=True, **kwargs)
        handle.close()
        self.started.append((name, process))
        (STATE / f"{name}.test-pid").write_text(f"{process.pid}\n")
        time.sleep(0.5)
        if process.poll() is not None:
            raise RuntimeError(f"{name} exited at once ({process.returncode}); see {log}")
        return process

    def stop(self) -> list[str]:
        report = []
        for name, process in reversed(self.started):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
                try:
                    process.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=10)
            report.append(f"{name} (pid {process.pid}) stopped: {process.returncode}")
            (STATE / f"{name}.test-pid").unlink(missing_ok=True)
        return report


def stop_leftovers() -> None:
    """Daemons that an interrupted earlier run of this test left behind
    (recorded by PID in STATE, checked by their command line)."""
    for pid_file in STATE.glob("*.test-pid"):
        name = pid_file.name.split(".")[0]
        try:
            pid = int(pid_file.read_text())
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        except (ValueError, OSError):
            cmdline = ""
        if name in cmdline:
            os.kill(pid, signal.SIGTERM)
            for _ in range(100):
                if not Path(f"/proc/{pid}").exists():
                    break
                time.sleep(0.1)
        pid_file.unlink(missing_ok=True)


def wait_until(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(1)


def node_state(host: str) -> str:
    result = sh("sinfo", "-h", "-n", host, "-o", "%T", check=False)
    return result.stdout.strip().lower()


@pytest.fixture(scope="module")
def slurm_cluster():
    if os.geteuid() != 0:
        pytest.skip("needs root: installs packages, writes /etc/slurm/slurm.conf, starts daemons")
    install_packages()
    host = socket.gethostname().split(".")[0]
    STATE.mkdir(parents=True, exist_ok=True)
    stop_leftovers()
    if sh("scontrol", "ping", check=False, timeout=20).stdout.count("UP") and not (
        SLURM_CONF.exists() and SLURM_CONF.read_text().startswith(MARKER)
    ):
        pytest.skip("a SLURM controller not started by this test is running; not touching it")
    for sub in ("ctld", "d"):
        shutil.rmtree(STATE / sub, ignore_errors=True)
        (STATE / sub).mkdir()
    for log in STATE.glob("*.log"):
        log.unlink()

    backup = SLURM_CONF.with_name("slurm.conf.hybridmap-backup")
    if SLURM_CONF.exists() and not SLURM_CONF.read_text().startswith(MARKER):
        shutil.copy2(SLURM_CONF, backup)
    SLURM_CONF.parent.mkdir(parents=True, exist_ok=True)
    SLURM_CONF.write_text(slurm_conf(host, total_memory_mb() - MEMORY_MARGIN_MB))

    daemons = Daemons()
    try:
        ensure_munge_key()
        munge_dirs = [Path("/run/munge"), Path("/var/lib/munge"), Path("/var/log/munge")]
        for directory in munge_dirs:
            directory.mkdir(parents=True, exist_ok=True)
            shutil.chown(directory, "munge", "munge")
        if sh("munge", "-n", check=False).returncode != 0:  # no munged answering yet
            daemons.start("munged", ["munged", "--foreground"], STATE / "munged.out", user="munge", group="munge")
            wait_until(lambda: sh("munge", "-n", check=False).returncode == 0, 30, "munged")
        daemons.start("slurmctld", ["slurmctld", "-D", "-i"], STATE / "slurmctld.out")
        wait_until(lambda: "UP" in sh("scontrol", "ping", check=False, timeout=20).stdout, 60, "slurmctld")
        daemons.start("slurmd", ["slurmd", "-D"], STATE / "slurmd.out")

        def node_ready() -> bool:
            state = node_state(host)
            if state.startswith(("down", "drain", "fail")):
                sh("scontrol", "update", f"nodename={host}", "state=resume", check=False)
            return state.startswith(("idle", "mixed"))

        wait_until(node_ready, 90, f"node {host} idle (see {STATE}/slurmd.log)")
        yield host
    finally:
        for line in daemons.stop():
            print(line)
        if backup.exists():
            shutil.move(backup, SLURM_CONF)
        elif SLURM_CONF.exists() and SLURM_CONF.read_text().startswith(MARKER):
            SLURM_CONF.unlink()


def test_tiny_pipeline_runs_as_slurm_jobs(slurm_cluster, tmp_path):
    host = slurm_cluster
    # A working directory every job can see (it is the same machine).
    workdir = tmp_path / "work"
    config = {"scenes": {"tiny": {"synthetic": dict(TINY_SYNTHETIC)}}, "sfm": {"max_image_size": 640}}
    started = time.monotonic()
    result = run_workflow(
        workdir, config, "results/tiny/scene.h5",
        "--profile", str(ROOT / "profiles" / "slurm"),
        # What a cluster without an accounting database needs (profile comments).
        "--slurm-status-command", "squeue", "--slurm-no-account",
        "--slurm-init-seconds-before-status-checks", "5",
        "--default-resources", f"slurm_partition={PARTITION}",
        # The node has 2 CPUs: the all-core rules get 2, not the profile's 16.
        "--set-threads", "sfm=2", "extract_query_features=2",
        "--jobs", "2", "--latency-wait", "10", "--slurm-keep-successful-logs",
        check=False,
    )  # fmt: skip
    output = result.stdout + result.stderr
    (tmp_path / "snakemake.out").write_text(output)
    assert result.returncode == 0, output[-6000:]
    assert (workdir / "results/tiny/scene.h5").stat().st_size > 0
    elapsed = time.monotonic() - started

    submitted = dict(re.findall(r"Job (\d+) has been submitted with SLURM jobid (\d+)", output))
    assert len(submitted) == len(RULES), output[-4000:]
    slurm_ids = sorted(submitted.values(), key=int)

    # SLURM's own records: the controller still knows the jobs (MinJobAge)...
    for slurm_id in slurm_ids:
        record = sh("scontrol", "show", "job", slurm_id).stdout
        assert "JobState=COMPLETED" in record and "ExitCode=0:0" in record, record
        assert f"BatchHost={host}" in record and f"Partition={PARTITION}" in record, record
        assert f"WorkDir={workdir}" in record, record
    # ... the job completion log lists them ...
    jobcomp = (STATE / "jobcomp.log").read_text()
    for slurm_id in slurm_ids:
        assert re.search(rf"JobId={slurm_id} .*JobState=COMPLETED", jobcomp), jobcomp
    # ... the rules' resources reached sbatch (sfm: 2 CPUs, 8000 MB, 240 min) ...
    sfm_job = submitted[re.search(r"rule sfm:.*?jobid: (\d+)", output, flags=re.DOTALL).group(1)]
    sfm_record = sh("scontrol", "show", "job", sfm_job).stdout
    assert "NumCPUs=2" in sfm_record and "TimeLimit=04:00:00" in sfm_record, sfm_record
    assert re.search(r"mem=8000M", sfm_record), sfm_record
    # ... and every rule has its SLURM job log.
    logs = workdir / ".snakemake" / "slurm_logs"
    for rule in RULES:
        assert list((logs / f"rule_{rule}").rglob("*.log")), f"no SLURM log of {rule} under {logs}"
    print(f"{len(slurm_ids)} SLURM jobs {slurm_ids} completed in {elapsed:.0f}s")
