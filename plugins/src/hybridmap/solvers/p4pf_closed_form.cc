// Closed-form P4Pf (depths from a degree-4 Macaulay matrix); see
// hybridmap/solvers/p4pf.h for the equations.
#include <Eigen/Dense>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <array>
#include <cmath>
#include <limits>

#include "hybridmap/solvers/p4pf.h"

namespace hybridmap {
namespace {

// Monomials of degree 2 and 4 in (l1, l2, l3, l4), and the index of the
// product of two degree-2 monomials among the degree-4 ones.
struct MonomialTables {
  std::array<std::array<int, 4>, 10> deg2;
  std::array<std::array<int, 4>, 35> deg4;
  std::array<std::array<int, 10>, 10> product;  // product[a][b] -> degree-4 index
  int l1_pow4 = -1;
  std::array<int, 4> l1_cubed_times;  // index of l1^3 l_k
  MonomialTables() {
    int n2 = 0, n4 = 0;
    for (int a = 0; a <= 4; ++a)
      for (int b = 0; a + b <= 4; ++b)
        for (int c = 0; a + b + c <= 4; ++c) {
          const int d = 4 - a - b - c;
          deg4[n4++] = {a, b, c, d};
        }
    for (int i = 0; i < 4; ++i)
      for (int j = i; j < 4; ++j) {
        std::array<int, 4> e = {0, 0, 0, 0};
        ++e[i];
        ++e[j];
        deg2[n2++] = e;
      }
    auto find4 = [&](const std::array<int, 4>& e) {
      for (int k = 0; k < 35; ++k)
        if (deg4[k] == e) return k;
      return -1;
    };
    for (int a = 0; a < 10; ++a)
      for (int b = 0; b < 10; ++b) {
        std::array<int, 4> e;
        for (int k = 0; k < 4; ++k) e[k] = deg2[a][k] + deg2[b][k];
        product[a][b] = find4(e);
      }
    l1_pow4 = find4({4, 0, 0, 0});
    for (int k = 0; k < 4; ++k) {
      std::array<int, 4> e = {3, 0, 0, 0};
      ++e[k];
      l1_cubed_times[k] = find4(e);
    }
  }
};

const MonomialTables& Tables() {
  static const MonomialTables tables;
  return tables;
}

// Coefficients of lambda^T Q lambda on the degree-2 monomials (Q symmetric).
std::array<double, 10> QuadricCoefficients(const Eigen::Matrix4d& Q) {
  std::array<double, 10> c;
  int n = 0;
  for (int i = 0; i < 4; ++i)
    for (int j = i; j < 4; ++j) c[n++] = i == j ? Q(i, i) : Q(i, j) + Q(j, i);
  return c;
}

}  // namespace

int P4PfClosedForm(const std::vector<Eigen::Vector2d>& points2D,
                   const std::vector<Eigen::Vector3d>& points3D,
                   std::vector<CameraPoseFocal>* solutions, const P4PfOptions& options) {
  solutions->clear();
  if (!HasFourFiniteCorrespondences(points2D, points3D)) return 0;
  const MonomialTables& T = Tables();
  // World edges from point 1, scaled to unit mean length.
  Eigen::Matrix3d E;
  for (int j = 0; j < 3; ++j) E.col(j) = points3D[j + 1] - points3D[0];
  const double scale = (E.col(0).norm() + E.col(1).norm() + E.col(2).norm()) / 3.0;
  if (!(scale > 0.0)) return 0;
  E /= scale;
  const Eigen::Matrix3d G = E.transpose() * E;
  const double det = G.determinant();
  if (!(std::abs(det) > 1e-10)) return 0;  // coplanar or collinear points
  const Eigen::Matrix3d Ginv = G.inverse();
  // rho_a = L_a lambda: component a of the camera-frame edges
  // lambda_{j+1} x~_{j+1} - lambda_1 x~_1 (x~ = (x, y, 1)).
  std::array<Eigen::Matrix<double, 3, 4>, 3> L;
  for (int a = 0; a < 3; ++a) {
    L[a].setZero();
    const double c1 = a < 2 ? points2D[0][a] : 1.0;
    for (int j = 0; j < 3; ++j) {
      L[a](j, 0) = -c1;
      L[a](j, j + 1) = a < 2 ? points2D[j + 1][a] : 1.0;
    }
  }
  auto Q = [&](int a, int b) -> Eigen::Matrix4d {
    const Eigen::Matrix4d q = L[a].transpose() * Ginv * L[b];
    return 0.5 * (q + q.transpose());
  };
  const Eigen::Matrix4d Q11 = Q(0, 0), Q22 = Q(1, 1);
  std::array<std::array<double, 10>, 4> quadrics = {
      QuadricCoefficients(Q(0, 1)), QuadricCoefficients(Q(0, 2)), QuadricCoefficients(Q(1, 2)),
      QuadricCoefficients(Q11 - Q22)};
  for (auto& q : quadrics) {  // equilibrate
    double m = 0.0;
    for (double v : q) m = std::max(m, std::abs(v));
    if (!(m > 0.0)) return 0;
    for (double& v : q) v /= m;
  }
  // Macaulay matrix at degree 4 (40 x 35); least squares with the
  // coefficient of l1^4 fixed to 1, by Householder QR (the normal equations
  // square a condition number of up to 1e7).
  const int f = T.l1_pow4;
  Eigen::Matrix<double, 40, 34> M = Eigen::Matrix<double, 40, 34>::Zero();
  Eigen::Matrix<double, 40, 1> rhs = Eigen::Matrix<double, 40, 1>::Zero();
  int row = 0;
  for (const auto& q : quadrics) {
    for (int m = 0; m < 10; ++m, ++row) {
      for (int k = 0; k < 10; ++k) {
        const int col = T.product[m][k];
        if (col == f) {
          rhs[row] -= q[k];
        } else {
          M(row, col < f ? col : col - 1) += q[k];
        }
      }
    }
  }
  const Eigen::Matrix<double, 34, 1> v = M.householderQr().solve(rhs);
  if (!v.allFinite()) return 0;
  auto value = [&](int idx) { return idx == f ? 1.0 : v[idx < f ? idx : idx - 1]; };
  Eigen::Vector4d lambda;
  for (int k = 0; k < 4; ++k) lambda[k] = value(T.l1_cubed_times[k]);
  // Camera-frame edges C (columns), H = C G^-1 C^T = diag(F, F, 1) s^2.
  Eigen::Matrix3d C;
  const Eigen::Vector3d x1(points2D[0].x(), points2D[0].y(), 1.0);
  for (int j = 0; j < 3; ++j)
    C.col(j) = lambda[j + 1] * Eigen::Vector3d(points2D[j + 1].x(), points2D[j + 1].y(), 1.0) -
               lambda[0] * x1;
  const Eigen::Matrix3d H = C * Ginv * C.transpose();
  if (!(H(2, 2) > 0.0)) return 0;
  const double F = 0.5 * (H(0, 0) + H(1, 1)) / H(2, 2);
  if (!(F > 0.0) || !std::isfinite(F)) return 0;
  const double focal = std::sqrt(F);
  const double s = 1.0 / std::sqrt(H(2, 2));
  lambda *= s;
  if (lambda[0] < 0.0) lambda = -lambda;  // the sign of the depths is free in H
  if (!(lambda.minCoeff() > 0.0)) return 0;
  // Camera points, then the rigid motion (Kabsch) on the 4 points.
  std::array<Eigen::Vector3d, 4> Y;
  Eigen::Vector3d cy = Eigen::Vector3d::Zero(), cx = Eigen::Vector3d::Zero();
  for (int i = 0; i < 4; ++i) {
    Y[i] =
        lambda[i] * scale * Eigen::Vector3d(points2D[i].x() / focal, points2D[i].y() / focal, 1.0);
    cy += Y[i] / 4.0;
    cx += points3D[i] / 4.0;
  }
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i = 0; i < 4; ++i) cov += (Y[i] - cy) * (points3D[i] - cx).transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0) D(2, 2) = -1.0;
  CameraPoseFocal pose;
  pose.cam_from_world.rotation = svd.matrixU() * D * svd.matrixV().transpose();
  pose.cam_from_world.translation = cy - pose.cam_from_world.rotation * cx;
  pose.focal = focal;
  if (options.polish_iterations > 0) {
    CameraPoseFocal polished = pose;
    const double rms = RefinePoseFocal(points2D, points3D, options.polish_iterations, &polished);
    if (std::isfinite(rms)) pose = polished;
  }
  if (!pose.cam_from_world.rotation.allFinite() || !pose.cam_from_world.translation.allFinite())
    return 0;
  if (!(pose.focal >= options.min_focal && pose.focal <= options.max_focal)) return 0;
  for (int i = 0; i < 4; ++i)
    if (!(pose.cam_from_world.Transform(points3D[i]).z() > 0.0)) return 0;
  solutions->push_back(pose);
  return 1;
}

}  // namespace hybridmap
