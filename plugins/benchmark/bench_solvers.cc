// Benchmark of the minimal pose solvers on the shared problem generator
// (benchmark/problem_generator.h).
//
// P3P and P6P-DLT: mean number of solutions, ground-truth hit rate (within
// 1e-6) and median runtime per call.
//
// P4Pf, side by side on identical problems (issue #13): the three solvers of
// solvers/p4pf.h (minimal = P4PfMinimal, the default; macaulay =
// P4PfClosedForm; search = P4Pf; and minimal1 = P4PfMinimal with one
// Levenberg-Marquardt polishing iteration), 4 correspondences in units of the prior
// focal, true focal log-uniform in [0.1, 10] priors, image half-width 0.42
// priors (COLMAP's prior 1.2 max(w, h), so the field of view follows the
// focal), pixel noise 0, 0.5 and 1 px at an 800 px prior. ns/solve: thread
// CPU time of a pass over all problems divided by their number, the fastest
// of --reps passes, the solvers interleaved (the machine is shared: compare
// the ratios to macaulay, the solver this one replaces). Success: at 0 px a solution within 1e-6
// (rotation, rad; focal, relative) and 1e-5 (camera centre; depths 2-10) of the truth, with noise a
// solution within 5% focal and 1 degree rotation. Then the localizer's path for a guessed camera:
// EstimateAbsolutePoseHybrid at the default options (RANSAC with P4Pf, refinement,
// acceptance) on MakeRealisticProblem (200 matches, 30% inliers, realistic co-visibility, PINHOLE
// 640x480 focal 800) with the prior focal = true / factor, factor log-uniform in [0.1, 10];
// correct: rotation <= 1 deg, centre <= 0.1, focal within 2%. With --p4pf_out DIR the P4Pf problems
// are written to DIR/p4pf_<noise>px.txt (tests/benchmarks/bench_p4pf.py runs PoseLib on them).
//
//   bench_solvers [--trials N] [--p4pf_trials N] [--ransac_problems N] [--reps R] [--seed S]
//                 [--p4pf_out DIR]
// Last line: p3p_us=... p6p_us=... then per P4Pf solver <solver>_ns=,
// <solver>_exact_pct=, <solver>_close_05px_pct=, <solver>_close_1px_pct=,
// <solver>_ransac_correct_pct_<noise>px=, <solver>_ransac_ms=.
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "benchmark/problem_generator.h"
#include "hybridmap/estimators/absolute_pose.h"
#include "hybridmap/solvers/p3p.h"
#include "hybridmap/solvers/p4pf.h"
#include "hybridmap/solvers/p6p_dlt.h"
#include "hybridmap/util/cli.h"

namespace hybridmap {
namespace {

struct Figures {
  double mean_solutions = 0, hit_rate = 0, median_us = 0;
};

template <typename Solve>
Figures Bench(int trials, const Solve& solve) {
  std::vector<double> times;
  int hits = 0;
  long solutions = 0;
  for (int t = 0; t < trials; ++t) {
    int n = 0;
    bool hit = false;
    const double us = solve(t, &n, &hit);
    times.push_back(us);
    hits += hit;
    solutions += n;
  }
  std::nth_element(times.begin(), times.begin() + times.size() / 2, times.end());
  return {static_cast<double>(solutions) / trials, static_cast<double>(hits) / trials,
          times[times.size() / 2]};
}

// CPU time of this thread, ns: on the shared 2-core machine wall time counts
// other processes' time slices; the solvers' cost is their CPU time.
double ThreadCpuNs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e9 * static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec);
}

double Us(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - a).count();
}

// The P4Pf solvers of solvers/p4pf.h by their P4PfOptions::solver names, at
// their defaults, and the minimal one with one Levenberg-Marquardt polishing
// iteration ("minimal1", minimal_polish_iterations 1).
constexpr int kNumP4PfVariants = 4;
const char* const kP4PfSolvers[kNumP4PfVariants] = {"minimal", "macaulay", "search", "minimal1"};

P4PfOptions P4PfVariant(const std::string& name) {
  P4PfOptions options;
  options.solver = name == "minimal1" ? "minimal" : name;
  if (name == "minimal1") options.minimal_polish_iterations = 1;
  return options;
}

int SolveP4Pf(const testing::SyntheticPoseProblem& p, const P4PfOptions& options,
              std::vector<CameraPoseFocal>* sols) {
  if (options.solver == "minimal") return P4PfMinimal(p.points2D, p.points3D, sols, options);
  if (options.solver == "macaulay") return P4PfClosedForm(p.points2D, p.points3D, sols, options);
  return P4Pf(p.points2D, p.points3D, sols, options);
}

bool P4PfSuccess(const std::vector<CameraPoseFocal>& sols, const testing::SyntheticPoseProblem& p,
                 bool exact) {
  for (const auto& s : sols) {
    const double rot = RotationErrorRad(s.cam_from_world.rotation, p.cam_from_world.rotation);
    const double focal = std::abs(s.focal - p.focal) / p.focal;
    if (exact && rot < 1e-6 && focal < 1e-6 &&
        (s.cam_from_world.Center() - p.cam_from_world.Center()).norm() < 1e-5)
      return true;
    if (!exact && rot < M_PI / 180.0 && focal < 0.05) return true;
  }
  return false;
}

void WriteP4PfProblems(const std::string& path,
                       const std::vector<testing::SyntheticPoseProblem>& ps) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("bench_solvers: cannot write " + path);
  out << std::setprecision(17);
  for (size_t k = 0; k < ps.size(); ++k) {
    const auto& p = ps[k];
    out << "problem " << k << ' ' << p.focal << '\n';
    out << "R";
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) out << ' ' << p.cam_from_world.rotation(r, c);
    const auto& t = p.cam_from_world.translation;
    out << " t " << t.x() << ' ' << t.y() << ' ' << t.z() << '\n';
    for (int i = 0; i < 4; ++i)
      out << p.points2D[i].x() << ' ' << p.points2D[i].y() << ' ' << p.points3D[i].x() << ' '
          << p.points3D[i].y() << ' ' << p.points3D[i].z() << '\n';
  }
}

void BenchP4Pf(int trials, int ransac_problems, int reps, uint64_t seed, const std::string& out_dir,
               std::ostringstream* last) {
  const double kPriorPx = 800.0;
  const double noises_px[] = {0.0, 0.5, 1.0};
  std::vector<P4PfOptions> variants;
  for (const char* name : kP4PfSolvers) variants.push_back(P4PfVariant(name));
  std::printf(
      "\nP4Pf: %d problems per noise level, focal log-uniform 0.1x-10x the prior, image "
      "half-width 0.42 priors, noise in px at a %.0f px prior; ns/solve: thread CPU time, "
      "fastest of %d interleaved passes\n",
      trials, kPriorPx, reps);
  std::printf("%-9s %6s %9s %10s %10s %9s\n", "solver", "noise", "success", "solutions", "ns/solve",
              "vs macaulay");
  std::mt19937 rng(static_cast<uint32_t>(seed) + 101);
  std::uniform_real_distribution<double> ulog(std::log(0.1), std::log(10.0));
  double ns_at0[kNumP4PfVariants] = {};
  double success[kNumP4PfVariants][3];
  for (int n = 0; n < 3; ++n) {
    std::vector<testing::SyntheticPoseProblem> problems;
    for (int k = 0; k < trials; ++k) {
      const double f = std::exp(ulog(rng));
      problems.push_back(
          testing::MakePoseProblem(4, &rng, f, noises_px[n] / kPriorPx, std::min(0.42 / f, 1.5)));
    }
    if (!out_dir.empty()) {
      char name[64];
      std::snprintf(name, sizeof(name), "/p4pf_%.1fpx.txt", noises_px[n]);
      WriteP4PfProblems(out_dir + name, problems);
    }
    double best_ns[kNumP4PfVariants] = {1e30, 1e30, 1e30, 1e30};
    std::vector<CameraPoseFocal> sols;
    for (int r = 0; r < reps; ++r) {
      for (int s = 0; s < kNumP4PfVariants; ++s) {
        const double t0 = ThreadCpuNs();
        long count = 0;
        for (const auto& p : problems) count += SolveP4Pf(p, variants[s], &sols);
        const double ns = (ThreadCpuNs() - t0) / trials;
        if (count < 0) std::printf("unreachable\n");  // keeps the loop from being elided
        best_ns[s] = std::min(best_ns[s], ns);
      }
    }
    for (int s = 0; s < kNumP4PfVariants; ++s) {
      int hits = 0;
      long num_solutions = 0;
      for (const auto& p : problems) {
        num_solutions += SolveP4Pf(p, variants[s], &sols);
        hits += P4PfSuccess(sols, p, noises_px[n] == 0.0);
      }
      success[s][n] = 100.0 * hits / trials;
      if (n == 0) ns_at0[s] = best_ns[s];
      std::printf("%-9s %5.1fpx %8.2f%% %10.2f %10.0f %9.2fx\n", kP4PfSolvers[s], noises_px[n],
                  success[s][n], static_cast<double>(num_solutions) / trials, best_ns[s],
                  best_ns[s] / best_ns[1]);
    }
  }
  // RANSAC + refinement, as the localizer runs it for a guessed camera.
  std::printf(
      "\nRANSAC + refinement (EstimateAbsolutePoseHybrid, defaults, unknown focal): %d "
      "problems per noise level, 200 matches, 30%% inliers, prior = true focal / factor, "
      "factor log-uniform 0.1-10\n",
      ransac_problems);
  std::printf("%-9s %6s %9s %6s %7s %10s\n", "solver", "noise", "correct", "wrong", "failed",
              "median_ms");
  double ransac_correct[kNumP4PfVariants][3], ransac_ms[kNumP4PfVariants] = {};
  for (int n = 0; n < 3; ++n) {
    std::mt19937 prng(static_cast<uint32_t>(seed) + 202 + n);
    testing::RealisticProblemOptions po;
    po.inlier_ratio = 0.3;
    po.noise_px = noises_px[n];
    std::vector<testing::SyntheticHybridProblem> problems;
    std::vector<double> factors;
    for (int k = 0; k < ransac_problems; ++k) {
      problems.push_back(testing::MakeRealisticProblem(&prng, po));
      factors.push_back(std::exp(ulog(prng)));
    }
    for (int s = 0; s < kNumP4PfVariants; ++s) {
      AbsolutePoseOptions pose_options;
      pose_options.p4pf = variants[s];
      int correct = 0, wrong = 0, failed = 0;
      std::vector<double> times;
      for (int k = 0; k < ransac_problems; ++k) {
        const auto& p = problems[k];
        pose_options.ransac.random_seed = static_cast<uint64_t>(k);
        const auto t0 = std::chrono::steady_clock::now();
        const auto r = EstimateAbsolutePoseHybrid(
            pose_options, p.matches, testing::MakePinhole(p.focal / factors[k]), false);
        times.push_back(Us(t0) / 1000.0);
        const bool ok =
            RotationErrorRad(r.cam_from_world.rotation, p.cam_from_world.rotation) <= M_PI / 180 &&
            (r.cam_from_world.Center() - p.cam_from_world.Center()).norm() <= 0.1 &&
            std::abs(r.focal_px - p.focal) <= 0.02 * p.focal;
        if (!r.success) {
          ++failed;
        } else if (ok) {
          ++correct;
        } else {
          ++wrong;
        }
      }
      std::nth_element(times.begin(), times.begin() + times.size() / 2, times.end());
      ransac_correct[s][n] = 100.0 * correct / ransac_problems;
      if (n == 2) ransac_ms[s] = times[times.size() / 2];
      std::printf("%-9s %5.1fpx %8.1f%% %6d %7d %10.2f\n", kP4PfSolvers[s], noises_px[n],
                  ransac_correct[s][n], wrong, failed, times[times.size() / 2]);
    }
  }
  *last << std::setprecision(2);
  for (int s = 0; s < kNumP4PfVariants; ++s) {
    const std::string name = std::string("p4pf_") + kP4PfSolvers[s];
    *last << ' ' << name << "_ns=" << std::setprecision(0) << ns_at0[s] << std::setprecision(2)
          << ' ' << name << "_exact_pct=" << success[s][0] << ' ' << name
          << "_close_05px_pct=" << success[s][1] << ' ' << name
          << "_close_1px_pct=" << success[s][2] << ' ' << name
          << "_ransac_correct_pct_0px=" << ransac_correct[s][0] << ' ' << name
          << "_ransac_correct_pct_1px=" << ransac_correct[s][2] << ' ' << name
          << "_ransac_ms_1px=" << ransac_ms[s];
  }
}

void RunBench(int argc, char** argv) {
  int trials = 2000;
  int p4pf_trials = 5000;
  int ransac_problems = 60;
  int reps = 5;
  uint64_t seed = 0;
  std::string p4pf_out;
  ArgParser args("bench_solvers",
                 "Solution counts, ground-truth hit rates and runtimes of P3P, P6P and the P4Pf "
                 "solvers side by side (then RANSAC with each P4Pf solver).");
  args.Add("trials", &trials, "random problems per solver");
  args.Add("p4pf_trials", &p4pf_trials, "P4Pf problems per noise level");
  args.Add("ransac_problems", &ransac_problems,
           "RANSAC problems (guessed camera) per noise level and P4Pf solver");
  args.Add("reps", &reps, "timed passes over the P4Pf problems (the fastest is reported)");
  args.Add("seed", &seed, "seed of the problem generator");
  args.Add("p4pf_out", &p4pf_out, "folder for the P4Pf problem files (empty: none)");
  if (!args.Parse(argc, argv)) return;
  if (trials < 1 || p4pf_trials < 1 || ransac_problems < 1 || reps < 1)
    throw std::invalid_argument(
        "bench_solvers: --trials, --p4pf_trials, --ransac_problems and "
        "--reps must be >= 1");
  std::mt19937 rng(static_cast<uint32_t>(seed));
  const Figures p3p = Bench(trials, [&](int, int* n, bool* hit) {
    const auto p = testing::MakePoseProblem(3, &rng);
    std::vector<CameraPose> poses;
    const auto t0 = std::chrono::steady_clock::now();
    *n = P3P(p.bearings, p.points3D, &poses);
    const double us = Us(t0);
    for (const auto& pose : poses) *hit |= testing::PoseError(pose, p.cam_from_world) < 1e-6;
    return us;
  });
  const Figures p6p = Bench(trials, [&](int, int* n, bool* hit) {
    const auto p = testing::MakePoseProblem(6, &rng, 800.0);
    std::vector<ProjectionMatrix> Ps;
    const auto t0 = std::chrono::steady_clock::now();
    *n = P6PDLT(p.points2D, p.points3D, &Ps);
    const double us = Us(t0);
    Eigen::Matrix3d K;
    CameraPose pose;
    if (*n == 1 && DecomposeProjectionMatrix(Ps[0], &K, &pose))
      *hit = testing::PoseError(pose, p.cam_from_world) < 1e-6 &&
             std::abs(K(0, 0) - 800.0) < 1e-6 * 800.0;
    return us;
  });
  for (const auto& [name, f] : {std::make_pair("P3P", p3p), std::make_pair("P6P DLT", p6p)}) {
    std::printf("%-8s solutions %.2f  ground truth %.2f%%  median %.2f us\n", name,
                f.mean_solutions, 100.0 * f.hit_rate, f.median_us);
  }
  std::ostringstream last;
  last << std::fixed << std::setprecision(3) << "p3p_us=" << p3p.median_us
       << " p6p_us=" << p6p.median_us;
  BenchP4Pf(p4pf_trials, ransac_problems, reps, seed, p4pf_out, &last);
  std::printf("%s\n", last.str().c_str());
}

}  // namespace
}  // namespace hybridmap

int main(int argc, char** argv) {
  return hybridmap::RunTool("bench_solvers", [&] { hybridmap::RunBench(argc, argv); });
}
