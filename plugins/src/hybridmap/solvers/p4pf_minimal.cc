// Minimal P4Pf: three quadrics in the null-space coefficients, a degree-8
// resultant by hiding one variable (E3Q3), Sturm roots; see
// hybridmap/solvers/p4pf.h for the equations.
#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>

#include "hybridmap/solvers/p4pf.h"
#include "hybridmap/solvers/sturm.h"

namespace hybridmap {
namespace {

// Quadric in (a1, a2, a3) on the monomials
//   1, a1, a2, a3, a1a1, a1a2, a1a3, a2a2, a2a3, a3a3.
using Quadric = std::array<double, 10>;
// Index of a_i a_j (i, j in 0..2) in a Quadric.
constexpr int kQuad[3][3] = {{4, 5, 6}, {5, 7, 8}, {6, 8, 9}};

// Adds the product of the affine forms u0 + u.a and v0 + v.a to q.
void AddProduct(const Eigen::Vector4d& u, const Eigen::Vector4d& v, double sign, Quadric* q) {
  (*q)[0] += sign * u[0] * v[0];
  for (int i = 0; i < 3; ++i) (*q)[1 + i] += sign * (u[0] * v[1 + i] + u[1 + i] * v[0]);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) (*q)[kQuad[i][j]] += sign * u[1 + i] * v[1 + j];
}

double Evaluate(const Quadric& q, const Eigen::Vector3d& a) {
  double v = q[0] + q[1] * a[0] + q[2] * a[1] + q[3] * a[2];
  for (int i = 0; i < 3; ++i)
    for (int j = i; j < 3; ++j) v += q[kQuad[i][j]] * a[i] * a[j];
  return v;
}

Eigen::Vector3d Gradient(const Quadric& q, const Eigen::Vector3d& a) {
  Eigen::Vector3d g(q[1], q[2], q[3]);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) g[i] += (i == j ? 2.0 : 1.0) * q[kQuad[i][j]] * a[j];
  return g;
}

// Polynomials in the hidden variable, ascending coefficients.
template <size_t A, size_t B>
std::array<double, A + B - 1> Mul(const std::array<double, A>& a, const std::array<double, B>& b) {
  std::array<double, A + B - 1> c{};
  for (size_t i = 0; i < A; ++i)
    for (size_t j = 0; j < B; ++j) c[i + j] += a[i] * b[j];
  return c;
}
template <size_t A, size_t B>
std::array<double, (A > B ? A : B)> Add(const std::array<double, A>& a,
                                        const std::array<double, B>& b, double sb = 1.0) {
  std::array<double, (A > B ? A : B)> c{};
  for (size_t i = 0; i < A; ++i) c[i] += a[i];
  for (size_t i = 0; i < B; ++i) c[i] += sb * b[i];
  return c;
}
template <size_t A>
double Eval(const std::array<double, A>& a, double z) {
  double v = a[A - 1];
  for (size_t i = A - 1; i-- > 0;) v = v * z + a[i];
  return v;
}

using Poly1 = std::array<double, 2>;  // degree 1
using Poly2 = std::array<double, 3>;
using Poly3 = std::array<double, 4>;
using Poly4 = std::array<double, 5>;

// Real solutions of three quadrics in a = (a1, a2, a3). The variable `h`
// whose hiding leaves the best-conditioned matrix of the two others' square
// terms is hidden: with (u, w) the other two, each quadric reads
//   C_k (u^2, uw, w^2) + p_k(h) u + q_k(h) w + r_k(h),
// and C^-1 turns the three into u^2 = -(P1 u + Q1 w + R1), uw = ..., w^2 = ...
// (P, Q linear, R quadratic in h). The two compatibilities u (uw) = w (u^2)
// and w (uw) = u (w^2), and w times the first, are linear in (u, w, 1) with
// coefficient degrees (2, 2, 3), (2, 2, 3), (3, 3, 4): their 3x3 determinant
// is the degree-8 resultant in h. For each real root, (u, w) is the null
// vector of the 3x3 matrix, then Newton steps on the three quadrics.
int SolveThreeQuadrics(const std::array<Quadric, 3>& q, int newton_steps,
                       std::array<Eigen::Vector3d, 8>* solutions) {
  int hidden = -1;
  double best_score = 0.0;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (int h = 0; h < 3; ++h) {
    const int u = h == 0 ? 1 : 0, w = h == 2 ? 1 : 2;
    Eigen::Matrix3d Ch;
    for (int k = 0; k < 3; ++k)
      Ch.row(k) << q[k][kQuad[u][u]], q[k][kQuad[u][w]], q[k][kQuad[w][w]];
    const double norms = Ch.row(0).norm() * Ch.row(1).norm() * Ch.row(2).norm();
    const double score = norms > 0.0 ? std::abs(Ch.determinant()) / norms : 0.0;
    if (score > best_score) {
      best_score = score;
      hidden = h;
      C = Ch;
    }
  }
  if (hidden < 0 || !(best_score > 1e-12)) return 0;
  const int h = hidden, u = h == 0 ? 1 : 0, w = h == 2 ? 1 : 2;
  const Eigen::Matrix3d Ci = C.inverse();
  // Per quadric: u coefficient (linear in h), w coefficient, constant (quadratic).
  std::array<Poly1, 3> pu, pw;
  std::array<Poly2, 3> pc;
  for (int k = 0; k < 3; ++k) {
    pu[k] = {q[k][1 + u], q[k][kQuad[u][h]]};
    pw[k] = {q[k][1 + w], q[k][kQuad[w][h]]};
    pc[k] = {q[k][0], q[k][1 + h], q[k][kQuad[h][h]]};
  }
  std::array<Poly1, 3> P, Q;
  std::array<Poly2, 3> R;
  for (int k = 0; k < 3; ++k) {
    P[k] = {0, 0};
    Q[k] = {0, 0};
    R[k] = {0, 0, 0};
    for (int l = 0; l < 3; ++l) {
      for (int d = 0; d < 2; ++d) {
        P[k][d] += Ci(k, l) * pu[l][d];
        Q[k][d] += Ci(k, l) * pw[l][d];
      }
      for (int d = 0; d < 3; ++d) R[k][d] += Ci(k, l) * pc[l][d];
    }
  }
  // Row A: u (uw) - w (u^2) reduced; row B: w (uw) - u (w^2); row W: w A.
  const Poly2 Au = Add(Add(Mul(Q[0], P[2]), Mul(Q[1], P[1]), -1.0), R[1]);
  const Poly2 Aw = Add(Add(Mul(Q[0], Q[2]), Mul(P[1], Q[0]), -1.0),
                       Add(Mul(Add(Q[1], P[0], -1.0), Q[1]), R[0]), -1.0);
  const Poly3 A1 =
      Add(Add(Mul(Q[0], R[2]), Mul(P[1], R[0]), -1.0), Mul(Add(Q[1], P[0], -1.0), R[1]), -1.0);
  const Poly2 Bu = Add(Add(Mul(P[2], P[0]), Mul(Add(P[1], Q[2], -1.0), P[1]), -1.0),
                       Add(Mul(Q[1], P[2]), R[2]), -1.0);
  const Poly2 Bw = Add(Add(Mul(P[2], Q[0]), Mul(P[1], Q[1]), -1.0), R[1]);
  const Poly3 B1 =
      Add(Add(Mul(P[2], R[0]), Mul(Add(P[1], Q[2], -1.0), R[1]), -1.0), Mul(Q[1], R[2]), -1.0);
  // w (Au u + Aw w + A1): Au uw + Aw w^2 + A1 w, with uw and w^2 reduced.
  const Poly3 Wu = Add(Mul(Au, P[1]), Mul(Aw, P[2]), 1.0);
  const Poly3 Ww = Add(Add(Mul(Au, Q[1]), Mul(Aw, Q[2])), A1, -1.0);
  const Poly4 W1 = Add(Mul(Au, R[1]), Mul(Aw, R[2]));
  // (Wu, Ww, W1) is the negated row, which leaves the determinant's roots.
  std::array<double, 9> det{};
  auto add3 = [&det](const auto& a, const auto& b, const auto& c, double sign) {
    const auto p = Mul(Mul(a, b), c);
    for (size_t i = 0; i < p.size(); ++i) det[i] += sign * p[i];
  };
  add3(Au, Bw, W1, 1.0);
  add3(Aw, B1, Wu, 1.0);
  add3(A1, Bu, Ww, 1.0);
  add3(A1, Bw, Wu, -1.0);
  add3(Au, B1, Ww, -1.0);
  add3(Aw, Bu, W1, -1.0);
  double roots[8];
  const int num_roots = RealRootsSturm(det.data(), 8, roots);
  int num = 0;
  for (int r = 0; r < num_roots; ++r) {
    const double z = roots[r];
    const Eigen::Vector3d a_row(Eval(Au, z), Eval(Aw, z), Eval(A1, z));
    const Eigen::Vector3d b_row(Eval(Bu, z), Eval(Bw, z), Eval(B1, z));
    const Eigen::Vector3d w_row(Eval(Wu, z), Eval(Ww, z), Eval(W1, z));
    // The null vector (u, w, 1): the longest cross product of two rows.
    Eigen::Vector3d v = a_row.cross(b_row);
    for (const Eigen::Vector3d& c : {a_row.cross(w_row), b_row.cross(w_row)})
      if (c.squaredNorm() > v.squaredNorm()) v = c;
    if (!(std::abs(v[2]) > 1e-14 * v.norm())) continue;
    Eigen::Vector3d a;
    a[u] = v[0] / v[2];
    a[w] = v[1] / v[2];
    a[h] = z;
    for (int it = 0; it < newton_steps; ++it) {
      Eigen::Matrix3d J;
      Eigen::Vector3d F;
      for (int k = 0; k < 3; ++k) {
        F[k] = Evaluate(q[k], a);
        J.row(k) = Gradient(q[k], a).transpose();
      }
      const double det = J.determinant();
      if (!(std::abs(det) > 1e-300)) break;
      const Eigen::Vector3d step = J.inverse() * F;
      if (!step.allFinite()) break;
      a -= step;
    }
    if (!a.allFinite()) continue;
    (*solutions)[num++] = a;
  }
  return num;
}

}  // namespace

int P4PfMinimal(const std::vector<Eigen::Vector2d>& points2D,
                const std::vector<Eigen::Vector3d>& points3D,
                std::vector<CameraPoseFocal>* solutions, const P4PfOptions& options) {
  solutions->clear();
  if (!HasFourFiniteCorrespondences(points2D, points3D)) return 0;
  // World points centred and scaled to unit mean distance (conditioning).
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (int i = 0; i < 4; ++i) centroid += 0.25 * points3D[i];
  double scale = 0.0;
  for (int i = 0; i < 4; ++i) scale += 0.25 * (points3D[i] - centroid).norm();
  if (!(scale > 0.0) || !std::isfinite(scale)) return 0;
  Eigen::Matrix4d Xh;  // rows ((X_i - centroid) / scale, 1)
  for (int i = 0; i < 4; ++i) Xh.row(i) << ((points3D[i] - centroid) / scale).transpose(), 1.0;
  const double volume = Xh.determinant();     // 6x the tetrahedron's volume
  if (!(std::abs(volume) > 1e-10)) return 0;  // coplanar or collinear points
  // The cross-product equations x_i P2.X_i - y_i P1.X_i = 0 on the first two
  // rows p = (P1, P2) of the camera matrix: a 4-dimensional null space.
  Eigen::Matrix<double, 8, 4> At;  // A^T
  Eigen::Matrix<double, 4, 8> G;   // rows (x_i X_i, y_i X_i): b_i = G_i p
  Eigen::Vector4d sq;              // |x_i|^2
  for (int i = 0; i < 4; ++i) {
    const double x = points2D[i].x(), y = points2D[i].y();
    At.col(i) << -y * Xh.row(i).transpose(), x * Xh.row(i).transpose();
    G.row(i) << x * Xh.row(i), y * Xh.row(i);
    sq[i] = x * x + y * y;
  }
  const Eigen::HouseholderQR<Eigen::Matrix<double, 8, 4>> qr(At);
  const auto& QR = qr.matrixQR();
  const double rmax = std::abs(QR(0, 0));
  for (int i = 1; i < 4; ++i)
    if (!(std::abs(QR(i, i)) > 1e-10 * rmax)) return 0;  // a point at the principal point
  // Null space: the last 4 columns of Q, Q applied to (0; I) (not formed whole).
  Eigen::Matrix<double, 8, 4> N = Eigen::Matrix<double, 8, 4>::Zero();
  N.bottomRows<4>().setIdentity();
  N.applyOnTheLeft(qr.householderQ());
  // Chart phi(p) = sum_i b_i = (s / f) sum_i d_i |x_i|^2 > 0 for a camera in
  // front of the points: p = n0 + B a with phi(n0) = 1, phi(B) = 0.
  const Eigen::Matrix<double, 8, 1> c = G.colwise().sum().transpose();
  const Eigen::Vector4d cN = N.transpose() * c;
  const double cn2 = cN.squaredNorm();
  if (!(cn2 > 0.0)) return 0;
  const Eigen::Matrix<double, 8, 1> n0 = N * cN / cn2;
  // Orthonormal complement of cN in R^4 (a Householder reflection).
  Eigen::Vector4d hv = cN / std::sqrt(cn2);
  hv[0] += hv[0] >= 0.0 ? 1.0 : -1.0;
  const Eigen::Matrix4d H =
      Eigen::Matrix4d::Identity() - (2.0 / hv.squaredNorm()) * hv * hv.transpose();
  const Eigen::Matrix<double, 8, 3> B = N * H.rightCols<3>();
  Eigen::Matrix<double, 8, 4> Pp;  // p(a) = Pp (1, a)
  Pp << n0, B;
  // Third row from x_i (P1.X_i - x_i P3.X_i) + y_i (P2.X_i - y_i P3.X_i) = 0:
  // |x_i|^2 P3.X_i = b_i, so P3 = Xh^-1 diag(1 / |x_i|^2) G p(a) = P3a (1, a).
  if (!(sq.minCoeff() > 0.0)) return 0;
  const Eigen::Matrix4d P3a = Xh.inverse() * (sq.cwiseInverse().asDiagonal() * (G * Pp));
  // Quadrics: r1.r2 = 0, |r1|^2 - |r2|^2 = 0, v.r1 = 0 (v = P3's first three);
  // v.r2 = 0 is the fourth, over-determining equation, checked through the
  // reprojection residual below.
  std::array<Quadric, 3> quadrics{};
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector4d r1 = Pp.row(k).transpose(), r2 = Pp.row(4 + k).transpose();
    const Eigen::Vector4d v = P3a.row(k).transpose();
    AddProduct(r1, r2, 1.0, &quadrics[0]);
    AddProduct(r1, r1, 1.0, &quadrics[1]);
    AddProduct(r2, r2, -1.0, &quadrics[1]);
    AddProduct(v, r1, 1.0, &quadrics[2]);
  }
  for (Quadric& qd : quadrics) {  // equilibrate
    double m = 0.0;
    for (double v : qd) m = std::max(m, std::abs(v));
    if (!(m > 0.0) || !std::isfinite(m)) return 0;
    for (double& v : qd) v /= m;
  }
  std::array<Eigen::Vector3d, 8> alphas;
  const int num_alphas = SolveThreeQuadrics(quadrics, options.newton_steps, &alphas);
  struct Candidate {
    double rms;
    CameraPoseFocal pose;
  };
  std::array<Candidate, 8> candidates;
  int num = 0;
  for (int s = 0; s < num_alphas; ++s) {
    const Eigen::Vector4d a1(1.0, alphas[s][0], alphas[s][1], alphas[s][2]);
    const Eigen::Matrix<double, 8, 1> p = Pp * a1;
    const Eigen::Vector4d P1 = p.head<4>(), P2 = p.tail<4>(), P3 = P3a * a1;
    const Eigen::Vector3d r1 = P1.head<3>(), r2 = P2.head<3>();
    const double s1 = r1.norm(), s2 = r2.norm();
    if (!(s1 > 0.0) || !(s2 > 0.0)) continue;
    const double sc = 0.5 * (s1 + s2);
    // Rows 1, 2 of the rotation (orthogonal up to rounding), row 3 their cross.
    Eigen::Matrix3d R;
    R.row(0) = r1 / s1;
    R.row(1) = (r2 / s2 - (r2 / s2).dot(R.row(0).transpose()) * R.row(0).transpose()).normalized();
    R.row(2) = R.row(0).cross(R.row(1));
    const double wv = P3.head<3>().dot(R.row(2).transpose());  // s / f
    if (!(wv > 0.0)) continue;
    CameraPoseFocal pose;
    pose.focal = sc / wv;
    const Eigen::Vector3d t_scaled(P1[3] / sc, P2[3] / sc, P3[3] / wv);
    // Camera frame of the scaled points: R (X - centroid) / scale + t_scaled.
    pose.cam_from_world.rotation = R;
    pose.cam_from_world.translation = scale * t_scaled - R * centroid;
    if (options.minimal_polish_iterations > 0) {
      // With noise the exact solution of three quadrics ignores the fourth:
      // Levenberg-Marquardt on all 8 equations.
      CameraPoseFocal polished = pose;
      if (std::isfinite(
              RefinePoseFocal(points2D, points3D, options.minimal_polish_iterations, &polished)))
        pose = polished;
    }
    if (!(pose.focal >= options.min_focal && pose.focal <= options.max_focal)) continue;
    if (!pose.cam_from_world.rotation.allFinite() || !pose.cam_from_world.translation.allFinite())
      continue;
    double sum = 0.0;
    bool in_front = true;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d X = pose.cam_from_world.Transform(points3D[i]);
      if (!(X.z() > 0.0)) {
        in_front = false;
        break;
      }
      sum += (pose.focal * X.head<2>() / X.z() - points2D[i]).squaredNorm();
    }
    if (!in_front) continue;
    const double rms = std::sqrt(sum / 4.0);
    if (!(rms <= options.max_residual)) continue;
    candidates[num++] = {rms, pose};
  }
  for (int k = 1; k < num; ++k)  // insertion sort by residual (at most 8)
    for (int j = k; j > 0 && candidates[j].rms < candidates[j - 1].rms; --j)
      std::swap(candidates[j], candidates[j - 1]);
  for (int k = 0; k < num; ++k) solutions->push_back(candidates[k].pose);
  return num;
}

}  // namespace hybridmap
