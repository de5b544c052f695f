// P4Pf: absolute pose and a single unknown focal length from four 2D-3D
// correspondences (square pixels, zero skew, known principal point).
//
// Problem (Bujnak, Kukelova, Pajdla, "A general solution to the P4P problem
// for camera with unknown focal length", CVPR 2008): find R, t, f with
//   lambda_i (x_i, y_i, 1)^T = diag(f, f, 1) (R X_i + t),  i = 1..4,
// i.e. 8 equations in 7 unknowns (the 4-point problem is over-determined by
// one equation; Bujnak et al. solve it with a Groebner basis).
//
// Formulation used here (decided for simplicity and robustness, documented in
// the report): a one-dimensional search over f followed by exact polishing.
//   1. For f on a logarithmic grid in [min_focal, max_focal], run P3P on
//      points 1..3 with bearings (x_i / f, y_i / f, 1) and measure the image
//      residual of point 4; the grid points with the smallest residuals (and
//      the local minima of the residual along the grid) are seeds.
//   2. Each seed (R, t, f) is refined by Levenberg-Marquardt on all eight
//      reprojection equations r_i = f (p_x / p_z, p_y / p_z) - (x_i, y_i),
//      p = R X_i + t (rotation updated on the left by exp([w]_x)). With exact
//      data this converges quadratically to the exact solution.
//   3. Converged seeds with every point in front of the camera and RMS
//      residual below max_residual are returned, duplicates merged, best first.
// Unlike a Groebner-basis solver this is not guaranteed to return every
// algebraic solution, but for the generic over-determined problem there is
// one, and it is found whenever the true focal lies inside the search range.
//
// Input normalisation: image points are pixels minus the principal point,
// divided by a prior focal length (e.g. COLMAP's guess 1.2 * max(w, h)), so
// that the focal being sought is O(1); `focal` in the output is in those units.
// Returns the number of solutions; degenerate input returns 0.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "hybridmap/solvers/camera_pose.h"

namespace hybridmap {

struct P4PfOptions {
  // Focal search range, in units of the prior focal used for normalisation.
  double min_focal = 0.2;
  double max_focal = 5.0;
  // Number of logarithmically spaced focal samples for the P3P seeds.
  int num_focal_samples = 32;
  // Seeds refined by Levenberg-Marquardt (best residuals first).
  int max_refined_seeds = 6;
  // Levenberg-Marquardt iterations per seed.
  int max_iterations = 30;
  // Accept a solution if the RMS image residual (normalised units) is below.
  // With noisy minimal samples the 8x7 system has no exact solution; RANSAC's
  // verification decides, so this only drops non-converged seeds.
  double max_residual = 1e-2;

  void Check() const;  // throws std::invalid_argument naming the field
};

int P4Pf(const std::vector<Eigen::Vector2d>& points2D,
         const std::vector<Eigen::Vector3d>& points3D,
         std::vector<CameraPoseFocal>* solutions,
         const P4PfOptions& options = P4PfOptions());

// Levenberg-Marquardt polishing of (R, t, f) on N >= 4 correspondences, as
// used in step 2. Returns the final RMS residual (inf on failure).
double RefinePoseFocal(const std::vector<Eigen::Vector2d>& points2D,
                       const std::vector<Eigen::Vector3d>& points3D, int max_iterations,
                       CameraPoseFocal* pose);

}  // namespace hybridmap
