// RANSAC and P4Pf benchmark on synthetic problems with known ground truth,
// written to files so that tests/benchmarks/bench_ransac.py runs PoseLib on
// the very same problems.
//
// RANSAC problems: benchmark/problem_generator.h MakeRealisticProblem (unique
// matches, realistic co-visibility: half of the wrong matches share images
// with the inliers), PINHOLE 640x480 focal 800, 1 px noise; solved with
// EstimateAbsolutePoseHybrid at the default AbsolutePoseOptions (P3P, known
// focal, co-visibility sampling, refinement, acceptance checks).
// Correct: rotation error <= 1 deg and camera centre error <= 0.1 (scene
// depths 2-10). Registered: success with >= min_num_inliers (12) inliers.
//
// P4Pf problems (the default solver of P4PfOptions, P4PfMinimal): 4 exact correspondences in units
// of the prior focal (image half-width 0.42 prior focals, as for COLMAP's guess 1.2 max(w, h)),
// true focal log-uniform in [0.1, 10] priors, field of view following it. Success: a solution with
// focal within 1e-4 (relative) and rotation within 1e-4 rad of the truth.
//
//   bench_ransac --out DIR [--problems N] [--ratios 0.1 0.15 ...] [--p4pf_trials N] [--seed S]
// Writes DIR/ransac_problems.txt, DIR/ransac_ours.csv, DIR/p4pf_problems.txt,
// DIR/p4pf_ours.csv. Last line: key=value summary.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "benchmark/problem_generator.h"
#include "hybridmap/estimators/absolute_pose.h"
#include "hybridmap/solvers/p4pf.h"
#include "hybridmap/util/cli.h"

namespace hybridmap {
namespace {

double Ms(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
}

void WritePose(std::ofstream& out, const CameraPose& pose) {
  out << "R";
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out << ' ' << pose.rotation(r, c);
  out << " t " << pose.translation.x() << ' ' << pose.translation.y() << ' ' << pose.translation.z()
      << '\n';
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

void RunBench(int argc, char** argv) {
  std::string out_dir;
  int problems = 200;
  int p4pf_trials = 2000;
  uint64_t seed = 0;
  std::vector<std::string> ratio_args;
  ArgParser args("bench_ransac",
                 "RANSAC (P3P, realistic co-visibility) and P4Pf on synthetic problems; writes "
                 "them for PoseLib.");
  args.Add("out", &out_dir, "output folder for the problem and result files", true);
  args.Add("problems", &problems, "RANSAC problems per inlier ratio");
  args.Add("ratios", &ratio_args, "inlier ratios of the unique matches (default 0.1 0.15 0.2 0.3)");
  args.Add("p4pf_trials", &p4pf_trials, "P4Pf problems");
  args.Add("seed", &seed, "seed of the problem generator");
  if (!args.Parse(argc, argv)) return;
  std::vector<double> ratios = {0.1, 0.15, 0.2, 0.3};
  if (!ratio_args.empty()) {
    ratios.clear();
    for (const auto& r : ratio_args) ratios.push_back(std::stod(r));
  }
  std::ofstream problems_file(out_dir + "/ransac_problems.txt");
  std::ofstream ours(out_dir + "/ransac_ours.csv");
  if (!problems_file || !ours) throw std::runtime_error("bench_ransac: cannot write to " + out_dir);
  problems_file << std::setprecision(17);
  ours << "id,ratio,registered,num_inliers,rot_deg,pos_err,ms,trials\n";
  std::mt19937 rng(static_cast<uint32_t>(seed));
  AbsolutePoseOptions options;
  int id = 0;
  std::printf("RANSAC (ours, defaults): %d problems per ratio, 200 unique matches, 1 px noise\n",
              problems);
  std::printf("%6s %9s %7s %8s %9s %9s\n", "ratio", "correct", "wrong", "failed", "median_ms",
              "mean_trials");
  int total_wrong = 0;
  double correct_at_10 = -1.0;
  for (const double ratio : ratios) {
    testing::RealisticProblemOptions po;
    po.inlier_ratio = ratio;
    int correct = 0, wrong = 0, failed = 0;
    double trials = 0;
    std::vector<double> times;
    for (int k = 0; k < problems; ++k, ++id) {
      const auto p = testing::MakeRealisticProblem(&rng, po);
      const auto& m = p.matches;
      problems_file << "problem " << id << ' ' << ratio << ' ' << m.points2D.size() << ' '
                    << p.focal << " 640 480 320 240\n";
      WritePose(problems_file, p.cam_from_world);
      for (size_t i = 0; i < m.points2D.size(); ++i) {
        problems_file << m.points2D[i].x() << ' ' << m.points2D[i].y() << ' ' << m.points3D[i].x()
                      << ' ' << m.points3D[i].y() << ' ' << m.points3D[i].z() << ' '
                      << int(p.is_inlier[i]) << '\n';
      }
      options.ransac.random_seed = static_cast<uint64_t>(id);
      const auto t0 = std::chrono::steady_clock::now();
      const auto r = EstimateAbsolutePoseHybrid(options, m, testing::MakePinhole(p.focal), true);
      const double ms = Ms(t0);
      times.push_back(ms);
      trials += static_cast<double>(r.num_trials);
      const bool registered =
          r.success && r.num_inliers >= static_cast<size_t>(options.ransac.min_num_inliers);
      const double rot =
          RotationErrorRad(r.cam_from_world.rotation, p.cam_from_world.rotation) * 180.0 / M_PI;
      const double pos = (r.cam_from_world.Center() - p.cam_from_world.Center()).norm();
      const bool ok = rot <= 1.0 && pos <= 0.1;
      if (!registered) {
        ++failed;
      } else if (ok) {
        ++correct;
      } else {
        ++wrong;
      }
      ours << id << ',' << ratio << ',' << int(registered) << ',' << r.num_inliers << ',' << rot
           << ',' << pos << ',' << ms << ',' << r.num_trials << '\n';
    }
    total_wrong += wrong;
    if (std::abs(ratio - 0.1) < 1e-9) correct_at_10 = 100.0 * correct / problems;
    std::printf("%6.2f %8.1f%% %7d %8d %9.2f %11.0f\n", ratio, 100.0 * correct / problems, wrong,
                failed, Median(times), trials / problems);
  }

  // P4Pf.
  std::ofstream p4pf_file(out_dir + "/p4pf_problems.txt");
  std::ofstream p4pf_ours(out_dir + "/p4pf_ours.csv");
  p4pf_file << std::setprecision(17);
  p4pf_ours << "id,focal,success,us\n";
  std::uniform_real_distribution<double> ulog(std::log(0.1), std::log(10.0));
  int hits = 0;
  std::vector<double> us;
  const P4PfOptions p4pf_options;
  for (int k = 0; k < p4pf_trials; ++k) {
    const double f = std::exp(ulog(rng));
    const auto p = testing::MakePoseProblem(4, &rng, f, 0.0, std::min(0.42 / f, 1.5));
    p4pf_file << "problem " << k << ' ' << f << '\n';
    WritePose(p4pf_file, p.cam_from_world);
    for (int i = 0; i < 4; ++i)
      p4pf_file << p.points2D[i].x() << ' ' << p.points2D[i].y() << ' ' << p.points3D[i].x() << ' '
                << p.points3D[i].y() << ' ' << p.points3D[i].z() << '\n';
    std::vector<CameraPoseFocal> sols;
    const int reps = 5;
    const auto t0 = std::chrono::steady_clock::now();
    for (int r = 0; r < reps; ++r) P4PfMinimal(p.points2D, p.points3D, &sols, p4pf_options);
    const double t_us = 1000.0 * Ms(t0) / reps;
    bool hit = false;
    for (const auto& s : sols) {
      hit |= std::abs(s.focal - f) < 1e-4 * f &&
             RotationErrorRad(s.cam_from_world.rotation, p.cam_from_world.rotation) < 1e-4;
    }
    hits += hit;
    us.push_back(t_us);
    p4pf_ours << k << ',' << f << ',' << int(hit) << ',' << t_us << '\n';
  }
  std::printf(
      "P4Pf (ours): %d problems, focal 0.1x-10x the prior: %.2f%% success, median %.2f us\n",
      p4pf_trials, 100.0 * hits / std::max(1, p4pf_trials), Median(us));
  std::printf("ransac_correct_at_10pct=%.1f ransac_wrong=%d p4pf_success_pct=%.2f p4pf_us=%.2f\n",
              correct_at_10, total_wrong, 100.0 * hits / std::max(1, p4pf_trials), Median(us));
}

}  // namespace
}  // namespace hybridmap

int main(int argc, char** argv) {
  return hybridmap::RunTool("bench_ransac", [&] { hybridmap::RunBench(argc, argv); });
}
