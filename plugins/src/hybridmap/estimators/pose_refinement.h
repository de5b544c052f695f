// Non-linear refinement of an absolute pose, and optionally its focal length,
// on 2D-3D correspondences: the robust reprojection cost COLMAP's pose
// refinement minimises with Ceres, minimised as PoseLib's refine_pnp does, by
// Levenberg-Marquardt on iteratively reweighted normal equations.
//
// Hand-written rather than Ceres: a problem has 6 or 7 parameters and about
// 100-300 residuals, where Ceres sets up one residual block and loss object a
// correspondence and evaluates them one by one; here the 6x6 or 7x7 system is
// summed in one loop. On DTU scan37 at 1.5% the localizer's refinement stage
// took 0.38 against 1.24 ms a query with Ceres (same maps, interleaved runs),
// poses within 0.0013 degrees of Ceres' (plugins/README.md, Dependencies).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <vector>

#include "hybridmap/solvers/camera_pose.h"

namespace hybridmap {

struct PoseRefinementOptions {
  // Robust loss rho(s) of a squared pixel reprojection error s: "cauchy"
  // (b log(1 + s / b)), "huber" (s up to b, then 2 sqrt(b s) - b) or
  // "trivial" (s), with b = loss_scale^2 (Ceres' CauchyLoss and HuberLoss).
  std::string loss = "cauchy";
  // Scale of the robust loss, pixels.
  double loss_scale = 1.0;
  // Levenberg-Marquardt iterations (accepted and rejected steps).
  int max_num_iterations = 100;
  // Refinement/recount rounds: refine on the inliers, recount on all matches,
  // repeat while the support grows.
  int max_num_rounds = 2;
  // Convergence, as Ceres' defaults: an accepted step that lowers the cost by
  // less than function_tolerance of it, or moves the parameters by less than
  // parameter_tolerance of their norm; or a gradient whose largest entry is
  // below gradient_tolerance.
  double function_tolerance = 1e-6;
  double parameter_tolerance = 1e-8;
  double gradient_tolerance = 1e-10;
  void Check() const;  // throws std::invalid_argument naming the field
};

// The cost the refinement minimises: sum over i of rho(|r_i|^2), with
// r_i = residual_scale * (focal * pi(R X_i + t) - x_i), pi(p) = p_xy / p_z.
// Points at or behind the camera make it non-finite or meaningless; the
// refinement's callers pass inliers, which are in front.
double PoseRefinementCost(const PoseRefinementOptions& options, const Eigen::Vector2d* points2D,
                          const Eigen::Vector3d* points3D, size_t n, double residual_scale,
                          const CameraPose& cam_from_world, double focal);

// Derivative of a reprojection residual a * p_z * (pi(p) - x) by the pose,
// at p = RX + t with RX = R X: rows of dr / d(w, t) for cam_from_world
// (exp([w]x) R, t + dt) at w = 0, i.e. a [1 0 -u; 0 1 -v] [-[RX]x | I] with
// (u, v) = pi(p) and a = (pixels per normalised unit) / p_z. The refinement's
// Jacobian and the determinacy check's (LeaveOneOutRotationStdDeg).
inline Eigen::Matrix<double, 2, 6> ReprojectionJacobian(const Eigen::Vector3d& RX, double u,
                                                        double v, double a) {
  Eigen::Matrix<double, 2, 6> J;
  J << a * (-u * RX.y()), a * (RX.z() + u * RX.x()), a * (-RX.y()), a, 0.0, -a * u,
      a * (-RX.z() - v * RX.y()), a * (v * RX.x()), a * RX.x(), 0.0, a, -a * v;
  return J;
}

// Refines cam_from_world (and *focal if refine_focal) by minimising
// PoseRefinementCost: rotation updates on the left (R <- exp([w]x) R),
// translation and focal additive, focal kept above 1e-6 of its start.
// Returns false (pose and focal untouched) with fewer than 3 points (4 with
// the focal) or a non-finite cost at the start or end; true otherwise, also
// when no step lowered the cost. Throws std::invalid_argument if the sizes
// differ or the options are invalid.
bool RefineAbsolutePose(const PoseRefinementOptions& options,
                        const std::vector<Eigen::Vector2d>& points2D,
                        const std::vector<Eigen::Vector3d>& points3D, double residual_scale,
                        bool refine_focal, CameraPose* cam_from_world, double* focal);

}  // namespace hybridmap
