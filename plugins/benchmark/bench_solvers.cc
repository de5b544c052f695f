// Benchmark of the minimal pose solvers on the shared problem generator
// (benchmark/problem_generator.h): mean number of solutions, ground-truth hit rate
// (pose, and focal for P4Pf, within 1e-6) and median runtime per call.
//
//   bench_solvers [--trials N] [--seed S]
// Last line: p3p_us=<median> p4pf_us=<median> p6p_us=<median>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <vector>

#include "benchmark/problem_generator.h"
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

double Us(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - a).count();
}

void RunBench(int argc, char** argv) {
  int trials = 2000;
  uint64_t seed = 0;
  ArgParser args("bench_solvers",
                 "Solution counts, ground-truth hit rates and median runtimes of P3P, P4Pf, P6P.");
  args.Add("trials", &trials, "random problems per solver");
  args.Add("seed", &seed, "seed of the problem generator");
  if (!args.Parse(argc, argv)) return;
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
  std::uniform_real_distribution<double> uf(0.4, 2.5);
  const Figures p4pf = Bench(trials, [&](int, int* n, bool* hit) {
    const double f = uf(rng);
    const auto p = testing::MakePoseProblem(4, &rng, f);
    std::vector<CameraPoseFocal> sols;
    const auto t0 = std::chrono::steady_clock::now();
    *n = P4Pf(p.points2D, p.points3D, &sols);
    const double us = Us(t0);
    for (const auto& s : sols)
      *hit |= testing::PoseError(s.cam_from_world, p.cam_from_world) < 1e-6 &&
              std::abs(s.focal - f) < 1e-6 * f;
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
  for (const auto& [name, f] :
       {std::make_pair("P3P", p3p), std::make_pair("P4Pf", p4pf), std::make_pair("P6P DLT", p6p)}) {
    std::printf("%-8s solutions %.2f  ground truth %.2f%%  median %.2f us\n", name,
                f.mean_solutions, 100.0 * f.hit_rate, f.median_us);
  }
  std::printf("p3p_us=%.3f p4pf_us=%.3f p6p_us=%.3f\n", p3p.median_us, p4pf.median_us,
              p6p.median_us);
}

}  // namespace
}  // namespace hybridmap

int main(int argc, char** argv) {
  return hybridmap::RunTool("bench_solvers", [&] { hybridmap::RunBench(argc, argv); });
}
