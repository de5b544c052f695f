// The minimal P4Pf solver (P4PfMinimal) and its Sturm root finder: exact data
// over focal lengths 0.1x-10x the prior, pixel noise, near-coplanar and
// degenerate input, against the older solvers on the same problems.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "benchmark/problem_generator.h"
#include "hybridmap/solvers/p4pf.h"
#include "hybridmap/solvers/sturm.h"

namespace hybridmap {
namespace {

using testing::MakePoseProblem;
using testing::SyntheticPoseProblem;

// Image half-width 0.42 priors (COLMAP's prior 1.2 max(w, h)): the field of
// view follows the true focal, as for a real camera.
SyntheticPoseProblem FocalProblem(std::mt19937* rng, double focal, double noise = 0.0) {
  return MakePoseProblem(4, rng, focal, noise, std::min(0.42 / focal, 1.5));
}

double LogUniformFocal(std::mt19937* rng) {
  std::uniform_real_distribution<double> ulog(std::log(0.1), std::log(10.0));
  return std::exp(ulog(*rng));
}

bool Exact(const CameraPoseFocal& s, const SyntheticPoseProblem& p, double tol) {
  return RotationErrorRad(s.cam_from_world.rotation, p.cam_from_world.rotation) < tol &&
         (s.cam_from_world.Center() - p.cam_from_world.Center()).norm() < tol * 10.0 &&
         std::abs(s.focal - p.focal) < tol * p.focal;
}

// Close under noise: focal within 5%, rotation within 1 degree.
bool Close(const CameraPoseFocal& s, const SyntheticPoseProblem& p) {
  return std::abs(s.focal - p.focal) < 0.05 * p.focal &&
         RotationErrorRad(s.cam_from_world.rotation, p.cam_from_world.rotation) < M_PI / 180.0;
}

bool AllFinite(const std::vector<CameraPoseFocal>& sols) {
  for (const auto& s : sols)
    if (!s.cam_from_world.rotation.allFinite() || !s.cam_from_world.translation.allFinite() ||
        !std::isfinite(s.focal))
      return false;
  return true;
}

TEST(Sturm, RootsOfKnownPolynomials) {
  // (x + 3)(x + 1)(x - 0.5)(x - 2)(x - 7)(x^2 + 1)(x^2 + 4x + 5): five real roots, degree 9
  // is above the P4Pf use but within kSturmMaxDegree.
  std::vector<double> c = {1.0};
  auto times = [&c](std::vector<double> f) {
    std::vector<double> out(c.size() + f.size() - 1, 0.0);
    for (size_t i = 0; i < c.size(); ++i)
      for (size_t j = 0; j < f.size(); ++j) out[i + j] += c[i] * f[j];
    c = out;
  };
  for (double r : {-3.0, -1.0, 0.5, 2.0, 7.0}) times({-r, 1.0});
  times({1.0, 0.0, 1.0});
  times({5.0, 4.0, 1.0});
  double roots[16];
  ASSERT_EQ(RealRootsSturm(c.data(), static_cast<int>(c.size()) - 1, roots), 5);
  const double expected[] = {-3.0, -1.0, 0.5, 2.0, 7.0};
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(roots[i], expected[i], 1e-10);
  // Close roots 1 and 1 + 1e-6, and a double root at -2 (ill-posed in floating
  // point: returned once or as two roots within 1e-6).
  c = {1.0};
  times({-1.0, 1.0});
  times({-(1.0 + 1e-6), 1.0});
  times({2.0, 1.0});
  times({2.0, 1.0});
  const int n = RealRootsSturm(c.data(), 4, roots);
  ASSERT_GE(n, 3);
  ASSERT_LE(n, 4);
  for (int i = 0; i < n - 2; ++i) EXPECT_NEAR(roots[i], -2.0, 1e-6);
  EXPECT_NEAR(roots[n - 2], 1.0, 1e-9);
  EXPECT_NEAR(roots[n - 1], 1.0 + 1e-6, 1e-9);
  // A negligible leading coefficient is a root at infinity: x^2 - 4 with 1e-20 x^3.
  const double lead[] = {-4.0, 0.0, 1.0, 1e-20};
  ASSERT_EQ(RealRootsSturm(lead, 3, roots), 2);
  EXPECT_NEAR(roots[0], -2.0, 1e-12);
  EXPECT_NEAR(roots[1], 2.0, 1e-12);
  // No real roots; constant; non-finite.
  const double none[] = {1.0, 0.0, 1.0};
  EXPECT_EQ(RealRootsSturm(none, 2, roots), 0);
  const double constant[] = {3.0, 0.0};
  EXPECT_EQ(RealRootsSturm(constant, 1, roots), 0);
  const double nan[] = {1.0, std::numeric_limits<double>::quiet_NaN(), 1.0};
  EXPECT_EQ(RealRootsSturm(nan, 2, roots), 0);
}

// Issue #13's target: >= 99.5% of exact problems solved within tight
// tolerance over focal lengths 0.1x-10x the prior.
TEST(P4PfMinimal, ExactDataFocalsFromATenthToTenTimesThePrior) {
  std::mt19937 rng(61);
  const int kTrials = 10000;
  int exact = 0, total = 0;
  int misranked = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const auto problem = FocalProblem(&rng, LogUniformFocal(&rng));
    std::vector<CameraPoseFocal> sols;
    total += P4PfMinimal(problem.points2D, problem.points3D, &sols);
    ASSERT_TRUE(AllFinite(sols));
    bool hit = false;
    for (const auto& s : sols) hit |= Exact(s, problem, 1e-6);
    exact += hit;
    // The best-ranked solution is the true one (the others violate the 4th equation).
    misranked += hit && !Exact(sols[0], problem, 1e-6);
  }
  const double rate = static_cast<double>(exact) / kTrials;
  std::printf(
      "[P4PfMinimal] exact (rotation 1e-6 rad, centre 1e-5, focal 1e-6 relative) in %d / "
      "%d (%.2f%%), mean %.2f solutions\n",
      exact, kTrials, 100.0 * rate, static_cast<double>(total) / kTrials);
  EXPECT_GE(rate, 0.995);
  EXPECT_EQ(misranked, 0) << "a wrong solution ranked above the true one";
}

// Noise: 0.5 and 1 px at an 800 px prior. A minimal sample's pose is then
// only close; the success rate is compared with the older solvers on the
// same problems (P4PfClosedForm's least-squares null vector is the most
// noise-sensitive).
TEST(P4PfMinimal, PixelNoiseAgainstTheOlderSolvers) {
  for (const double px : {0.5, 1.0}) {
    std::mt19937 rng(62);
    const int kTrials = 1000;
    int close = 0, close_polished = 0, close_macaulay = 0, close_search = 0;
    P4PfOptions polish;
    polish.minimal_polish_iterations = 1;
    for (int trial = 0; trial < kTrials; ++trial) {
      const auto problem = FocalProblem(&rng, LogUniformFocal(&rng), px / 800.0);
      auto any_close = [&](const std::vector<CameraPoseFocal>& sols) {
        for (const auto& s : sols)
          if (Close(s, problem)) return 1;
        return 0;
      };
      std::vector<CameraPoseFocal> sols;
      P4PfMinimal(problem.points2D, problem.points3D, &sols);
      ASSERT_TRUE(AllFinite(sols));
      close += any_close(sols);
      P4PfMinimal(problem.points2D, problem.points3D, &sols, polish);
      ASSERT_TRUE(AllFinite(sols));
      close_polished += any_close(sols);
      P4PfClosedForm(problem.points2D, problem.points3D, &sols);
      close_macaulay += any_close(sols);
      P4Pf(problem.points2D, problem.points3D, &sols);
      close_search += any_close(sols);
    }
    std::printf(
        "[P4PfMinimal] %.1f px noise, focal 0.1x-10x: close (focal 5%%, rotation 1 deg) "
        "minimal %d, minimal + 1 LM iteration %d, macaulay %d, focal search %d of %d\n",
        px, close, close_polished, close_macaulay, close_search, kTrials);
    EXPECT_GE(close, close_macaulay);
    EXPECT_GT(close_polished, close);
    EXPECT_GE(close, 0.5 * kTrials * (px < 0.75 ? 1.15 : 0.85));
  }
}

// Near-coplanar points: each point moved along its ray (the data stay
// exact) by a relative depth change of up to `thickness` off a plane; then
// the same with 1 px noise (no exact answer: finite output, and close about
// half as often as the focal search).
TEST(P4PfMinimal, NearCoplanarPointsGiveTheTruthOrNothing) {
  for (const double px : {0.0, 1.0}) {
    for (const double thickness : {1e-1, 1e-2, 1e-4, 1e-6, 0.0}) {
      std::mt19937 rng(63);
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      std::normal_distribution<double> noise(0.0, px / 800.0);
      const int kTrials = 1000;
      int close = 0, none = 0, other = 0, close_search = 0;
      for (int trial = 0; trial < kTrials; ++trial) {
        auto problem = MakePoseProblem(4, &rng, 1.3, 0.0, 0.35, 2.0, 10.0, /*planar=*/true);
        const CameraPose& T = problem.cam_from_world;
        for (auto& X : problem.points3D) {
          const Eigen::Vector3d cam = T.Transform(X) * (1.0 + thickness * u(rng));
          X = T.rotation.transpose() * (cam - T.translation);
        }
        if (px > 0.0)
          for (auto& x : problem.points2D) x += Eigen::Vector2d(noise(rng), noise(rng));
        std::vector<CameraPoseFocal> sols;
        P4Pf(problem.points2D, problem.points3D, &sols);
        close_search += !sols.empty() && Close(sols[0], problem);
        P4PfMinimal(problem.points2D, problem.points3D, &sols);
        ASSERT_TRUE(AllFinite(sols));
        if (sols.empty()) {
          ++none;
        } else if (Close(sols[0], problem)) {
          ++close;
        } else {
          ++other;
        }
      }
      std::printf(
          "[P4PfMinimal] near-coplanar, relative thickness %g, %.0f px noise: best "
          "solution close %d, none %d, other %d of %d (focal search: close %d)\n",
          thickness, px, close, none, other, kTrials, close_search);
      if (thickness == 0.0) {
        EXPECT_EQ(none, kTrials);
      }
      if (px == 0.0) {
        EXPECT_EQ(other, 0) << "thickness " << thickness;
        if (thickness >= 1e-4) {
          EXPECT_GE(close, 0.99 * kTrials);
        }
      } else if (thickness >= 1e-2) {
        // Near-planar minimal samples with noise are ill-conditioned for any
        // P4Pf; the focal search (least squares on all 8 equations, and P3P
        // seeds that need no 3D structure) stays close about twice as often
        // (measured 0.48-0.52x at the defaults, 0.81-0.84x with
        // minimal_polish_iterations 1): a limit of the minimal formulation.
        EXPECT_GE(close, 0.4 * close_search) << "thickness " << thickness;
      }
    }
  }
}

TEST(P4PfMinimal, DegenerateInput) {
  std::mt19937 rng(64);
  const auto problem = FocalProblem(&rng, 1.3);
  std::vector<CameraPoseFocal> sols;
  ASSERT_EQ(P4PfMinimal(problem.points2D, problem.points3D, &sols), 1);
  auto collinear = problem.points3D;
  for (int i = 1; i < 4; ++i) collinear[i] = collinear[0] + i * Eigen::Vector3d(1, 2, 3);
  EXPECT_EQ(P4PfMinimal(problem.points2D, collinear, &sols), 0);
  auto same = problem.points3D;
  for (auto& X : same) X = same[0];
  EXPECT_EQ(P4PfMinimal(problem.points2D, same, &sols), 0);
  auto nan2D = problem.points2D;
  nan2D[3].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(P4PfMinimal(nan2D, problem.points3D, &sols), 0);
  auto inf3D = problem.points3D;
  inf3D[1].x() = std::numeric_limits<double>::infinity();
  EXPECT_EQ(P4PfMinimal(problem.points2D, inf3D, &sols), 0);
  auto centre = problem.points2D;
  centre[2].setZero();  // on the principal point: the formulation loses an equation
  EXPECT_EQ(P4PfMinimal(centre, problem.points3D, &sols), 0);
  auto zero2D = problem.points2D;
  for (auto& x : zero2D) x.setZero();
  EXPECT_EQ(P4PfMinimal(zero2D, problem.points3D, &sols), 0);
  EXPECT_EQ(P4PfMinimal({problem.points2D[0]}, {problem.points3D[0]}, &sols), 0);
  EXPECT_TRUE(sols.empty());
  // Outside the accepted focal range: dropped.
  P4PfOptions narrow;
  narrow.min_focal = 2.0;
  narrow.max_focal = 3.0;
  EXPECT_EQ(P4PfMinimal(problem.points2D, problem.points3D, &sols, narrow), 0);
  // Options.
  P4PfOptions options;
  EXPECT_EQ(options.solver, "minimal");
  options.solver = "groebner";
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options.solver = "macaulay";
  options.newton_steps = -1;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace hybridmap
