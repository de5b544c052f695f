// Levenberg-Marquardt pose refinement; see hybridmap/estimators/pose_refinement.h.
#include "hybridmap/estimators/pose_refinement.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace hybridmap {
namespace {

// rho(s) and its derivative rho'(s), the weight of a residual in the
// reweighted normal equations.
class RobustLoss {
 public:
  explicit RobustLoss(const PoseRefinementOptions& options)
      : kind_(options.loss == "cauchy"  ? Kind::kCauchy
              : options.loss == "huber" ? Kind::kHuber
                                        : Kind::kTrivial),
        b_(options.loss_scale * options.loss_scale) {}
  double Rho(double s) const {
    switch (kind_) {
      case Kind::kCauchy:
        return b_ * std::log1p(s / b_);
      case Kind::kHuber:
        return s <= b_ ? s : 2.0 * std::sqrt(b_ * s) - b_;
      case Kind::kTrivial:
        break;
    }
    return s;
  }
  double Weight(double s) const {
    switch (kind_) {
      case Kind::kCauchy:
        return 1.0 / (1.0 + s / b_);
      case Kind::kHuber:
        return s <= b_ ? 1.0 : std::sqrt(b_ / s);
      case Kind::kTrivial:
        break;
    }
    return 1.0;
  }

 private:
  enum class Kind { kCauchy, kHuber, kTrivial };
  Kind kind_;
  double b_;
};

// Parameters (rotation increment w, translation, focal): 6 with a known
// focal, 7 with the focal.
template <int kDim>
using Vector = Eigen::Matrix<double, kDim, 1>;
template <int kDim>
using Matrix = Eigen::Matrix<double, kDim, kDim>;

// The cost at (R, t, focal) and, if H and g are given, the reweighted normal
// equations H = sum w J^T J, g = sum w J^T r, w = rho'(|r|^2), with J the
// derivative of r by (w, t[, focal]) at w = 0.
template <int kDim>
double Linearize(const RobustLoss& loss, const Eigen::Vector2d* x, const Eigen::Vector3d* X,
                 size_t n, double scale, const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
                 double focal, Matrix<kDim>* H, Vector<kDim>* g) {
  double cost = 0.0;
  if (H != nullptr) {
    H->setZero();
    g->setZero();
  }
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d RX = R * X[i];
    const Eigen::Vector3d p = RX + t;
    const double iz = 1.0 / p.z();
    const double u = p.x() * iz, v = p.y() * iz;
    const double r0 = scale * (focal * u - x[i].x());
    const double r1 = scale * (focal * v - x[i].y());
    const double s = r0 * r0 + r1 * r1;
    cost += loss.Rho(s);
    if (H == nullptr) continue;
    const Eigen::Matrix<double, 2, 6> J = ReprojectionJacobian(RX, u, v, scale * focal * iz);
    Vector<kDim> J0, J1;
    J0.template head<6>() = J.row(0).transpose();
    J1.template head<6>() = J.row(1).transpose();
    if constexpr (kDim == 7) {
      J0(6) = scale * u;
      J1(6) = scale * v;
    }
    const double w = loss.Weight(s);
    H->template selfadjointView<Eigen::Upper>().rankUpdate(J0, w);
    H->template selfadjointView<Eigen::Upper>().rankUpdate(J1, w);
    *g += w * (r0 * J0 + r1 * J1);
  }
  return cost;
}

template <int kDim>
bool Refine(const PoseRefinementOptions& options, const Eigen::Vector2d* x,
            const Eigen::Vector3d* X, size_t n, double scale, CameraPose* cam_from_world,
            double* focal) {
  const RobustLoss loss(options);
  Eigen::Matrix3d R = cam_from_world->rotation;
  Eigen::Vector3d t = cam_from_world->translation;
  double f = *focal;
  const double min_focal = 1e-6 * std::abs(*focal);
  Matrix<kDim> H;
  Vector<kDim> g;
  double cost = Linearize<kDim>(loss, x, X, n, scale, R, t, f, &H, &g);
  if (!std::isfinite(cost) || !H.allFinite() || !g.allFinite()) return false;
  // Ceres' start: a trust region of 1e4, i.e. a damping of 1e-4 times the
  // diagonal (kept in [1e-6, 1e32], as Ceres' LM).
  double lambda = 1e-4;
  Matrix<kDim> H_candidate;
  Vector<kDim> g_candidate;
  for (int iteration = 0; iteration < options.max_num_iterations; ++iteration) {
    if (g.cwiseAbs().maxCoeff() <= options.gradient_tolerance) break;
    Matrix<kDim> A = H.template selfadjointView<Eigen::Upper>();
    A.diagonal() += lambda * H.diagonal().cwiseMax(1e-6).cwiseMin(1e32);
    const Vector<kDim> step = A.ldlt().solve(-g);
    bool accepted = false;
    bool converged = false;
    if (step.allFinite()) {
      const Eigen::Vector3d w = step.template head<3>();
      const double angle = w.norm();
      const Eigen::Matrix3d R_candidate =
          angle > 0.0 ? Eigen::Matrix3d(Eigen::AngleAxisd(angle, w / angle) * R) : R;
      const Eigen::Vector3d t_candidate = t + step.template segment<3>(3);
      double f_candidate = f;
      if constexpr (kDim == 7) f_candidate = f + step(6);
      if (f_candidate > min_focal) {
        const double candidate_cost =
            Linearize<kDim>(loss, x, X, n, scale, R_candidate, t_candidate, f_candidate,
                            &H_candidate, &g_candidate);
        if (std::isfinite(candidate_cost) && candidate_cost < cost && H_candidate.allFinite() &&
            g_candidate.allFinite()) {
          const double parameter_norm = std::sqrt(1.0 + t.squaredNorm() + f * f);
          converged = cost - candidate_cost <= options.function_tolerance * cost ||
                      step.norm() <= options.parameter_tolerance *
                                         (parameter_norm + options.parameter_tolerance);
          R = R_candidate;
          t = t_candidate;
          f = f_candidate;
          cost = candidate_cost;
          H = H_candidate;
          g = g_candidate;
          accepted = true;
        }
      }
    }
    if (converged) break;
    lambda = accepted ? std::max(lambda / 10.0, 1e-12) : lambda * 10.0;
    if (lambda > 1e16) break;  // no step lowers the cost: at a minimum
  }
  // exp() products drift from orthonormal by rounding only; re-project.
  const Eigen::Quaterniond q = Eigen::Quaterniond(R).normalized();
  if (!q.coeffs().allFinite() || !t.allFinite() || !std::isfinite(f) || !(f > 0.0)) return false;
  cam_from_world->rotation = q.toRotationMatrix();
  cam_from_world->translation = t;
  *focal = f;
  return true;
}

}  // namespace

void PoseRefinementOptions::Check() const {
  if (loss != "cauchy" && loss != "huber" && loss != "trivial")
    throw std::invalid_argument(
        "PoseRefinementOptions: loss must be cauchy, huber or trivial, got '" + loss + "'");
  if (!(loss_scale > 0.0))
    throw std::invalid_argument("PoseRefinementOptions: loss_scale must be > 0, got " +
                                std::to_string(loss_scale));
  if (max_num_iterations < 1)
    throw std::invalid_argument("PoseRefinementOptions: max_num_iterations must be >= 1, got " +
                                std::to_string(max_num_iterations));
  if (max_num_rounds < 1)
    throw std::invalid_argument("PoseRefinementOptions: max_num_rounds must be >= 1, got " +
                                std::to_string(max_num_rounds));
  if (!(function_tolerance >= 0.0) || !(parameter_tolerance >= 0.0) || !(gradient_tolerance >= 0.0))
    throw std::invalid_argument(
        "PoseRefinementOptions: function_tolerance, parameter_tolerance and gradient_tolerance "
        "must be >= 0");
}

double PoseRefinementCost(const PoseRefinementOptions& options, const Eigen::Vector2d* points2D,
                          const Eigen::Vector3d* points3D, size_t n, double residual_scale,
                          const CameraPose& cam_from_world, double focal) {
  options.Check();
  return Linearize<6>(RobustLoss(options), points2D, points3D, n, residual_scale,
                      cam_from_world.rotation, cam_from_world.translation, focal, nullptr, nullptr);
}

bool RefineAbsolutePose(const PoseRefinementOptions& options,
                        const std::vector<Eigen::Vector2d>& points2D,
                        const std::vector<Eigen::Vector3d>& points3D, double residual_scale,
                        bool refine_focal, CameraPose* cam_from_world, double* focal) {
  options.Check();
  if (points2D.size() != points3D.size())
    throw std::invalid_argument("RefineAbsolutePose: sizes differ");
  const size_t n = points2D.size();
  if (n < (refine_focal ? 4u : 3u)) return false;
  return refine_focal ? Refine<7>(options, points2D.data(), points3D.data(), n, residual_scale,
                                  cam_from_world, focal)
                      : Refine<6>(options, points2D.data(), points3D.data(), n, residual_scale,
                                  cam_from_world, focal);
}

}  // namespace hybridmap
