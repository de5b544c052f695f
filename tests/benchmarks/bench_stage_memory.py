#!/usr/bin/env python3
"""Peak memory and wall time of the native map-building stages on one scene.h5.

Runs the stage binaries average_descriptors -> train_vocabulary ->
assign_words -> compress (the workflow's chain, defaults of
schemas/config.schema.yaml, integer_mean descriptors) on a scene.h5, each
under GNU time (/usr/bin/time) for its own peak resident memory and timed. With
--baseline-bin-dir (e.g. a build of main) each stage also runs with those
binaries, alternately with the current ones so that load drifts hit both, on
the baseline's own chain of outputs, and the outputs of the two are compared
dataset by dataset and attribute by attribute (h5py; the files' bytes also
hold HDF5 object modification times, so they differ between any two runs;
map.h5's records of its input files, INPUT_RECORDS, are left out).

The scene is --scene, or generated with benchmark/generate_synthetic_scene
(Dubrovnik-sized by default: 1.9M points, 9.6M observations, 1.2 GB of
descriptors; --num-points / --num-images for smaller ones). Prints the
settings, the load average before each run and one row per stage and build;
the last line is

    points=<n> observations=<n> <stage>_mib=<MiB> <stage>_s=<s> [<stage>_base_mib=<MiB> <stage>_base_s=<s>] ... identical=<0|1|-> load=<1-min load>

(peak resident memory in MiB, 2^20 bytes; GNU time's kilobytes are KiB). Exit
code 1 if any output differs from the baseline's.

Usage:
    python3 tests/benchmarks/bench_stage_memory.py [--bin-dir plugins/build/bin]
        [--baseline-bin-dir /path/to/main/plugins/build/bin] [--scene scene.h5 | --num-points N --num-images I]
        [--stages average_descriptors,train_vocabulary] [--vocabulary-iterations N] [--workdir DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GNU_TIME = "/usr/bin/time"
STAGES = ["average_descriptors", "train_vocabulary", "assign_words", "compress"]


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def run_measured(command: list[str], log: Path, cwd: Path | None = None) -> tuple[float, float]:
    """(peak resident MiB, wall seconds) of one process, by GNU time: a process
    forked from this Python would count the interpreter's pages in its
    ru_maxrss (the peak survives exec), GNU time's fork is small."""
    usage = log.absolute().with_suffix(".time")
    start = time.monotonic()
    with open(log, "w") as out:
        proc = subprocess.run(
            [GNU_TIME, "-f", "%M", "-o", str(usage), *command], stdout=out, stderr=subprocess.STDOUT, cwd=cwd
        )
    seconds = time.monotonic() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{command[0]} failed ({proc.returncode}); see {log}")
    return int(usage.read_text().split()[-1]) / 1024.0, seconds


def stage_command(stage: str, bin_dir: Path, scene: Path, args) -> list[str]:
    """The stage's command line, run in the build's own folder: outputs by
    relative names, so that both builds' map.h5 record the same vocabulary
    path (map.h5 stores it and counts its bytes)."""
    out = Path(".")
    binary = str(bin_dir / stage)
    threads = ["--threads", str(args.threads)]
    if stage == "average_descriptors":
        return [binary, "--input", str(scene), "--output", str(out / "descriptors.h5"), *threads]
    if stage == "train_vocabulary":
        extra = (
            [] if args.vocabulary_iterations is None else ["--vocabulary.iterations", str(args.vocabulary_iterations)]
        )
        return [binary, "--input", str(scene), "--output", str(out / "vocabulary.h5"), *extra, *threads]
    if stage == "assign_words":
        return [
            binary,
            "--input",
            str(out / "descriptors.h5"),
            "--vocabulary",
            str(out / "vocabulary.h5"),
            "--output",
            str(out / "words.h5"),
            *threads,
        ]
    if stage == "compress":
        return [
            binary,
            "--scene",
            str(scene),
            "--descriptors",
            str(out / "descriptors.h5"),
            "--words",
            str(out / "words.h5"),
            "--vocabulary",
            str(out / "vocabulary.h5"),
            "--output",
            str(out / "map.h5"),
        ]
    raise ValueError(stage)


STAGE_OUTPUT = {
    "average_descriptors": "descriptors.h5",
    "train_vocabulary": "vocabulary.h5",
    "assign_words": "words.h5",
    "compress": "map.h5",
}


# Root attributes that record the input files rather than the result: map.h5's
# checksums of its input files' bytes (which hold HDF5 modification times).
INPUT_RECORDS = {"checksums"}


def differing_contents(a: Path, b: Path) -> list[str]:
    """Groups, datasets (dtype, shape, values) and attributes that differ, but
    the INPUT_RECORDS."""
    import h5py
    import numpy as np

    def contents(path: Path) -> dict:
        found = {}
        with h5py.File(path, "r") as f:
            found["/"] = {k: np.asarray(v).tobytes() for k, v in f.attrs.items() if k not in INPUT_RECORDS}

            def visit(name, obj):
                found[name + "@"] = {k: np.asarray(v).tobytes() for k, v in obj.attrs.items()}
                if isinstance(obj, h5py.Dataset):
                    found[name] = (str(obj.dtype), obj.shape, np.asarray(obj[()]).tobytes())

            f.visititems(visit)
        return found

    first, second = contents(a), contents(b)
    return sorted(key for key in first.keys() | second.keys() if first.get(key) != second.get(key))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin-dir", type=Path, default=ROOT / "plugins" / "build" / "bin")
    parser.add_argument("--baseline-bin-dir", type=Path, help="stage binaries to compare with (e.g. main's build)")
    parser.add_argument("--scene", type=Path, help="scene.h5 to run on (default: generate one)")
    parser.add_argument("--num-points", type=int, help="generated scene: 3D points (default: Dubrovnik-sized)")
    parser.add_argument("--num-images", type=int, help="generated scene: images")
    parser.add_argument("--stages", default=",".join(STAGES), help="comma list, a prefix of the chain")
    parser.add_argument(
        "--vocabulary-iterations", type=int, help="train_vocabulary Lloyd iterations (default: config's)"
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--workdir", type=Path, help="folder for the scene and outputs (default: a temp folder)")
    args = parser.parse_args(argv)
    stages = [s for s in args.stages.split(",") if s]
    if stages != STAGES[: len(stages)]:
        print(f"--stages must be a prefix of {','.join(STAGES)}", file=sys.stderr)
        return 2
    builds = {"current": args.bin_dir.absolute()}
    if args.baseline_bin_dir is not None:
        builds["base"] = args.baseline_bin_dir.absolute()
    if not os.access(GNU_TIME, os.X_OK):
        print(f"{GNU_TIME} (GNU time) not found: apt-get install time", file=sys.stderr)
        return 2
    for name, bin_dir in builds.items():
        missing = [s for s in stages if not (bin_dir / s).exists()]
        if missing:
            print(f"{name} binaries {missing} not found in {bin_dir}; build the plugins first", file=sys.stderr)
            return 2

    with tempfile.TemporaryDirectory(dir=args.workdir) as temp:
        work = Path(temp)
        scene = args.scene.absolute() if args.scene is not None else None
        if scene is None:
            scene = work / "scene.h5"
            generate = [str(args.bin_dir / "benchmark" / "generate_synthetic_scene"), "--output", str(scene)]
            if args.num_points is not None:
                generate += ["--num-points", str(args.num_points)]
            if args.num_images is not None:
                generate += ["--num-images", str(args.num_images)]
            print(f"generating {scene} (load {load()})", flush=True)
            run_measured(generate, work / "generate.log")
        import h5py

        with h5py.File(scene, "r") as f:
            points, observations = int(f.attrs["num_points"]), int(f.attrs["num_observations"])
        print(
            f"scene {scene}: {points} points, {observations} observations "
            f"({observations * 128 / 1e6:.0f} MB of descriptors); threads {args.threads}; "
            f"vocabulary iterations {args.vocabulary_iterations or 'config default'}"
        )
        for name, bin_dir in builds.items():
            (work / name).mkdir()
            print(f"{name}: {bin_dir}")
        summary = [f"points={points}", f"observations={observations}"]
        identical: list[bool] = []
        print(f"{'stage':<22}{'build':<9}{'peak MiB':>10}{'wall s':>9}  load before")
        for stage in stages:
            # Alternate the order per stage so that neither build always runs first.
            order = list(builds) if len(identical) % 2 == 0 else list(reversed(builds))
            results = {}
            for name in order:
                before = load()
                results[name] = run_measured(
                    stage_command(stage, builds[name], scene, args), work / name / f"{stage}.log", cwd=work / name
                )
                print(f"{stage:<22}{name:<9}{results[name][0]:>10.1f}{results[name][1]:>9.2f}  {before}", flush=True)
            summary += [f"{stage}_mib={results['current'][0]:.1f}", f"{stage}_s={results['current'][1]:.2f}"]
            if "base" in results:
                summary += [f"{stage}_base_mib={results['base'][0]:.1f}", f"{stage}_base_s={results['base'][1]:.2f}"]
                differ = differing_contents(work / "current" / STAGE_OUTPUT[stage], work / "base" / STAGE_OUTPUT[stage])
                same = not differ
                identical.append(same)
                print(
                    f"{'':<22}outputs {'identical' if same else 'DIFFER in ' + ', '.join(differ)}; current/base peak "
                    f"{results['current'][0] / results['base'][0]:.2f}, wall {results['current'][1] / results['base'][1]:.2f}"
                )
        summary.append(f"identical={int(all(identical)) if identical else '-'}")
        summary.append(f"load={load().split()[0]}")
        print(" ".join(summary))
        return 0 if all(identical) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
