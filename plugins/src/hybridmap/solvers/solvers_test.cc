// Minimal solvers against random exact configurations (noise-free), plus
// degenerate input. Success rates and mean runtimes are printed.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "benchmark/problem_generator.h"
#include "hybridmap/solvers/p3p.h"
#include "hybridmap/solvers/p4pf.h"
#include "hybridmap/solvers/p6p_dlt.h"

namespace hybridmap {
namespace {

using testing::MakePoseProblem;
using testing::PoseError;

double Seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

TEST(PolynomialRoots, Quartic) {
  // (x - 1)(x + 2)(x - 3)(x^2 + 1) has three real roots; use a quartic:
  // (x - 1)(x + 2)(x - 3)(x - 0.5) = x^4 - 2.5x^3 - 4x^2 + 8.5x - 3
  std::vector<double> roots;
  ASSERT_EQ(SolveRealPolynomialRoots({-3.0, 8.5, -4.0, -2.5, 1.0}, &roots), 4);
  std::sort(roots.begin(), roots.end());
  EXPECT_NEAR(roots[0], -2.0, 1e-12);
  EXPECT_NEAR(roots[1], 0.5, 1e-12);
  EXPECT_NEAR(roots[2], 1.0, 1e-12);
  EXPECT_NEAR(roots[3], 3.0, 1e-12);
  // x^2 + 1: no real root; zero polynomial: none.
  EXPECT_EQ(SolveRealPolynomialRoots({1.0, 0.0, 1.0}, &roots), 0);
  EXPECT_EQ(SolveRealPolynomialRoots({0.0, 0.0, 0.0}, &roots), 0);
}

TEST(P3P, RandomExactConfigurations) {
  std::mt19937 rng(42);
  const int kTrials = 20000;
  int success = 0, total_solutions = 0;
  double time = 0.0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const auto problem = MakePoseProblem(3, &rng);
    std::vector<CameraPose> poses;
    const auto t0 = std::chrono::steady_clock::now();
    const int n = P3P(problem.bearings, problem.points3D, &poses);
    time += Seconds(t0, std::chrono::steady_clock::now());
    total_solutions += n;
    double best = std::numeric_limits<double>::infinity();
    for (const auto& pose : poses) best = std::min(best, PoseError(pose, problem.cam_from_world));
    if (best < 1e-6) ++success;
    // Every returned solution reprojects the three points exactly.
    for (const auto& pose : poses) {
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d p = pose.Transform(problem.points3D[i]).normalized();
        EXPECT_LT((p - problem.bearings[i]).norm(), 1e-6);
      }
    }
  }
  const double rate = static_cast<double>(success) / kTrials;
  std::printf(
      "[P3P] ground truth found (pose error < 1e-6) in %d / %d trials (%.3f%%), "
      "mean %.2f solutions, mean %.2f us per call\n",
      success, kTrials, 100.0 * rate, static_cast<double>(total_solutions) / kTrials,
      1e6 * time / kTrials);
  EXPECT_GE(rate, 0.995);
}

TEST(P3P, WideFieldOfViewAndFarPoints) {
  std::mt19937 rng(7);
  int success = 0;
  const int kTrials = 2000;
  for (int trial = 0; trial < kTrials; ++trial) {
    const auto problem = MakePoseProblem(3, &rng, 1.0, 0.0, /*half_fov_tan=*/1.5, 1.0, 100.0);
    std::vector<CameraPose> poses;
    P3P(problem.bearings, problem.points3D, &poses);
    for (const auto& pose : poses) {
      if (PoseError(pose, problem.cam_from_world) < 1e-6) {
        ++success;
        break;
      }
    }
  }
  std::printf("[P3P wide fov] %d / %d\n", success, kTrials);
  EXPECT_GE(success, 0.99 * kTrials);
}

TEST(P3P, DegenerateInput) {
  std::mt19937 rng(1);
  auto problem = MakePoseProblem(3, &rng);
  std::vector<CameraPose> poses;
  // Collinear world points.
  auto collinear = problem.points3D;
  collinear[2] = collinear[0] + 2.0 * (collinear[1] - collinear[0]);
  EXPECT_EQ(P3P(problem.bearings, collinear, &poses), 0);
  // Coincident points.
  auto coincident = problem.points3D;
  coincident[1] = coincident[0];
  EXPECT_EQ(P3P(problem.bearings, coincident, &poses), 0);
  // Parallel bearings.
  auto bearings = problem.bearings;
  bearings[1] = bearings[0];
  EXPECT_EQ(P3P(bearings, problem.points3D, &poses), 0);
  // Non-finite, zero and too few inputs.
  bearings = problem.bearings;
  bearings[2].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(P3P(bearings, problem.points3D, &poses), 0);
  bearings = problem.bearings;
  bearings[0].setZero();
  EXPECT_EQ(P3P(bearings, problem.points3D, &poses), 0);
  EXPECT_EQ(P3P({problem.bearings[0]}, {problem.points3D[0]}, &poses), 0);
  EXPECT_TRUE(poses.empty());
}

TEST(P4Pf, RandomExactConfigurations) {
  std::mt19937 rng(43);
  std::uniform_real_distribution<double> uf(0.4, 2.5);
  const int kTrials = 2000;
  int success = 0, total_solutions = 0;
  double time = 0.0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const double focal = uf(rng);
    const auto problem = MakePoseProblem(4, &rng, focal);
    std::vector<CameraPoseFocal> solutions;
    const auto t0 = std::chrono::steady_clock::now();
    P4PfOptions search_range;  // the focal search's range before issue #13
    search_range.min_focal = 0.2;
    search_range.max_focal = 5.0;
    const int n = P4Pf(problem.points2D, problem.points3D, &solutions, search_range);
    time += Seconds(t0, std::chrono::steady_clock::now());
    total_solutions += n;
    for (const auto& s : solutions) {
      if (PoseError(s.cam_from_world, problem.cam_from_world) < 1e-6 &&
          std::abs(s.focal - focal) < 1e-6 * focal) {
        ++success;
        break;
      }
    }
  }
  const double rate = static_cast<double>(success) / kTrials;
  std::printf(
      "[P4Pf] ground truth found (pose and focal error < 1e-6) in %d / %d trials (%.2f%%), "
      "mean %.2f solutions, mean %.1f us per call\n",
      success, kTrials, 100.0 * rate, static_cast<double>(total_solutions) / kTrials,
      1e6 * time / kTrials);
  EXPECT_GE(rate, 0.98);
}

TEST(P4Pf, DegenerateInputAndOptions) {
  std::mt19937 rng(2);
  auto problem = MakePoseProblem(4, &rng, 1.3);
  std::vector<CameraPoseFocal> solutions;
  auto collinear = problem.points3D;
  for (int i = 1; i < 4; ++i) collinear[i] = collinear[0] + i * Eigen::Vector3d(1, 2, 3);
  EXPECT_EQ(P4Pf(problem.points2D, collinear, &solutions), 0);
  auto nan2D = problem.points2D;
  nan2D[3].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(P4Pf(nan2D, problem.points3D, &solutions), 0);
  EXPECT_EQ(P4Pf({problem.points2D[0]}, {problem.points3D[0]}, &solutions), 0);
  P4PfOptions options;
  options.max_focal = 0.01;  // below min_focal
  EXPECT_THROW(options.Check(), std::invalid_argument);
  P4PfOptions().Check();
}

// Closed-form P4Pf over the focal range of issue #13: true focal 0.1x-10x
// the prior, a fixed image (half-width 0.42 priors, as for COLMAP's guess
// 1.2 max(w, h)) so that the field of view follows the focal.
TEST(P4PfClosedForm, FocalsFromATenthToTenTimesThePrior) {
  std::mt19937 rng(47);
  std::uniform_real_distribution<double> ulog(std::log(0.1), std::log(10.0));
  const int kTrials = 4000;
  int success = 0;
  double time = 0.0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const double focal = std::exp(ulog(rng));
    const auto problem = MakePoseProblem(4, &rng, focal, 0.0, std::min(0.42 / focal, 1.5));
    std::vector<CameraPoseFocal> solutions;
    const auto t0 = std::chrono::steady_clock::now();
    P4PfClosedForm(problem.points2D, problem.points3D, &solutions);
    time += Seconds(t0, std::chrono::steady_clock::now());
    for (const auto& s : solutions) {
      if (RotationErrorRad(s.cam_from_world.rotation, problem.cam_from_world.rotation) < 1e-4 &&
          std::abs(s.focal - focal) < 1e-4 * focal) {
        ++success;
        break;
      }
    }
  }
  const double rate = static_cast<double>(success) / kTrials;
  std::printf(
      "[P4PfClosedForm] ground truth (rotation 1e-4 rad, focal 1e-4) in %d / %d (%.2f%%), mean "
      "%.1f us\n",
      success, kTrials, 100.0 * rate, 1e6 * time / kTrials);
  EXPECT_GE(rate, 0.995);
}

TEST(P4PfClosedForm, NoisyPointsAndDegenerateInput) {
  std::mt19937 rng(5);
  // 1 px noise at a 800 px prior: the pose is close, not exact; as often as
  // with the focal search (the minimal problem's own noise sensitivity).
  int close = 0, close_search = 0;
  auto is_close = [](const std::vector<CameraPoseFocal>& sols,
                     const testing::SyntheticPoseProblem& p) {
    for (const auto& s : sols) {
      if (std::abs(s.focal - p.focal) < 0.1 * p.focal &&
          RotationErrorRad(s.cam_from_world.rotation, p.cam_from_world.rotation) < 0.05)
        return true;
    }
    return false;
  };
  for (int trial = 0; trial < 200; ++trial) {
    const auto problem = MakePoseProblem(4, &rng, 1.3, 1.0 / 800.0, 0.35);
    std::vector<CameraPoseFocal> solutions;
    P4PfClosedForm(problem.points2D, problem.points3D, &solutions);
    close += is_close(solutions, problem);
    P4Pf(problem.points2D, problem.points3D, &solutions);
    close_search += is_close(solutions, problem);
  }
  // The least-squares null vector of the 4-quadric system is sensitive to
  // noise (its gap to the next singular value is 1e-5..1e-7): about half the
  // noisy minimal samples give a close pose, where the focal search gives 95%.
  // RANSAC pays with about twice the trials (ransac_test: HybridRANSAC,
  // RealisticRANSAC.UnknownFocalFarFromThePrior).
  std::printf(
      "[P4PfClosedForm] 1 px noise: close (focal 10%%, rotation 0.05 rad) in %d / 200, focal "
      "search %d\n",
      close, close_search);
  EXPECT_GE(close, 80);
  auto problem = MakePoseProblem(4, &rng, 1.3);
  std::vector<CameraPoseFocal> solutions;
  auto collinear = problem.points3D;
  for (int i = 1; i < 4; ++i) collinear[i] = collinear[0] + i * Eigen::Vector3d(1, 2, 3);
  EXPECT_EQ(P4PfClosedForm(problem.points2D, collinear, &solutions), 0);
  auto nan2D = problem.points2D;
  nan2D[3].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(P4PfClosedForm(nan2D, problem.points3D, &solutions), 0);
  EXPECT_EQ(P4PfClosedForm({problem.points2D[0]}, {problem.points3D[0]}, &solutions), 0);
  // Outside the accepted focal range: dropped.
  P4PfOptions narrow;
  narrow.min_focal = 2.0;
  narrow.max_focal = 3.0;
  EXPECT_EQ(P4PfClosedForm(problem.points2D, problem.points3D, &solutions, narrow), 0);
  EXPECT_EQ(P4PfClosedForm(problem.points2D, problem.points3D, &solutions), 1);
}

TEST(P6PDLT, RandomExactConfigurations) {
  std::mt19937 rng(44);
  std::uniform_real_distribution<double> uf(300.0, 3000.0);
  const int kTrials = 5000;
  int success = 0;
  double time = 0.0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const double focal = uf(rng);
    const int n = trial % 2 == 0 ? 6 : 20;
    auto problem = MakePoseProblem(n, &rng, focal);
    // Pixels with a principal point.
    for (auto& x : problem.points2D) x += Eigen::Vector2d(320.0, 240.0);
    std::vector<ProjectionMatrix> Ps;
    const auto t0 = std::chrono::steady_clock::now();
    P6PDLT(problem.points2D, problem.points3D, &Ps);
    time += Seconds(t0, std::chrono::steady_clock::now());
    if (Ps.size() != 1) continue;
    Eigen::Matrix3d K;
    CameraPose pose;
    if (!DecomposeProjectionMatrix(Ps[0], &K, &pose)) continue;
    const bool ok = PoseError(pose, problem.cam_from_world) < 1e-6 &&
                    std::abs(K(0, 0) - focal) < 1e-6 * focal &&
                    std::abs(K(1, 1) - focal) < 1e-6 * focal && std::abs(K(0, 1)) < 1e-6 * focal &&
                    std::abs(K(0, 2) - 320.0) < 1e-6 * focal &&
                    std::abs(K(1, 2) - 240.0) < 1e-6 * focal;
    if (ok) ++success;
  }
  const double rate = static_cast<double>(success) / kTrials;
  std::printf(
      "[P6P DLT] K, R, t recovered (< 1e-6) in %d / %d trials (%.3f%%), mean %.2f us per call\n",
      success, kTrials, 100.0 * rate, 1e6 * time / kTrials);
  EXPECT_GE(rate, 0.995);
}

TEST(P6PDLT, DegenerateInput) {
  std::mt19937 rng(3);
  std::vector<ProjectionMatrix> Ps;
  auto planar = MakePoseProblem(10, &rng, 1.0, 0.0, 0.6, 2.0, 10.0, /*planar=*/true);
  EXPECT_EQ(P6PDLT(planar.points2D, planar.points3D, &Ps), 0);
  auto problem = MakePoseProblem(6, &rng);
  EXPECT_EQ(P6PDLT({problem.points2D.begin(), problem.points2D.begin() + 5},
                   {problem.points3D.begin(), problem.points3D.begin() + 5}, &Ps),
            0);
  auto same = problem.points3D;
  for (auto& X : same) X = same[0];
  EXPECT_EQ(P6PDLT(problem.points2D, same, &Ps), 0);
  auto nan = problem.points2D;
  nan[4].x() = std::numeric_limits<double>::infinity();
  EXPECT_EQ(P6PDLT(nan, problem.points3D, &Ps), 0);
  EXPECT_TRUE(Ps.empty());
}

}  // namespace
}  // namespace hybridmap
