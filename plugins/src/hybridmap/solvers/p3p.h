// P3P: calibrated absolute pose from three 2D-3D correspondences.
//
// Paper: J. A. Grunert, "Das Pothenotische Problem in erweiterter Gestalt
// nebst Bemerkungen ueber seine Anwendung in der Geodaesie", 1841; in the
// form reviewed by R. M. Haralick, C. Lee, K. Ottenberg, M. Noelle, "Review
// and analysis of solutions of the three point perspective pose estimation
// problem", IJCV 13(3), 1994 (Section 2.1, Grunert's solution).
//
// Input: unit bearing vectors j_i (normalised image points (x, y, 1),
// normalised to unit length) and world points X_i, i = 1..3.
// Unknowns: depths s_i > 0 with s_i j_i = R X_i + t.
// With a = |X2 - X3|, b = |X1 - X3|, c = |X1 - X2| and
// cos_alpha = j2.j3, cos_beta = j1.j3, cos_gamma = j1.j2 (law of cosines):
//   s2^2 + s3^2 - 2 s2 s3 cos_alpha = a^2
//   s1^2 + s3^2 - 2 s1 s3 cos_beta  = b^2
//   s1^2 + s2^2 - 2 s1 s2 cos_gamma = c^2
// Substituting s2 = u s1, s3 = v s1 and eliminating s1 with the second
// equation gives two equations quadratic in u; their difference is linear in
//   u = N(v) / D(v),
//   N(v) = (a^2 - c^2)(1 + v^2 - 2 v cos_beta) - b^2 (v^2 - 1),
//   D(v) = 2 b^2 (cos_gamma - v cos_alpha),
// and substituting back into b^2 (1 + u^2 - 2u cos_gamma) = c^2 (1 + v^2 -
// 2 v cos_beta) gives Grunert's quartic in v:
//   b^2 (D^2 + N^2 - 2 N D cos_gamma) - c^2 (1 + v^2 - 2 v cos_beta) D^2 = 0.
// The quartic's coefficients are formed here by polynomial arithmetic (not
// transcribed), its real roots found from the companion matrix and polished by
// Newton steps; each root gives s1 = b / sqrt(1 + v^2 - 2 v cos_beta), the
// depths are refined by Gauss-Newton on the three cosine-law equations, and
// (R, t) follows from aligning the two triangles (orthonormal frames).
//
// Returns the number of solutions (0..4) written to `cam_from_world` (cleared
// first). Degenerate input (collinear or coincident world points, parallel
// bearings, non-finite values) returns 0; it never throws on data.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "hybridmap/solvers/camera_pose.h"

namespace hybridmap {

int P3P(const std::vector<Eigen::Vector3d>& bearings, const std::vector<Eigen::Vector3d>& points3D,
        std::vector<CameraPose>* cam_from_world);

// Real roots of c[0] + c[1] x + ... + c[n] x^n (n <= 4 after trimming
// negligible leading coefficients), Newton-polished. Exposed for the tests.
int SolveRealPolynomialRoots(const std::vector<double>& coeffs, std::vector<double>* roots);

}  // namespace hybridmap
