// Levenberg-Marquardt pose refinement on synthetic correspondences with known
// ground truth.
#include "hybridmap/estimators/pose_refinement.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

#include "benchmark/problem_generator.h"

namespace hybridmap {
namespace {

using testing::MakePoseProblem;
using testing::PoseError;

constexpr double kFocalPx = 800.0;  // residual scale: normalised points -> pixels

// exp([w]x) R, the refinement's own rotation update.
Eigen::Matrix3d RotateBy(const Eigen::Vector3d& w, const Eigen::Matrix3d& R) {
  const double angle = w.norm();
  if (angle == 0.0) return R;
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() * R;
}

CameraPose Perturbed(const CameraPose& pose, std::mt19937* rng, double angle, double shift) {
  std::normal_distribution<double> n(0.0, 1.0);
  CameraPose out = pose;
  out.rotation =
      RotateBy(Eigen::Vector3d(n(*rng), n(*rng), n(*rng)).normalized() * angle, pose.rotation);
  out.translation += Eigen::Vector3d(n(*rng), n(*rng), n(*rng)).normalized() * shift;
  return out;
}

TEST(RefineAbsolutePose, NoiseFreeConvergesToTheTruthWithEveryLoss) {
  std::mt19937 rng(11);
  for (const char* loss : {"cauchy", "huber", "trivial"}) {
    PoseRefinementOptions options;
    options.loss = loss;
    for (const bool refine_focal : {false, true}) {
      for (int trial = 0; trial < 20; ++trial) {
        const auto problem = MakePoseProblem(60, &rng, refine_focal ? 1.3 : 1.0);
        CameraPose pose = Perturbed(problem.cam_from_world, &rng, 0.03, 0.1);
        double focal = refine_focal ? problem.focal * 1.08 : problem.focal;
        ASSERT_TRUE(RefineAbsolutePose(options, problem.points2D, problem.points3D, kFocalPx,
                                       refine_focal, &pose, &focal));
        // Matrix distances: acos in RotationErrorRad resolves only 2e-8 rad.
        EXPECT_LT((pose.rotation - problem.cam_from_world.rotation).norm(), 1e-9)
            << loss << " focal " << refine_focal << " trial " << trial;
        EXPECT_LT((pose.translation - problem.cam_from_world.translation).norm(), 1e-9);
        EXPECT_NEAR(focal, problem.focal, 1e-9 * problem.focal);
        EXPECT_LT((pose.rotation.transpose() * pose.rotation - Eigen::Matrix3d::Identity())
                      .cwiseAbs()
                      .maxCoeff(),
                  1e-12);
      }
    }
  }
}

// With noise and outliers: run to convergence without the stopping
// tolerances, the result is a minimum of the cost (moving any of the 6 or 7
// parameters either way does not lower it; a wrong derivative fails this),
// and the default tolerances stop within 1e-6 of that cost.
TEST(RefineAbsolutePose, NoisyResultIsAMinimumOfTheRobustCost) {
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> u(-0.6, 0.6);
  const PoseRefinementOptions options;  // Cauchy, 1 px
  PoseRefinementOptions converged = options;
  converged.function_tolerance = 0.0;
  converged.parameter_tolerance = 0.0;
  converged.gradient_tolerance = 0.0;
  for (const bool refine_focal : {false, true}) {
    for (int trial = 0; trial < 20; ++trial) {
      auto problem = MakePoseProblem(200, &rng, 1.0, 1.0 / kFocalPx);
      for (size_t i = 0; i < problem.points2D.size(); i += 5)
        problem.points2D[i] = Eigen::Vector2d(u(rng), u(rng));  // 20% outliers
      const CameraPose start = Perturbed(problem.cam_from_world, &rng, 0.01, 0.05);
      const double start_focal = refine_focal ? 0.95 : 1.0;
      const auto cost_of = [&](const CameraPose& p, double f) {
        return PoseRefinementCost(options, problem.points2D.data(), problem.points3D.data(),
                                  problem.points3D.size(), kFocalPx, p, f);
      };
      CameraPose pose = start, pose_default = start;
      double focal = start_focal, focal_default = start_focal;
      ASSERT_TRUE(RefineAbsolutePose(converged, problem.points2D, problem.points3D, kFocalPx,
                                     refine_focal, &pose, &focal));
      ASSERT_TRUE(RefineAbsolutePose(options, problem.points2D, problem.points3D, kFocalPx,
                                     refine_focal, &pose_default, &focal_default));
      const double cost = cost_of(pose, focal);
      EXPECT_LT(cost, cost_of(start, start_focal));
      EXPECT_LE(cost_of(pose_default, focal_default), cost * (1.0 + 1e-6)) << "trial " << trial;
      // 1 px noise on 160 inliers: the pose is close to the truth.
      EXPECT_LT(PoseError(pose, problem.cam_from_world), 0.01) << "trial " << trial;
      const double h = 1e-5;
      for (int k = 0; k < (refine_focal ? 7 : 6); ++k) {
        for (const double sign : {-1.0, 1.0}) {
          CameraPose moved = pose;
          double moved_focal = focal;
          if (k < 3) moved.rotation = RotateBy(sign * h * Eigen::Vector3d::Unit(k), pose.rotation);
          if (k >= 3 && k < 6) moved.translation(k - 3) += sign * h;
          if (k == 6) moved_focal += sign * h;
          EXPECT_GE(cost_of(moved, moved_focal), cost * (1.0 - 1e-12))
              << "trial " << trial << " focal " << refine_focal << " parameter " << k << " sign "
              << sign;
        }
      }
    }
  }
}

TEST(RefineAbsolutePose, CostIsTheLossOfThePixelErrors) {
  std::mt19937 rng(13);
  const auto problem = MakePoseProblem(3, &rng);
  CameraPose pose = problem.cam_from_world;
  pose.translation.x() += 0.01;
  PoseRefinementOptions options;
  options.loss_scale = 2.0;
  double cauchy = 0.0, huber = 0.0, trivial = 0.0;
  for (size_t i = 0; i < 3; ++i) {
    const Eigen::Vector3d p = pose.Transform(problem.points3D[i]);
    const double s = (kFocalPx * (p.head<2>() / p.z() - problem.points2D[i])).squaredNorm();
    cauchy += 4.0 * std::log(1.0 + s / 4.0);
    huber += s <= 4.0 ? s : 2.0 * std::sqrt(4.0 * s) - 4.0;
    trivial += s;
  }
  const auto cost = [&](const char* loss) {
    options.loss = loss;
    return PoseRefinementCost(options, problem.points2D.data(), problem.points3D.data(), 3,
                              kFocalPx, pose, 1.0);
  };
  EXPECT_NEAR(cost("cauchy"), cauchy, 1e-9 * cauchy);
  EXPECT_NEAR(cost("huber"), huber, 1e-9 * huber);
  EXPECT_NEAR(cost("trivial"), trivial, 1e-9 * trivial);
}

TEST(RefineAbsolutePose, RefusesTooFewPointsAndANonFiniteCost) {
  std::mt19937 rng(14);
  auto problem = MakePoseProblem(10, &rng);
  const PoseRefinementOptions options;
  CameraPose pose = Perturbed(problem.cam_from_world, &rng, 0.01, 0.01);
  const CameraPose start = pose;
  double focal = 1.0;
  std::vector<Eigen::Vector2d> x3(problem.points2D.begin(), problem.points2D.begin() + 3);
  std::vector<Eigen::Vector3d> X3(problem.points3D.begin(), problem.points3D.begin() + 3);
  EXPECT_FALSE(RefineAbsolutePose(options, x3, X3, kFocalPx, /*refine_focal=*/true, &pose, &focal));
  EXPECT_TRUE(pose.rotation == start.rotation && pose.translation == start.translation);
  // A non-finite keypoint makes the start cost non-finite.
  problem.points2D[4].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(RefineAbsolutePose(options, problem.points2D, problem.points3D, kFocalPx, false,
                                  &pose, &focal));
  EXPECT_TRUE(pose.rotation == start.rotation && pose.translation == start.translation);
  EXPECT_EQ(focal, 1.0);
  problem.points3D.pop_back();
  EXPECT_THROW(RefineAbsolutePose(options, problem.points2D, problem.points3D, kFocalPx, false,
                                  &pose, &focal),
               std::invalid_argument);
}

// The message names the offending field.
void ExpectRefusal(const PoseRefinementOptions& options, const std::string& field) {
  try {
    options.Check();
    ADD_FAILURE() << field << " accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(PoseRefinementOptions, CheckNamesTheField) {
  PoseRefinementOptions options;
  options.loss = "tukey";
  ExpectRefusal(options, "loss");
  options = PoseRefinementOptions();
  options.loss_scale = 0.0;
  ExpectRefusal(options, "loss_scale");
  options = PoseRefinementOptions();
  options.max_num_rounds = 0;
  ExpectRefusal(options, "max_num_rounds");
  options = PoseRefinementOptions();
  options.function_tolerance = std::numeric_limits<double>::quiet_NaN();
  ExpectRefusal(options, "function_tolerance");
  EXPECT_NO_THROW(PoseRefinementOptions().Check());
}

}  // namespace
}  // namespace hybridmap
