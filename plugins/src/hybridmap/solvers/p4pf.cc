// Focal search + LM P4Pf; see hybridmap/solvers/p4pf.h.
#include "hybridmap/solvers/p4pf.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "hybridmap/solvers/p3p.h"

namespace hybridmap {
namespace {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w) {
  const double theta = w.norm();
  if (theta < 1e-12) return Eigen::Matrix3d::Identity() + Skew(w);
  return Eigen::AngleAxisd(theta, w / theta).toRotationMatrix();
}

// Sum of squared residuals; inf if a point is behind the camera.
double Cost(const std::vector<Eigen::Vector2d>& x, const std::vector<Eigen::Vector3d>& X,
            const CameraPoseFocal& pose) {
  double cost = 0.0;
  for (size_t i = 0; i < x.size(); ++i) {
    const Eigen::Vector3d p = pose.cam_from_world.Transform(X[i]);
    if (!(p.z() > 0.0)) return std::numeric_limits<double>::infinity();
    cost += (pose.focal * p.head<2>() / p.z() - x[i]).squaredNorm();
  }
  return cost;
}

}  // namespace

void P4PfOptions::Check() const {
  auto fail = [](const std::string& msg) { throw std::invalid_argument("P4PfOptions: " + msg); };
  if (!(min_focal > 0.0)) fail("min_focal must be > 0, got " + std::to_string(min_focal));
  if (!(max_focal > min_focal))
    fail("max_focal must be > min_focal, got " + std::to_string(max_focal));
  if (num_focal_samples < 2)
    fail("num_focal_samples must be >= 2, got " + std::to_string(num_focal_samples));
  if (max_refined_seeds < 1)
    fail("max_refined_seeds must be >= 1, got " + std::to_string(max_refined_seeds));
  if (max_iterations < 1)
    fail("max_iterations must be >= 1, got " + std::to_string(max_iterations));
  if (!(max_residual > 0.0)) fail("max_residual must be > 0, got " + std::to_string(max_residual));
  if (polish_iterations < 0)
    fail("polish_iterations must be >= 0, got " + std::to_string(polish_iterations));
  if (newton_steps < 0) fail("newton_steps must be >= 0, got " + std::to_string(newton_steps));
  if (minimal_polish_iterations < 0)
    fail("minimal_polish_iterations must be >= 0, got " +
         std::to_string(minimal_polish_iterations));
  if (solver != "minimal" && solver != "macaulay" && solver != "search")
    fail("solver must be minimal, macaulay or search, got '" + solver + "'");
}

double RefinePoseFocal(const std::vector<Eigen::Vector2d>& x, const std::vector<Eigen::Vector3d>& X,
                       int max_iterations, CameraPoseFocal* pose) {
  const size_t n = x.size();
  double cost = Cost(x, X, *pose);
  if (!std::isfinite(cost)) return std::numeric_limits<double>::infinity();
  double lambda = 1e-6;
  for (int it = 0; it < max_iterations; ++it) {
    Eigen::Matrix<double, 7, 7> JtJ = Eigen::Matrix<double, 7, 7>::Zero();
    Eigen::Matrix<double, 7, 1> Jtr = Eigen::Matrix<double, 7, 1>::Zero();
    const double f = pose->focal;
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d RX = pose->cam_from_world.rotation * X[i];
      const Eigen::Vector3d p = RX + pose->cam_from_world.translation;
      const double iz = 1.0 / p.z();
      const Eigen::Vector2d proj = p.head<2>() * iz;
      const Eigen::Vector2d r = f * proj - x[i];
      Eigen::Matrix<double, 2, 3> dr_dp;
      dr_dp << f * iz, 0.0, -f * p.x() * iz * iz, 0.0, f * iz, -f * p.y() * iz * iz;
      Eigen::Matrix<double, 2, 7> J;
      J.block<2, 3>(0, 0) = dr_dp * (-Skew(RX));
      J.block<2, 3>(0, 3) = dr_dp;
      J.col(6) = proj * f;  // d r / d log f
      JtJ += J.transpose() * J;
      Jtr += J.transpose() * r;
    }
    bool improved = false;
    for (int attempt = 0; attempt < 10; ++attempt) {
      Eigen::Matrix<double, 7, 7> A = JtJ;
      A.diagonal() += lambda * (JtJ.diagonal().array() + 1e-12).matrix();
      const Eigen::Matrix<double, 7, 1> step = -A.ldlt().solve(Jtr);
      if (!step.allFinite()) break;
      CameraPoseFocal candidate = *pose;
      candidate.cam_from_world.rotation = ExpSO3(step.head<3>()) * pose->cam_from_world.rotation;
      candidate.cam_from_world.translation += step.segment<3>(3);
      candidate.focal *= std::exp(step[6]);
      const double new_cost = Cost(x, X, candidate);
      if (new_cost < cost) {
        const double rel = (cost - new_cost) / std::max(cost, 1e-300);
        *pose = candidate;
        cost = new_cost;
        lambda = std::max(lambda * 0.1, 1e-12);
        improved = true;
        if (step.norm() < 1e-14 || rel < 1e-14) it = max_iterations;  // converged
        break;
      }
      lambda *= 10.0;
    }
    if (!improved || cost < 1e-28) break;
  }
  return std::sqrt(cost / static_cast<double>(n));
}

bool HasFourFiniteCorrespondences(const std::vector<Eigen::Vector2d>& points2D,
                                  const std::vector<Eigen::Vector3d>& points3D) {
  if (points2D.size() < 4 || points3D.size() < 4) return false;
  for (int i = 0; i < 4; ++i)
    if (!points2D[i].allFinite() || !points3D[i].allFinite()) return false;
  return true;
}

int P4Pf(const std::vector<Eigen::Vector2d>& points2D, const std::vector<Eigen::Vector3d>& points3D,
         std::vector<CameraPoseFocal>* solutions, const P4PfOptions& options) {
  solutions->clear();
  if (!HasFourFiniteCorrespondences(points2D, points3D)) return 0;
  std::vector<Eigen::Vector2d> x(points2D.begin(), points2D.begin() + 4);
  std::vector<Eigen::Vector3d> X(points3D.begin(), points3D.begin() + 4);
  struct Seed {
    double residual;
    int grid_index;
    CameraPoseFocal pose;
  };
  std::vector<Seed> seeds;
  const int K = options.num_focal_samples;
  const double log_min = std::log(options.min_focal);
  const double log_step = (std::log(options.max_focal) - log_min) / (K - 1);
  std::vector<double> best_at(K, std::numeric_limits<double>::infinity());
  std::vector<Eigen::Vector3d> bearings(3);
  std::vector<CameraPose> poses;
  for (int k = 0; k < K; ++k) {
    const double f = std::exp(log_min + log_step * k);
    for (int i = 0; i < 3; ++i) bearings[i] = Eigen::Vector3d(x[i].x() / f, x[i].y() / f, 1.0);
    P3P(bearings, X, &poses);
    for (const CameraPose& pose : poses) {
      const Eigen::Vector3d p = pose.Transform(X[3]);
      if (!(p.z() > 0.0)) continue;
      const double r = (f * p.head<2>() / p.z() - x[3]).norm();
      seeds.push_back({r, k, {pose, f}});
      best_at[k] = std::min(best_at[k], r);
    }
  }
  if (seeds.empty()) return 0;
  std::sort(seeds.begin(), seeds.end(),
            [](const Seed& a, const Seed& b) { return a.residual < b.residual; });
  // Seeds: the best residuals overall plus the best seed at each local minimum.
  std::vector<const Seed*> chosen;
  for (const Seed& s : seeds) {
    if (static_cast<int>(chosen.size()) >= options.max_refined_seeds) break;
    chosen.push_back(&s);
  }
  for (const Seed& s : seeds) {
    const int k = s.grid_index;
    if (s.residual != best_at[k]) continue;
    const bool left_ok = k == 0 || best_at[k - 1] >= s.residual;
    const bool right_ok = k == K - 1 || best_at[k + 1] >= s.residual;
    if (left_ok && right_ok && std::find(chosen.begin(), chosen.end(), &s) == chosen.end() &&
        static_cast<int>(chosen.size()) < 2 * options.max_refined_seeds) {
      chosen.push_back(&s);
    }
  }
  double scale3D = 0.0;
  for (int i = 1; i < 4; ++i) scale3D = std::max(scale3D, (X[i] - X[0]).norm());
  for (const Seed* seed : chosen) {
    CameraPoseFocal pose = seed->pose;
    const double rms = RefinePoseFocal(x, X, options.max_iterations, &pose);
    if (!(rms <= options.max_residual) || !(pose.focal > 0.0)) continue;
    bool duplicate = false;
    for (const auto& other : *solutions) {
      if (std::abs(other.focal - pose.focal) < 1e-6 * pose.focal &&
          (other.cam_from_world.Center() - pose.cam_from_world.Center()).norm() < 1e-6 * scale3D) {
        duplicate = true;
      }
    }
    if (!duplicate) solutions->push_back(pose);
  }
  std::sort(solutions->begin(), solutions->end(),
            [&](const CameraPoseFocal& a, const CameraPoseFocal& b) {
              return Cost(x, X, a) < Cost(x, X, b);
            });
  return static_cast<int>(solutions->size());
}

}  // namespace hybridmap
