// P4Pf: absolute pose and a single unknown focal length from four 2D-3D
// correspondences (square pixels, zero skew, known principal point).
//
// Problem (Bujnak, Kukelova, Pajdla, "A general solution to the P4P problem
// for camera with unknown focal length", CVPR 2008): find R, t, f with
//   lambda_i (x_i, y_i, 1)^T = diag(f, f, 1) (R X_i + t),  i = 1..4,
// i.e. 8 equations in 7 unknowns (the 4-point problem is over-determined by
// one equation; Bujnak et al. solve it with a Groebner basis).
//
// Three solvers (P4PfOptions::solver): P4PfMinimal, the minimal solver and
// the default; P4PfClosedForm, a least-squares closed form; P4Pf, described
// here: a one-dimensional search over f followed by exact polishing.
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

#include <Eigen/Core>
#include <string>
#include <vector>

#include "hybridmap/solvers/camera_pose.h"

namespace hybridmap {

struct P4PfOptions {
  // Solver of P4PfEstimator: "minimal" (P4PfMinimal, default: up to 8
  // solutions of the minimal problem, ~2.6 us), "macaulay" (P4PfClosedForm:
  // one least-squares solution of the over-determined system, ~13 us) or
  // "search" (P4Pf: focal search plus Levenberg-Marquardt, ~77 us); CPU time.
  std::string solver = "minimal";
  // Focal range, in units of the prior focal used for normalisation: the
  // search range of P4Pf, the accepted range of the closed-form solvers'
  // solutions.
  double min_focal = 0.05;
  double max_focal = 20.0;
  // Number of logarithmically spaced focal samples for the P3P seeds.
  int num_focal_samples = 32;
  // Seeds refined by Levenberg-Marquardt (best residuals first).
  int max_refined_seeds = 6;
  // Levenberg-Marquardt iterations per seed.
  int max_iterations = 30;
  // Accept a solution if the RMS image residual on the 4 points (normalised
  // units) is below. With noisy minimal samples the 8x7 system has no exact
  // solution; RANSAC's verification decides, so this only drops non-converged
  // seeds and, for P4PfMinimal, the roots that violate the fourth equation.
  double max_residual = 1e-2;
  // P4PfClosedForm: Levenberg-Marquardt iterations polishing its solution on
  // the 8 equations (0: none).
  int polish_iterations = 1;
  // P4PfMinimal: Newton steps polishing each root on its three quadrics.
  int newton_steps = 1;
  // P4PfMinimal: Levenberg-Marquardt iterations on the 8 equations per
  // solution (0: none). One brings noisy samples closer (within 5% focal and
  // 1 degree: 63% -> 81% at 0.5 px) for ~1.3 us a solve, which the RANSAC
  // path does not repay (it refines the best model; bench_solvers).
  int minimal_polish_iterations = 0;

  void Check() const;  // throws std::invalid_argument naming the field
};

// The precondition of every P4Pf solver: at least four correspondences, the
// first four finite (otherwise a solver returns no solution).
bool HasFourFiniteCorrespondences(const std::vector<Eigen::Vector2d>& points2D,
                                  const std::vector<Eigen::Vector3d>& points3D);

int P4Pf(const std::vector<Eigen::Vector2d>& points2D, const std::vector<Eigen::Vector3d>& points3D,
         std::vector<CameraPoseFocal>* solutions, const P4PfOptions& options = P4PfOptions());

// Closed-form P4Pf, no search. Unknowns: the depths lambda_i of the four
// points along the rays x~_i = (x_i, y_i, 1) of the image points (image
// units, focal f unknown), K = diag(f, f, 1). The camera-frame edges
// K^-1 c_j, c_j = lambda_{j+1} x~_{j+1} - lambda_1 x~_1 (j = 1..3), must have
// the Gram matrix G = E^T E of the world edges E = [X_2 - X_1, X_3 - X_1,
// X_4 - X_1], i.e. with C = [c_1 c_2 c_3]:
//   H(lambda) = C G^-1 C^T = K^2 = diag(f^2, f^2, 1).
// H is quadratic in lambda; its four focal-free conditions
//   H_12 = H_13 = H_23 = 0,  H_11 = H_22
// are four quadrics in lambda in P^3, one more than the three unknowns (the
// 4-point problem is over-determined by one equation). Multiplied by the 10
// monomials of degree 2 they give a 40 x 35 Macaulay matrix at degree 4
// whose null space is one-dimensional (40 products less 6 Koszul syzygies =
// 34 independent rows): the degree-4 monomial vector of the solution. It is
// found by least squares with the coefficient of lambda_1^4 fixed to 1
// (lambda_1 > 0: a depth); lambda_k = the coefficient of lambda_1^3 lambda_k;
// then f^2 = (H_11 + H_22) / 2 H_33 and the depth scale from H_33 = 1. The
// pose follows from the camera points lambda_i K^-1 x~_i by the orthogonal
// Procrustes (Kabsch) alignment with X_i, then polish_iterations of
// RefinePoseFocal on the 8 equations. With noisy points the least-squares
// null vector averages the 8 equations (what RANSAC needs). One solution;
// none if the points are coplanar, a depth is not positive, a point is
// behind the camera or f lies outside [min_focal, max_focal].
// Input normalisation as for P4Pf (pixels minus principal point over a focal
// prior, so f is O(1)); options' search fields are unused.
int P4PfClosedForm(const std::vector<Eigen::Vector2d>& points2D,
                   const std::vector<Eigen::Vector3d>& points3D,
                   std::vector<CameraPoseFocal>* solutions,
                   const P4PfOptions& options = P4PfOptions());

// Minimal P4Pf (the formulation of Larsson, Kukelova, Oskarsson, Astrom,
// "Making minimal solvers for absolute pose estimation compact and robust",
// ICCV 2017, solved as three quadrics in three unknowns as in Kukelova,
// Heller, Fitzgibbon, "Efficient intersection of three quadrics and
// applications in computer vision", CVPR 2016 (E3Q3)). Camera matrix
// P = diag(1, 1, 1/f) [R t] up to scale s, rows P1, P2, P3; world points
// centred and scaled (X~_i homogeneous).
//   1. The third component of x~_i x P X~_i = 0, x_i P2.X~_i - y_i P1.X~_i = 0,
//      involves only p = (P1, P2): 4 linear equations in 8 unknowns, a
//      4-dimensional null space. Chart: p = n0 + B a, a in R^3, with
//      phi(p) = sum_i (x_i P1 + y_i P2).X~_i = 1 and phi(B) = 0; phi is
//      (s / f) sum_i d_i |x_i|^2 (d_i the depths), positive for a camera in
//      front of the points, so the chart never misses the solution.
//   2. x_i times the second and y_i times the first component give
//      |x_i|^2 P3.X~_i = (x_i P1 + y_i P2).X~_i: P3 is affine in a too.
//   3. With r1, r2, v the rotation parts of P1, P2, P3: r1.r2 = 0,
//      |r1|^2 = |r2|^2, v.r1 = 0 are three quadrics in a (v.r2 = 0 is the
//      over-determining fourth). Hiding one unknown and eliminating the
//      other two's square terms gives a 3x3 polynomial matrix whose
//      determinant is the degree-8 resultant; its real roots by Sturm
//      sequences (sturm.h), the two others from the matrix's null vector,
//      then newton_steps Newton steps on the three quadrics.
//   4. R = (r1 / s, r2 / s, r1 x r2 / s^2), s / f = v.r3, t from the fourth
//      column; minimal_polish_iterations of RefinePoseFocal on the 8
//      equations (with noise the fourth equation is otherwise ignored). Kept: solutions with f in
//      [min_focal, max_focal], the four points in front of the camera and an RMS reprojection
//      residual on the four points below max_residual (this drops the roots that violate the fourth
//      equation), sorted by that residual.
// No solution for coplanar or collinear points (the 4x4 matrix of X~_i is
// singular) or an image point at the principal point (step 1 loses rank).
// Input normalisation as for P4Pf (pixels minus principal point over a focal
// prior, so f is O(1)); options' search fields are unused.
int P4PfMinimal(const std::vector<Eigen::Vector2d>& points2D,
                const std::vector<Eigen::Vector3d>& points3D,
                std::vector<CameraPoseFocal>* solutions,
                const P4PfOptions& options = P4PfOptions());

// Levenberg-Marquardt polishing of (R, t, f) on N >= 4 correspondences, as
// used in step 2. Returns the final RMS residual (inf on failure).
double RefinePoseFocal(const std::vector<Eigen::Vector2d>& points2D,
                       const std::vector<Eigen::Vector3d>& points3D, int max_iterations,
                       CameraPoseFocal* pose);

}  // namespace hybridmap
