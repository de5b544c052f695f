#!/usr/bin/env python3
"""RANSAC and P4Pf side by side with PoseLib on identical synthetic problems.

Data: the native `bench_ransac` tool (plugins/benchmark/bench_ransac.cc) draws the
problems with the shared generator (plugins/benchmark/problem_generator.h,
MakeRealisticProblem): 200 unique 2D-3D matches per problem, PINHOLE 640x480
focal 800, 1 px keypoint noise, inlier ratios 10/15/20/30 %, realistic
co-visibility (half of the wrong matches are points of the same region, seen by
the same database images as the inliers, so co-visibility sampling is no
oracle). It solves them with the project's RANSAC at its defaults (P3P,
co-visibility sampling, refinement, pose acceptance) and writes the
problems and its results; this script runs PoseLib's
`estimate_absolute_pose` (LO-RANSAC + bundle adjustment, its defaults: success
probability 0.9999, 1,000-100,000 iterations; threshold sqrt(10) px as ours) on
the same problems.

P4Pf: 4 exact correspondences in units of the prior focal, true focal
log-uniform in 0.1x-10x the prior, the field of view following it (image
half-width 0.42 priors); the project's default P4Pf (P4PfMinimal) against `poselib.p4pf`
(bench_p4pf.py compares all three of ours with PoseLib at 0, 0.5 and 1 px). Times per
call: ours in C++ (5 calls per problem), PoseLib's through its Python binding
(includes the binding's overhead, ~1 us).

Correct: rotation error <= 1 deg and camera centre error <= 0.1 (scene depths
2-10); registered: >= 12 inliers; wrong: registered but not correct. P4Pf
success: a solution with focal within 1e-4 (relative) and rotation within 1e-4
rad of the truth.

Usage:
    python3 tests/benchmarks/bench_ransac.py [--bin-dir plugins/build/bin/benchmark] [--problems 200] [--p4pf-trials 2000]

Last line:
    problems=<n> ours_correct_10pct=<%> ours_wrong=<n> ours_ms_10pct=<ms> poselib_correct_10pct=<%>
    poselib_wrong=<n> poselib_ms_10pct=<ms> p4pf_ours_pct=<%> p4pf_ours_us=<us> p4pf_poselib_pct=<%>
    p4pf_poselib_us=<us>
(one line). Exit code 1 if a target of issue #13 is missed with --check
(>= 99 % correct at 10 %, no wrong pose).
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
THRESHOLD_PX = math.sqrt(10.0)
MIN_INLIERS = 12


def read_problems(path: Path, with_inlier_flag: bool) -> list[dict]:
    problems = []
    lines = path.read_text().splitlines()
    i = 0
    while i < len(lines):
        head = lines[i].split()
        assert head[0] == "problem", lines[i]
        pose = lines[i + 1].split()
        R = np.array([float(v) for v in pose[1:10]]).reshape(3, 3)
        t = np.array([float(v) for v in pose[11:14]])
        if with_inlier_flag:
            n = int(head[3])
            p = {"id": int(head[1]), "ratio": float(head[2]), "focal": float(head[4])}
        else:
            n = 4
            p = {"id": int(head[1]), "focal": float(head[2])}
        rows = np.array([[float(v) for v in lines[i + 2 + k].split()] for k in range(n)])
        p.update(R=R, t=t, x=rows[:, 0:2].copy(), X=rows[:, 2:5].copy())
        problems.append(p)
        i += 2 + n
    return problems


def rotation_error_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def run_poselib_ransac(poselib, problems: list[dict]) -> list[dict]:
    results = []
    for p in problems:
        camera = {"model": "PINHOLE", "width": 640, "height": 480, "params": [p["focal"], p["focal"], 320.0, 240.0]}
        t0 = time.perf_counter()
        pose, info = poselib.estimate_absolute_pose(p["x"], p["X"], camera, {"max_reproj_error": THRESHOLD_PX}, {})
        ms = 1000.0 * (time.perf_counter() - t0)
        R = pose.R
        center = -R.T @ pose.t
        gt_center = -p["R"].T @ p["t"]
        results.append(
            {
                "ratio": p["ratio"],
                "registered": info["num_inliers"] >= MIN_INLIERS,
                "rot_deg": rotation_error_deg(R, p["R"]),
                "pos_err": float(np.linalg.norm(center - gt_center)),
                "ms": ms,
            }
        )
    return results


def read_ours(path: Path) -> list[dict]:
    with path.open() as f:
        return [
            {
                "ratio": float(r["ratio"]),
                "registered": r["registered"] == "1",
                "rot_deg": float(r["rot_deg"]),
                "pos_err": float(r["pos_err"]),
                "ms": float(r["ms"]),
            }
            for r in csv.DictReader(f)
        ]


def summarize(results: list[dict], ratio: float) -> dict:
    rows = [r for r in results if abs(r["ratio"] - ratio) < 1e-9]
    correct = sum(r["registered"] and r["rot_deg"] <= 1.0 and r["pos_err"] <= 0.1 for r in rows)
    registered = sum(r["registered"] for r in rows)
    return {
        "n": len(rows),
        "correct_pct": 100.0 * correct / max(1, len(rows)),
        "wrong": registered - correct,
        "failed": len(rows) - registered,
        "median_ms": statistics.median(r["ms"] for r in rows) if rows else 0.0,
    }


def run_poselib_p4pf(poselib, problems: list[dict]) -> tuple[float, float]:
    hits, times = 0, []
    reps = 5
    for p in problems:
        t0 = time.perf_counter()
        for _ in range(reps):
            poses, focals = poselib.p4pf(p["x"], p["X"], True)
        times.append(1e6 * (time.perf_counter() - t0) / reps)
        f = p["focal"]
        for pose, focal in zip(poses, focals):
            if abs(focal - f) < 1e-4 * f and math.radians(rotation_error_deg(pose.R, p["R"])) < 1e-4:
                hits += 1
                break
    return 100.0 * hits / max(1, len(problems)), statistics.median(times)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin-dir", type=Path, default=ROOT / "plugins" / "build" / "bin" / "benchmark")
    parser.add_argument("--problems", type=int, default=200, help="RANSAC problems per inlier ratio")
    parser.add_argument("--p4pf-trials", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    args = parser.parse_args(argv)
    try:
        import poselib  # noqa: PLC0415 (optional dependency of the benchmark only)
    except ImportError:
        print("error: poselib not installed (pip install -r workflow/envs/requirements.txt)", file=sys.stderr)
        return 2
    tool = args.bin_dir / "bench_ransac"
    if not tool.exists():
        print(f"error: {tool} not found; build plugins first (make plugins)", file=sys.stderr)
        return 2

    ratios = [0.1, 0.15, 0.2, 0.3]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        cmd = [
            str(tool),
            "--out",
            str(out),
            "--problems",
            str(args.problems),
            "--p4pf_trials",
            str(args.p4pf_trials),
            "--seed",
            str(args.seed),
            "--ratios",
            *map(str, ratios),
        ]
        print("$", " ".join(cmd), flush=True)
        proc = subprocess.run(cmd, capture_output=True, text=True)
        sys.stdout.write(proc.stdout)
        if proc.returncode != 0:
            sys.stderr.write(proc.stderr)
            return proc.returncode
        problems = read_problems(out / "ransac_problems.txt", with_inlier_flag=True)
        ours = read_ours(out / "ransac_ours.csv")
        p4pf_problems = read_problems(out / "p4pf_problems.txt", with_inlier_flag=False)
        with (out / "p4pf_ours.csv").open() as f:
            p4pf_rows = list(csv.DictReader(f))

    print(
        f"\nData: {len(problems)} RANSAC problems ({args.problems} per inlier ratio), 200 unique matches, "
        "PINHOLE 640x480 f=800, 1 px noise, realistic co-visibility; "
        f"{len(p4pf_problems)} P4Pf problems, focal 0.1x-10x the prior."
    )
    print(
        f"Settings: threshold {THRESHOLD_PX:.3f} px, registered at >= {MIN_INLIERS} inliers; ours: defaults "
        "(P3P, co-visibility sampling, T = 10000, confidence 0.95, refinement, acceptance); PoseLib "
        f"{getattr(poselib, '__version__', '2.0.5')}: estimate_absolute_pose defaults."
    )
    theirs = run_poselib_ransac(poselib, problems)
    print(
        f"\n{'inliers':>8} | {'ours correct':>12} {'wrong':>5} {'failed':>6} {'ms':>7} | "
        f"{'PoseLib correct':>15} {'wrong':>5} {'failed':>6} {'ms':>7}"
    )
    summary = {}
    for ratio in ratios:
        a, b = summarize(ours, ratio), summarize(theirs, ratio)
        summary[ratio] = (a, b)
        print(
            f"{100 * ratio:7.0f}% | {a['correct_pct']:11.1f}% {a['wrong']:5d} {a['failed']:6d} {a['median_ms']:7.2f} | "
            f"{b['correct_pct']:14.1f}% {b['wrong']:5d} {b['failed']:6d} {b['median_ms']:7.2f}"
        )
    print("(ms: median time per problem, RANSAC + refinement)")

    ours_p4pf_pct = 100.0 * sum(r["success"] == "1" for r in p4pf_rows) / max(1, len(p4pf_rows))
    ours_p4pf_us = statistics.median(float(r["us"]) for r in p4pf_rows)
    pl_pct, pl_us = run_poselib_p4pf(poselib, p4pf_problems)
    print(
        f"\n{'P4Pf':>8} | {'success':>8} {'us/solve':>9}\n{'ours':>8} | {ours_p4pf_pct:7.2f}% {ours_p4pf_us:9.2f}\n"
        f"{'PoseLib':>8} | {pl_pct:7.2f}% {pl_us:9.2f}"
    )
    wrong_ours = sum(a["wrong"] for a, _ in summary.values())
    wrong_pl = sum(b["wrong"] for _, b in summary.values())
    a10, b10 = summary[0.1]
    print(
        f"problems={len(problems)} ours_correct_10pct={a10['correct_pct']:.1f} ours_wrong={wrong_ours} "
        f"ours_ms_10pct={a10['median_ms']:.2f} poselib_correct_10pct={b10['correct_pct']:.1f} "
        f"poselib_wrong={wrong_pl} poselib_ms_10pct={b10['median_ms']:.2f} p4pf_ours_pct={ours_p4pf_pct:.2f} "
        f"p4pf_ours_us={ours_p4pf_us:.2f} p4pf_poselib_pct={pl_pct:.2f} p4pf_poselib_us={pl_us:.2f}"
    )
    if args.check and (a10["correct_pct"] < 99.0 or wrong_ours > 0):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
