// Normalised 6-point DLT; see hybridmap/solvers/p6p_dlt.h.
#include "hybridmap/solvers/p6p_dlt.h"

#include <Eigen/Dense>
#include <cmath>

namespace hybridmap {

int P6PDLT(const std::vector<Eigen::Vector2d>& points2D,
           const std::vector<Eigen::Vector3d>& points3D,
           std::vector<ProjectionMatrix>* projections) {
  projections->clear();
  const size_t n = points2D.size();
  if (n < 6 || points3D.size() != n) return 0;
  Eigen::Vector2d c2 = Eigen::Vector2d::Zero();
  Eigen::Vector3d c3 = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    if (!points2D[i].allFinite() || !points3D[i].allFinite()) return 0;
    c2 += points2D[i];
    c3 += points3D[i];
  }
  c2 /= static_cast<double>(n);
  c3 /= static_cast<double>(n);
  double d2 = 0.0, d3 = 0.0;
  for (size_t i = 0; i < n; ++i) {
    d2 += (points2D[i] - c2).norm();
    d3 += (points3D[i] - c3).norm();
  }
  d2 /= static_cast<double>(n);
  d3 /= static_cast<double>(n);
  if (!(d2 > 0.0) || !(d3 > 0.0)) return 0;
  const double s2 = std::sqrt(2.0) / d2;
  const double s3 = std::sqrt(3.0) / d3;

  // Coplanarity / collinearity check of the world points (DLT is degenerate).
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = (points3D[i] - c3) * s3;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  if (!(eig.eigenvalues()(0) > 1e-10 * eig.eigenvalues()(2))) return 0;

  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(2 * n, 12);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d x = (points2D[i] - c2) * s2;
    Eigen::Vector4d X;
    X << (points3D[i] - c3) * s3, 1.0;
    A.block<1, 4>(2 * i, 0) = X.transpose();
    A.block<1, 4>(2 * i, 8) = -x.x() * X.transpose();
    A.block<1, 4>(2 * i + 1, 4) = X.transpose();
    A.block<1, 4>(2 * i + 1, 8) = -x.y() * X.transpose();
  }
  Eigen::Matrix<double, 12, 1> p;
  Eigen::VectorXd sv;
  if (n == 6) {
    // 12 x 12: full SVD is fine; one null vector expected.
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
    sv = svd.singularValues();
    p = svd.matrixV().col(11);
    // Rank check: the 11th singular value must be clearly non-zero.
    if (!(sv(10) > 1e-10 * sv(0))) return 0;
  } else {
    const Eigen::Matrix<double, 12, 12> AtA = A.transpose() * A;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 12, 12>> es(AtA);
    p = es.eigenvectors().col(0);
    if (!(es.eigenvalues()(1) > 1e-20 * es.eigenvalues()(11))) return 0;
  }
  ProjectionMatrix Pn;
  Pn.row(0) = p.segment<4>(0).transpose();
  Pn.row(1) = p.segment<4>(4).transpose();
  Pn.row(2) = p.segment<4>(8).transpose();
  Eigen::Matrix3d T2inv = Eigen::Matrix3d::Identity();
  T2inv(0, 0) = T2inv(1, 1) = 1.0 / s2;
  T2inv.block<2, 1>(0, 2) = c2;
  Eigen::Matrix4d T3 = Eigen::Matrix4d::Identity();
  T3.block<3, 3>(0, 0) *= s3;
  T3.block<3, 1>(0, 3) = -s3 * c3;
  ProjectionMatrix P = T2inv * Pn * T3;
  if (!P.allFinite()) return 0;
  P /= P.norm();
  // Sign: first point in front of the camera.
  if (P.row(2).dot(points3D[0].homogeneous()) < 0.0) P = -P;
  projections->push_back(P);
  return 1;
}

bool DecomposeProjectionMatrix(const ProjectionMatrix& P, Eigen::Matrix3d* K,
                               CameraPose* cam_from_world) {
  Eigen::Matrix3d M = P.leftCols<3>();
  Eigen::Vector3d p4 = P.col(3);
  if (!(std::abs(M.determinant()) > 1e-14 * std::pow(M.norm(), 3))) return false;
  if (M.determinant() < 0.0) {
    M = -M;
    p4 = -p4;
  }
  // RQ via QR of the flipped transpose.
  Eigen::Matrix3d flip;
  flip << 0, 0, 1, 0, 1, 0, 1, 0, 0;
  const Eigen::Matrix3d Mt = (flip * M).transpose();
  Eigen::HouseholderQR<Eigen::Matrix3d> qr(Mt);
  Eigen::Matrix3d Q = qr.householderQ();
  Eigen::Matrix3d R = qr.matrixQR().triangularView<Eigen::Upper>();
  Eigen::Matrix3d Kk = flip * R.transpose() * flip;
  Eigen::Matrix3d Rot = flip * Q.transpose();
  // Make K's diagonal positive.
  for (int i = 0; i < 3; ++i) {
    if (Kk(i, i) < 0.0) {
      Kk.col(i) *= -1.0;
      Rot.row(i) *= -1.0;
    }
  }
  if (Rot.determinant() < 0.0) return false;  // cannot happen with det(M) > 0
  const Eigen::Vector3d t = Kk.inverse() * p4;
  const double s = Kk(2, 2);
  *K = Kk / s;
  cam_from_world->rotation = Rot;
  cam_from_world->translation = t;
  return K->allFinite() && t.allFinite();
}

}  // namespace hybridmap
