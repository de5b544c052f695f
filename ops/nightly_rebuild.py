"""Nightly rebuild: every scene of a config, then safe publishing.

One scene at a time, Snakemake builds `results/{scene}/map.h5` (and
`results/{scene}/eval.json` when the scene has ground truth) with
`--keep-going --rerun-incomplete`, so a run killed half way is redone by the
next one. A scene whose build fails is reported and skipped; the others go
on. A built map is handed to publish_map.publish, which keeps the current
published map when the new one is worse on the scene's ground truth. A lock
(`fcntl.flock` on `.nightly.lock` in the working directory) keeps two
rebuilds from overlapping: the second one exits at once with code 75.

Logs: `logs/nightly/{stamp}/{scene}.log` (Snakemake's output) and
`logs/nightly/{stamp}/summary.txt` (the summary printed at the end).
Exit code 0 when every scene built and no published map is corrupt, 1 when
a scene failed, a map was refused or a check failed, 2 on a bad config.

    nightly_rebuild.py --configfile config.yaml [--cores 2] [-- extra snakemake args]
"""

import argparse
import dataclasses
import datetime
import fcntl
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "workflow" / "lib"))
from config_check import config_errors  # noqa: E402
from config_defaults import SCHEMA_PATH  # noqa: E402
from publish_map import PublishOptions, PublishResult, current_version, load_eval, publish, verify  # noqa: E402
from scene_sources import has_ground_truth  # noqa: E402
from stage_io import StageError, setup_logging  # noqa: E402

EXIT_LOCKED = 75  # EX_TEMPFAIL: try again later
MAP_TARGET = "results/{scene}/map.h5"
EVAL_TARGET = "results/{scene}/eval.json"
STALE_LOCK_MESSAGE = "Directory cannot be locked"


@dataclasses.dataclass(frozen=True)
class NightlyOptions:
    configfile: Path
    snakefile: Path = ROOT / "Snakefile"
    workdir: Path = Path(".")
    cores: int | None = None  # None: 2, or the profile's `cores` with `--profile`
    scenes: tuple[str, ...] = ()  # empty: every scene of the config
    lock_file: Path | None = None  # default: {workdir}/.nightly.lock
    publish: bool = True
    snakemake_args: tuple[str, ...] = ()
    python: str = sys.executable


@dataclasses.dataclass
class SceneReport:
    scene: str
    built: bool = False
    jobs: list[str] = dataclasses.field(default_factory=list)  # rules that ran
    duration_s: float = 0.0
    map_bytes: int | None = None
    registered_fraction: float | None = None
    recall: dict[str, float] = dataclasses.field(default_factory=dict)
    publish: PublishResult | None = None
    current: str | None = None  # published version when nothing was published
    error: str | None = None
    log: Path | None = None

    @property
    def state(self) -> str:
        if not self.built:
            return "FAILED"
        if not self.jobs:
            return "unchanged"
        return f"rebuilt ({len(self.jobs)} job{'s' if len(self.jobs) > 1 else ''})"


class LockHeld(RuntimeError):
    pass


class NightlyLock:
    """fcntl.flock on a lock file: released by the kernel when the process
    dies, so a killed rebuild never leaves a stale lock behind."""

    def __init__(self, path: Path):
        self.path = path
        self.handle: TextIO | None = None

    def __enter__(self) -> "NightlyLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        handle = open(self.path, "a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown process"
            handle.close()
            raise LockHeld(f"another nightly rebuild holds {self.path} ({holder}); not starting a second one")
        handle.seek(0)
        handle.truncate()
        started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        handle.write(f"pid {os.getpid()} since {started}\n")
        handle.flush()
        self.handle = handle
        return self

    def __exit__(self, *exc: object) -> None:
        assert self.handle is not None
        fcntl.flock(self.handle, fcntl.LOCK_UN)
        self.handle.close()


def load_config(path: Path) -> dict[str, Any]:
    with open(path) as handle:
        config = yaml.safe_load(handle) or {}
    errors = config_errors(config, SCHEMA_PATH)
    if errors:
        raise StageError(f"{path}:\n" + "\n".join(errors))
    return config


def rules_that_ran(output: str) -> list[str]:
    """Rule names of the jobs that finished, from Snakemake's output."""
    return re.findall(r"^Finished jobid: \d+ \(Rule: ([^)]+)\)", output, flags=re.MULTILINE)


def first_error(output: str, workdir: Path = Path(".")) -> str:
    """The first error of Snakemake's output, with what explains it: the
    stage's own ERROR line from the rule's log, or the files it names."""
    lines = output.splitlines()
    for index, line in enumerate(lines):
        if not re.search(r"(Error|Exception)\b", line) or "Traceback" in line:
            continue
        following = [detail.strip() for detail in lines[index + 1 : index + 14] if detail.strip()]
        details = []
        for detail in following:
            logged = re.match(r"log: (\S+)", detail)
            if logged and (workdir / logged.group(1)).is_file():
                errors = [
                    entry.split(" ERROR ", 1)[1].strip()
                    for entry in (workdir / logged.group(1)).read_text(errors="replace").splitlines()
                    if " ERROR " in entry
                ]
                details = [*errors[-1:], f"(log {logged.group(1)})"]
                break
        else:
            if line.rstrip().endswith(":") and following:
                details = [following[0]]
            details += [d for d in following if re.match(r"(data/|results/|/)", d)][:2]
        return " ".join([line.strip().rstrip(":"), *details])[:240]
    lines = [line for line in lines if line.strip()]
    return lines[-1].strip()[:240] if lines else "no output"


def snakemake_command(options: NightlyOptions, targets: list[str], configfile: Path) -> list[str]:
    cores = options.cores
    if cores is None and not any(arg.startswith("--profile") for arg in options.snakemake_args):
        cores = 2
    # Targets first: --configfile takes several values.
    return [
        options.python, "-m", "snakemake", *targets,
        "--snakefile", str(options.snakefile), "--directory", str(options.workdir),
        "--configfile", str(configfile), *(["--cores", str(cores)] if cores else []),
        "--keep-going", "--rerun-incomplete", "--printshellcmds",
        *options.snakemake_args,
    ]  # fmt: skip


def snakemake_directory(argv: list[str], cwd: Path) -> Path:
    """The working directory of a Snakemake command line started in `cwd`."""
    directory = None
    for index, arg in enumerate(argv):
        if arg in ("-d", "--directory") and index + 1 < len(argv):
            directory = argv[index + 1]
        elif arg.startswith("--directory="):
            directory = arg.split("=", 1)[1]
    return (cwd / directory).resolve() if directory else cwd.resolve()


def is_snakemake(argv: list[str]) -> bool:
    """A Snakemake main process (`snakemake ...` or `python -m snakemake ...`),
    not one of its job subprocesses (`python -m snakemake ... --mode subprocess`)."""
    head = [Path(a).name for a in argv[:3]]
    started = (
        head[:1] == ["snakemake"]
        or (len(argv) > 1 and Path(argv[1]).name == "snakemake")
        or (len(argv) > 2 and argv[1] == "-m" and argv[2] == "snakemake")
    )
    return started and "--mode" not in argv and "--unlock" not in argv


def live_snakemake_runs(workdir: Path) -> list[str]:
    """`pid N: command` of every live Snakemake process (other than ours) on
    `workdir`, from /proc: the owners of a lock there, alive on this machine."""
    workdir = workdir.resolve()
    runs = []
    for proc in Path("/proc").glob("[0-9]*"):
        if int(proc.name) == os.getpid():
            continue
        try:
            argv = [a.decode(errors="replace") for a in (proc / "cmdline").read_bytes().split(b"\0") if a]
            if not is_snakemake(argv):
                continue
            if snakemake_directory(argv, Path(os.readlink(proc / "cwd"))) == workdir:
                runs.append(f"pid {proc.name}: {' '.join(argv)[:120]}")
        except (OSError, ValueError):
            continue  # gone, or not ours to read
    return runs


class WorkdirInUse(RuntimeError):
    pass


def run_snakemake(command: list[str], log_path: Path, workdir: Path, logger) -> tuple[int, str]:
    """Run Snakemake with its output in `log_path`. A Snakemake lock whose owner
    is alive (a manual run in the same working directory) is never removed:
    WorkdirInUse names it. A lock without a live owner (a killed run; we hold
    the nightly lock, so no other rebuild is running) is removed and the run
    retried once."""
    log_path.write_text("")
    for attempt in range(2):
        start = log_path.stat().st_size
        with open(log_path, "a") as log:
            code = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, cwd=workdir).returncode
        with open(log_path, errors="replace") as log:
            log.seek(start)
            output = log.read()
        if code == 0 or STALE_LOCK_MESSAGE not in output or attempt == 1:
            return code, output
        owners = live_snakemake_runs(workdir)
        if owners:
            message = f"working directory {workdir} is locked by a running Snakemake ({owners[0]}); not unlocking it"
            with open(log_path, "a") as log:
                log.write(f"\n[nightly_rebuild] {message}\n")
            raise WorkdirInUse(message)
        message = f"stale Snakemake lock (a killed run?): unlocking {workdir} and retrying"
        logger.warning("%s", message)
        unlock = [c for c in command if c not in ("--keep-going", "--rerun-incomplete", "--printshellcmds")]
        with open(log_path, "a") as log:
            log.write(f"\n[nightly_rebuild] {message}\n")
            log.flush()
            subprocess.run([*unlock, "--unlock"], stdout=log, stderr=subprocess.STDOUT, cwd=workdir)
    raise AssertionError("unreachable")


def rebuild_scene(
    scene: str, spec: dict[str, Any], options: NightlyOptions, publish_options: PublishOptions, log_dir: Path, logger
) -> SceneReport:
    report = SceneReport(scene, log=log_dir / f"{scene}.log")
    workdir = options.workdir
    map_path = workdir / MAP_TARGET.format(scene=scene)
    eval_path = workdir / EVAL_TARGET.format(scene=scene) if has_ground_truth(spec) else None
    targets = [MAP_TARGET.format(scene=scene)] + ([EVAL_TARGET.format(scene=scene)] if eval_path else [])
    logger.info("scene %s: building %s", scene, " ".join(targets))
    started = time.monotonic()
    try:
        code, output = run_snakemake(
            snakemake_command(options, targets, options.configfile), report.log, workdir, logger
        )
    except WorkdirInUse as err:
        report.duration_s = time.monotonic() - started
        report.error = str(err)
        report.current = current_version(workdir / publish_options.dir / scene)
        logger.error("scene %s: not built: %s", scene, err)
        return report
    report.duration_s = time.monotonic() - started
    report.jobs = rules_that_ran(output)
    report.built = code == 0 and map_path.is_file()
    if map_path.is_file():
        report.map_bytes = map_path.stat().st_size
    if not report.built:
        report.error = first_error(output, workdir) if code != 0 else f"{map_path} was not written"
        logger.error("scene %s: build failed (%s); see %s", scene, report.error, report.log)
        report.current = current_version(workdir / publish_options.dir / scene)
        return report
    if eval_path is not None and eval_path.is_file():
        try:
            figures = load_eval(eval_path)
            if figures:
                report.registered_fraction = figures["registered_fraction"]
                report.recall = figures["recall"]
        except StageError as err:
            report.error = str(err)
    if options.publish:
        try:
            report.publish = publish(scene, map_path, eval_path, publish_options, root=workdir)
        except StageError as err:
            report.error = str(err)
            report.current = current_version(workdir / publish_options.dir / scene)
            logger.error("scene %s: not published: %s", scene, err)
    return report


def human_bytes(size: int | None) -> str:
    if size is None:
        return "-"
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{size} B"


def human_duration(seconds: float) -> str:
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"


def publish_note(report: SceneReport) -> str:
    if report.publish is None:
        kept = f"kept {report.current}" if report.current else "nothing published yet"
        return kept if not report.built else f"{kept}: {report.error or 'not published'}"
    result = report.publish
    if result.published:
        return f"new {result.current}"
    return f"kept {result.current}: {result.reason}"


def summary(reports: list[SceneReport], problems: list, header: str) -> str:
    rows = [("scene", "build", "map", "registered", "duration", "published")]
    for r in reports:
        registered = "-" if r.registered_fraction is None else f"{r.registered_fraction:.3f}"
        duration = human_duration(r.duration_s)
        rows.append((r.scene, r.state, human_bytes(r.map_bytes), registered, duration, publish_note(r)))
    widths = [max(len(row[i]) for row in rows) for i in range(5)]
    lines = [header]
    for row in rows:
        lines.append("  ".join(cell.ljust(width) for cell, width in zip(row[:5], widths)) + "  " + row[5])
    for r in reports:
        if r.recall:
            lines.append(f"  {r.scene} recall: " + ", ".join(f"{k} {v:.3f}" for k, v in sorted(r.recall.items())))
        if not r.built or r.error:
            lines.append(f"  {r.scene}: {r.error}  [{r.log}]")
    built = [r for r in reports if r.built]
    published = sum(1 for r in reports if r.publish and r.publish.published)
    refused = sum(1 for r in reports if r.publish and r.publish.reason.startswith("refused"))
    lines.append(
        f"{len(reports)} scenes: {sum(1 for r in built if r.jobs)} rebuilt, {sum(1 for r in built if not r.jobs)} "
        f"unchanged, {len(reports) - len(built)} failed; {published} published, {refused} refused; "
        + ("published maps verified" if not problems else f"{len(problems)} PROBLEMS in published maps:")
    )
    for problem in problems:
        lines.append(f"  CORRUPT {problem.scene} {problem.version or '-'}: {problem.message}")
    return "\n".join(lines)


def main(options: NightlyOptions) -> int:
    logger = setup_logging()
    workdir = options.workdir.resolve()
    options = dataclasses.replace(options, workdir=workdir, configfile=options.configfile.resolve())
    lock_path = options.lock_file or workdir / ".nightly.lock"
    try:
        config = load_config(options.configfile)
        publish_options = PublishOptions.from_config(config.get("publish"))
    except (StageError, ValueError, OSError) as err:
        print(f"nightly_rebuild: bad config: {err}", file=sys.stderr)
        return 2
    unknown = sorted(set(options.scenes) - set(config["scenes"]))
    if unknown:
        print(f"nightly_rebuild: scenes not in {options.configfile}: {', '.join(unknown)}", file=sys.stderr)
        return 2
    scenes = list(options.scenes) or sorted(config["scenes"])
    try:
        with NightlyLock(lock_path):
            started = datetime.datetime.now(datetime.timezone.utc)
            log_dir = workdir / "logs" / "nightly" / f"{started:%Y%m%dT%H%M%SZ}"
            log_dir.mkdir(parents=True, exist_ok=True)
            reports = [
                rebuild_scene(scene, config["scenes"][scene], options, publish_options, log_dir, logger)
                for scene in scenes
            ]
            maps_dir = workdir / publish_options.dir
            problems = verify(maps_dir, [s for s in scenes if (maps_dir / s).is_dir()])
            took = (datetime.datetime.now(datetime.timezone.utc) - started).total_seconds()
            header = (
                f"hybridmap nightly rebuild {started:%Y-%m-%d %H:%M}Z  config {options.configfile}  "
                f"workdir {workdir}  ({human_duration(took)})"
            )
            text = summary(reports, problems, header)
            (log_dir / "summary.txt").write_text(text + "\n")
            print(text, flush=True)
    except LockHeld as err:
        print(f"nightly_rebuild: {err}", file=sys.stderr)
        return EXIT_LOCKED
    failed = any(not r.built or r.error for r in reports)
    refused = any(r.publish and r.publish.reason.startswith("refused") for r in reports)
    return 1 if failed or refused or problems else 0


def parse_args(argv: list[str] | None = None) -> NightlyOptions:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configfile", type=Path, default=ROOT / "config.yaml")
    parser.add_argument("--snakefile", type=Path, default=ROOT / "Snakefile")
    parser.add_argument("-d", "--directory", type=Path, default=Path("."), help="Snakemake working directory")
    parser.add_argument("--cores", type=int, help="default: 2, or the profile's with `-- --profile DIR`")
    parser.add_argument("--scene", action="append", default=[], help="only this scene (repeatable)")
    parser.add_argument("--lock-file", type=Path, help="default: {directory}/.nightly.lock")
    parser.add_argument("--no-publish", action="store_true", help="rebuild only")
    parser.add_argument(
        "snakemake_args", nargs="*", help="after --: passed to Snakemake (e.g. --profile profiles/slurm)"
    )
    args = parser.parse_args(argv)
    return NightlyOptions(
        configfile=args.configfile,
        snakefile=args.snakefile.resolve(),
        workdir=args.directory,
        cores=args.cores,
        scenes=tuple(args.scene),
        lock_file=args.lock_file,
        publish=not args.no_publish,
        snakemake_args=tuple(args.snakemake_args),
    )


if __name__ == "__main__":
    sys.exit(main(parse_args()))
