// P6P DLT: uncalibrated absolute pose (3x4 projection matrix) from six or
// more 2D-3D correspondences, the solver Active Search uses (Sattler et al.,
// TPAMI 2017, Section 6).
//
// Paper: R. Hartley, A. Zisserman, "Multiple View Geometry in Computer
// Vision", 2nd ed., Algorithm 7.1 (normalised DLT for camera matrices).
//
// Equations: x_i ~ P X_i with P = [p1^T; p2^T; p3^T] (11 dof). Each match gives
// two rows of A p = 0, p = vec(P) (12 unknowns):
//   [ X_i^T   0^T   -x_i X_i^T ]
//   [  0^T   X_i^T  -y_i X_i^T ]     (X_i homogeneous, 4-vectors)
// P is the right singular vector of A for the smallest singular value.
// Normalisation: image points and world points are translated to their
// centroid and scaled isotropically (mean distance sqrt(2) resp. sqrt(3)),
// P = T2^-1 P_n T3.
//
// Input: image points in any consistent unit (pixels or normalised); the
// output P maps homogeneous world points to those units, scaled so that
// ||P||_F = 1 and points are in front (P(2,:) X_1 > 0, sign of det(M) fixed).
// Degenerate input (fewer than 6 points, coplanar or collinear world points,
// rank-deficient A) returns 0; otherwise 1.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "hybridmap/solvers/camera_pose.h"

namespace hybridmap {

using ProjectionMatrix = Eigen::Matrix<double, 3, 4>;

int P6PDLT(const std::vector<Eigen::Vector2d>& points2D,
           const std::vector<Eigen::Vector3d>& points3D,
           std::vector<ProjectionMatrix>* projections);

// RQ decomposition P = K [R | t] with K upper triangular, positive diagonal,
// K(2,2) = 1, det(R) = +1. Returns false if P's left 3x3 block is singular.
bool DecomposeProjectionMatrix(const ProjectionMatrix& P, Eigen::Matrix3d* K,
                               CameraPose* cam_from_world);

}  // namespace hybridmap
