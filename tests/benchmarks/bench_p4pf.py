#!/usr/bin/env python3
"""P4Pf solvers side by side: ours (minimal, macaulay, search) and PoseLib's `p4pf`.

Ours: minimal (P4PfMinimal, the default: the bare minimal solver, as PoseLib's),
minimal1 (the same plus one Levenberg-Marquardt iteration on the 8 equations),
macaulay (P4PfClosedForm, the solver it replaces) and search (P4Pf).

Data: the native `bench_solvers` tool (plugins/benchmark/bench_solvers.cc) draws
the problems with the shared generator (plugins/benchmark/problem_generator.h):
4 correspondences in units of the prior focal, true focal log-uniform in
0.1x-10x the prior, image half-width 0.42 priors (COLMAP's prior 1.2 max(w, h),
so the field of view follows the focal), general 3D points at depths 2-10,
pixel noise 0, 0.5 and 1 px at an 800 px prior. It times our three solvers
(thread CPU time, fastest of --reps interleaved passes), then runs the
localizer's RANSAC + refinement path for a guessed camera with each of them,
and writes the P4Pf problems; this script runs PoseLib's `p4pf` (filter_solutions
on) on the very same problems. PoseLib's time is wall time through its Python
binding (includes the binding's overhead, about 1 us; fastest of --reps passes).

Success: at 0 px a solution within 1e-6 of the truth (rotation in radians,
focal relative; camera centre 1e-5); with noise a solution within 5 % focal and
1 degree rotation (a noisy minimal sample gives a close pose only).

Usage:
    python3 tests/benchmarks/bench_p4pf.py [--bin-dir plugins/build/bin/benchmark] [--trials 5000]
        [--ransac-problems 60] [--reps 5] [--seed 0]

Last line (one line): the native tool's key=value line, then
    poselib_ns=<ns> poselib_exact_pct=<%> poselib_close_05px_pct=<%> poselib_close_1px_pct=<%>
    minimal_vs_poselib=<ratio of ns/solve> minimal1_vs_poselib=<same, polished> load_avg=<1-minute load>
Exit code 1 with --check if a target of issue #13 is missed (minimal: <= 5 us
per solve, >= 99.5 % exact).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
NOISES = (0.0, 0.5, 1.0)


def read_problems(path: Path) -> list[dict]:
    problems = []
    lines = path.read_text().splitlines()
    for i in range(0, len(lines), 6):
        head, pose = lines[i].split(), lines[i + 1].split()
        assert head[0] == "problem" and pose[0] == "R", lines[i]
        rows = np.array([[float(v) for v in lines[i + 2 + k].split()] for k in range(4)])
        problems.append(
            {
                "focal": float(head[2]),
                "R": np.array([float(v) for v in pose[1:10]]).reshape(3, 3),
                "t": np.array([float(v) for v in pose[11:14]]),
                "x": [rows[k, 0:2].copy() for k in range(4)],
                "X": [rows[k, 2:5].copy() for k in range(4)],
            }
        )
    return problems


def rotation_error_rad(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, (np.trace(Ra.T @ Rb) - 1.0) / 2.0)))


def success(p: dict, R: np.ndarray, t: np.ndarray, focal: float, exact: bool) -> bool:
    rot = rotation_error_rad(R, p["R"])
    df = abs(focal - p["focal"]) / p["focal"]
    if not exact:
        return rot < math.radians(1.0) and df < 0.05
    centre, gt_centre = -R.T @ t, -p["R"].T @ p["t"]
    return rot < 1e-6 and df < 1e-6 and float(np.linalg.norm(centre - gt_centre)) < 1e-5


def run_poselib(poselib, problems: list[dict], exact: bool, reps: int) -> tuple[float, float, float]:
    best = math.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        for p in problems:
            poselib.p4pf(p["x"], p["X"], True)
        best = min(best, (time.perf_counter() - t0) / len(problems))
    hits, solutions = 0, 0
    for p in problems:
        poses, focals = poselib.p4pf(p["x"], p["X"], True)
        solutions += len(poses)
        hits += any(success(p, pose.R, pose.t, f, exact) for pose, f in zip(poses, focals))
    return 100.0 * hits / len(problems), solutions / len(problems), 1e9 * best


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin-dir", type=Path, default=ROOT / "plugins" / "build" / "bin" / "benchmark")
    parser.add_argument("--trials", type=int, default=5000, help="P4Pf problems per noise level")
    parser.add_argument("--ransac-problems", type=int, default=60, help="RANSAC problems per noise level and solver")
    parser.add_argument("--reps", type=int, default=5, help="timed passes (the fastest is reported)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    args = parser.parse_args(argv)
    try:
        import poselib  # noqa: PLC0415 (optional dependency of the benchmark only)
    except ImportError:
        poselib = None
        print("note: poselib not importable; PoseLib columns skipped", file=sys.stderr)
    tool = args.bin_dir / "bench_solvers"
    if not tool.exists():
        print(f"error: {tool} not found; build plugins first (make plugins)", file=sys.stderr)
        return 2
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            str(tool),
            "--p4pf_trials",
            str(args.trials),
            "--ransac_problems",
            str(args.ransac_problems),
            "--reps",
            str(args.reps),
            "--seed",
            str(args.seed),
            "--p4pf_out",
            tmp,
        ]
        print("$", " ".join(cmd), flush=True)
        proc = subprocess.run(cmd, capture_output=True, text=True)
        sys.stdout.write(proc.stdout)
        if proc.returncode != 0:
            sys.stderr.write(proc.stderr)
            return proc.returncode
        native_last = proc.stdout.strip().splitlines()[-1]
        problems = {n: read_problems(Path(tmp) / f"p4pf_{n:.1f}px.txt") for n in NOISES}
    native = dict(kv.split("=", 1) for kv in native_last.split())
    print(
        f"\nSettings: {args.trials} P4Pf problems per noise level, seed {args.seed}; load average "
        f"{load_before:.2f} at start (2 cores, shared)."
    )
    figures = {}
    if poselib is not None:
        version = getattr(poselib, "__version__", "?")
        print(f"\nPoseLib {version} p4pf (filter_solutions) on the same problems, wall time via Python:")
        print(
            f"{'noise':>6} {'success':>9} {'solutions':>10} {'ns/solve':>10} {'minimal / PoseLib':>18} "
            f"{'minimal1 / PoseLib':>19}"
        )
        for n in NOISES:
            pct, sols, ns = run_poselib(poselib, problems[n], n == 0.0, args.reps)
            figures[n] = (pct, ns)
            print(
                f"{n:5.1f}px {pct:8.2f}% {sols:10.2f} {ns:10.0f} {float(native['p4pf_minimal_ns']) / ns:18.2f} "
                f"{float(native['p4pf_minimal1_ns']) / ns:19.2f}"
            )
        print("(ns/solve of ours at 0 px is thread CPU time; PoseLib's is wall time through Python)")
    load_after = os.getloadavg()[0]
    extra = "poselib_ns=nan poselib_exact_pct=nan poselib_close_05px_pct=nan poselib_close_1px_pct=nan"
    ratio = ratio0 = math.nan
    if figures:
        ratio = float(native["p4pf_minimal_ns"]) / figures[0.0][1]
        ratio0 = float(native["p4pf_minimal1_ns"]) / figures[0.0][1]
        extra = (
            f"poselib_ns={figures[0.0][1]:.0f} poselib_exact_pct={figures[0.0][0]:.2f} "
            f"poselib_close_05px_pct={figures[0.5][0]:.2f} poselib_close_1px_pct={figures[1.0][0]:.2f}"
        )
    print(
        f"{native_last} {extra} minimal_vs_poselib={ratio:.2f} minimal1_vs_poselib={ratio0:.2f} "
        f"load_avg={load_after:.2f}"
    )
    if args.check:
        ns, exact = float(native["p4pf_minimal_ns"]), float(native["p4pf_minimal_exact_pct"])
        if ns > 5000.0 or exact < 99.5:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
