// Grunert P3P; see hybridmap/solvers/p3p.h for the equations.
#include "hybridmap/solvers/p3p.h"

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>

namespace hybridmap {
namespace {

using Poly = std::vector<double>;  // coefficients, lowest order first

Poly Mul(const Poly& a, const Poly& b) {
  Poly r(a.size() + b.size() - 1, 0.0);
  for (size_t i = 0; i < a.size(); ++i)
    for (size_t j = 0; j < b.size(); ++j) r[i + j] += a[i] * b[j];
  return r;
}

Poly Add(const Poly& a, const Poly& b, double sb = 1.0) {
  Poly r(std::max(a.size(), b.size()), 0.0);
  for (size_t i = 0; i < a.size(); ++i) r[i] += a[i];
  for (size_t i = 0; i < b.size(); ++i) r[i] += sb * b[i];
  return r;
}

Poly Scale(const Poly& a, double s) {
  Poly r = a;
  for (double& x : r) x *= s;
  return r;
}

double Eval(const std::vector<double>& c, double x) {
  double r = 0.0;
  for (size_t i = c.size(); i-- > 0;) r = r * x + c[i];
  return r;
}

double EvalDerivative(const std::vector<double>& c, double x) {
  double r = 0.0;
  for (size_t i = c.size(); i-- > 1;) r = r * x + static_cast<double>(i) * c[i];
  return r;
}

bool AllFinite(const Eigen::Vector3d& v) { return v.allFinite(); }

// Orthonormal frame of a triangle (columns e1, e2, n); false if degenerate.
bool TriangleFrame(const Eigen::Vector3d& p1, const Eigen::Vector3d& p2, const Eigen::Vector3d& p3,
                   Eigen::Matrix3d* frame) {
  const Eigen::Vector3d d12 = p2 - p1;
  const Eigen::Vector3d d13 = p3 - p1;
  const Eigen::Vector3d n = d12.cross(d13);
  const double scale = d12.norm() * d13.norm();
  if (!(scale > 0.0) || n.norm() < 1e-10 * scale) return false;
  const Eigen::Vector3d e1 = d12.normalized();
  const Eigen::Vector3d e3 = n.normalized();
  frame->col(0) = e1;
  frame->col(1) = e3.cross(e1);
  frame->col(2) = e3;
  return true;
}

// Largest real root of the monic cubic x^3 + a x^2 + b x + c (one always exists).
double LargestCubicRoot(double a, double b, double c) {
  const double q = (a * a - 3.0 * b) / 9.0;
  const double r = (2.0 * a * a * a - 9.0 * a * b + 27.0 * c) / 54.0;
  double x;
  if (r * r < q * q * q) {
    const double theta = std::acos(std::max(-1.0, std::min(1.0, r / std::sqrt(q * q * q))));
    x = -2.0 * std::sqrt(q) * std::cos(theta / 3.0) - a / 3.0;
    // The three roots are at theta / 3 + {0, 2pi/3, -2pi/3}; take the largest.
    const double x2 = -2.0 * std::sqrt(q) * std::cos((theta + 2.0 * M_PI) / 3.0) - a / 3.0;
    const double x3 = -2.0 * std::sqrt(q) * std::cos((theta - 2.0 * M_PI) / 3.0) - a / 3.0;
    x = std::max({x, x2, x3});
  } else {
    const double A = -std::copysign(std::cbrt(std::abs(r) + std::sqrt(r * r - q * q * q)), r);
    const double B = A != 0.0 ? q / A : 0.0;
    x = A + B - a / 3.0;
  }
  for (int it = 0; it < 3; ++it) {  // Newton polish
    const double f = ((x + a) * x + b) * x + c;
    const double df = (3.0 * x + 2.0 * a) * x + b;
    if (df == 0.0) break;
    x -= f / df;
  }
  return x;
}

// Real roots of the monic quartic x^4 + a x^3 + b x^2 + c x + d (Ferrari).
void SolveQuarticFerrari(double a, double b, double c, double d, std::vector<double>* roots) {
  const double a2 = a * a;
  const double p = b - 3.0 * a2 / 8.0;
  const double q = c - a * b / 2.0 + a2 * a / 8.0;
  const double r = d - a * c / 4.0 + a2 * b / 16.0 - 3.0 * a2 * a2 / 256.0;
  const double shift = -a / 4.0;
  auto quadratic = [&](double B, double C) {  // y^2 + B y + C = 0
    double disc = B * B - 4.0 * C;
    if (disc < 0.0) {
      if (disc < -1e-10 * (B * B + std::abs(C) + 1e-300)) return;
      disc = 0.0;
    }
    const double s = std::sqrt(disc);
    roots->push_back((-B + s) / 2.0 + shift);
    roots->push_back((-B - s) / 2.0 + shift);
  };
  const double scale = std::abs(p) + std::sqrt(std::abs(r)) + 1e-300;
  if (std::abs(q) < 1e-14 * scale * std::sqrt(scale)) {
    // Biquadratic: z^2 + p z + r = 0, y = +-sqrt(z).
    double disc = p * p - 4.0 * r;
    if (disc < 0.0) {
      if (disc < -1e-10 * (p * p + std::abs(r))) return;
      disc = 0.0;
    }
    for (const double z : {(-p + std::sqrt(disc)) / 2.0, (-p - std::sqrt(disc)) / 2.0}) {
      if (z < 0.0) continue;
      roots->push_back(std::sqrt(z) + shift);
      roots->push_back(-std::sqrt(z) + shift);
    }
    return;
  }
  // Resolvent cubic 8 m^3 + 8 p m^2 + (2 p^2 - 8 r) m - q^2 = 0, root m > 0.
  const double m = LargestCubicRoot(p, (p * p - 4.0 * r) / 4.0, -q * q / 8.0);
  if (!(m > 0.0)) return;
  const double s = std::sqrt(2.0 * m);
  quadratic(-s, p / 2.0 + m + q / (2.0 * s));
  quadratic(s, p / 2.0 + m - q / (2.0 * s));
}

}  // namespace

int SolveRealPolynomialRoots(const std::vector<double>& coeffs_in, std::vector<double>* roots) {
  roots->clear();
  std::vector<double> c = coeffs_in;
  double max_abs = 0.0;
  for (double x : c) {
    if (!std::isfinite(x)) return 0;
    max_abs = std::max(max_abs, std::abs(x));
  }
  if (max_abs == 0.0) return 0;
  for (double& x : c) x /= max_abs;
  while (c.size() > 1 && std::abs(c.back()) < 1e-12) c.pop_back();
  const int degree = static_cast<int>(c.size()) - 1;
  if (degree <= 0) return 0;
  if (degree == 1) {
    roots->push_back(-c[0] / c[1]);
  } else if (degree == 2) {
    const double disc = c[1] * c[1] - 4.0 * c[2] * c[0];
    if (disc < 0.0) {
      // Possibly a double root perturbed by rounding.
      if (disc > -1e-12) roots->push_back(-c[1] / (2.0 * c[2]));
    } else {
      const double q = -0.5 * (c[1] + std::copysign(std::sqrt(disc), c[1]));
      if (q != 0.0) roots->push_back(c[0] / q);
      roots->push_back(q / c[2]);
    }
  } else if (degree == 4 && std::abs(c[4]) > 1e-6) {
    SolveQuarticFerrari(c[3] / c[4], c[2] / c[4], c[1] / c[4], c[0] / c[4], roots);
  } else {
    Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(degree, degree);
    for (int i = 1; i < degree; ++i) companion(i, i - 1) = 1.0;
    for (int i = 0; i < degree; ++i) companion(i, degree - 1) = -c[i] / c[degree];
    Eigen::EigenSolver<Eigen::MatrixXd> solver(companion, /*computeEigenvectors=*/false);
    if (solver.info() != Eigen::Success) return 0;
    const auto& ev = solver.eigenvalues();
    for (int i = 0; i < degree; ++i) {
      if (std::abs(ev[i].imag()) <= 1e-6 * (1.0 + std::abs(ev[i].real()))) {
        roots->push_back(ev[i].real());
      }
    }
  }
  // Newton polishing.
  for (double& x : *roots) {
    for (int it = 0; it < 4; ++it) {
      const double d = EvalDerivative(c, x);
      if (d == 0.0) break;
      const double step = Eval(c, x) / d;
      if (!std::isfinite(step)) break;
      x -= step;
      if (std::abs(step) < 1e-15 * (1.0 + std::abs(x))) break;
    }
  }
  return static_cast<int>(roots->size());
}

int P3P(const std::vector<Eigen::Vector3d>& bearings_in,
        const std::vector<Eigen::Vector3d>& points3D, std::vector<CameraPose>* cam_from_world) {
  cam_from_world->clear();
  if (bearings_in.size() < 3 || points3D.size() < 3) return 0;
  std::array<Eigen::Vector3d, 3> j;
  for (int i = 0; i < 3; ++i) {
    if (!AllFinite(bearings_in[i]) || !AllFinite(points3D[i])) return 0;
    const double n = bearings_in[i].norm();
    if (!(n > 0.0)) return 0;
    j[i] = bearings_in[i] / n;
  }
  const Eigen::Vector3d& X1 = points3D[0];
  const Eigen::Vector3d& X2 = points3D[1];
  const Eigen::Vector3d& X3 = points3D[2];
  Eigen::Matrix3d world_frame;
  if (!TriangleFrame(X1, X2, X3, &world_frame)) return 0;  // collinear points
  // Parallel bearings give no triangle in the camera.
  if (j[0].cross(j[1]).norm() < 1e-12 || j[0].cross(j[2]).norm() < 1e-12 ||
      j[1].cross(j[2]).norm() < 1e-12) {
    return 0;
  }

  const double a2 = (X2 - X3).squaredNorm();
  const double b2 = (X1 - X3).squaredNorm();
  const double c2 = (X1 - X2).squaredNorm();
  const double ca = j[1].dot(j[2]);
  const double cb = j[0].dot(j[2]);
  const double cg = j[0].dot(j[1]);

  const Poly Q = {1.0, -2.0 * cb, 1.0};
  const Poly N = {(a2 - c2) + b2, -2.0 * cb * (a2 - c2), (a2 - c2) - b2};
  const Poly D = {2.0 * b2 * cg, -2.0 * b2 * ca};
  const Poly DD = Mul(D, D);
  Poly quartic = Scale(Add(Add(DD, Mul(N, N)), Mul(N, D), -2.0 * cg), b2);
  quartic = Add(quartic, Mul(Q, DD), -c2);

  std::vector<double> roots;
  SolveRealPolynomialRoots(quartic, &roots);

  const double scale = std::sqrt(std::max({a2, b2, c2}));
  std::vector<Eigen::Vector3d> depth_solutions;
  for (const double v : roots) {
    if (!(v > 0.0)) continue;
    const double d = Eval(D, v);
    if (std::abs(d) < 1e-12 * b2) continue;
    const double u = Eval(N, v) / d;
    if (!(u > 0.0)) continue;
    const double q = Eval(Q, v);
    if (!(q > 0.0)) continue;
    const double s1 = std::sqrt(b2 / q);
    Eigen::Vector3d s(s1, u * s1, v * s1);
    // Gauss-Newton on the three cosine-law equations.
    auto residual = [&](const Eigen::Vector3d& x) {
      return Eigen::Vector3d(x[1] * x[1] + x[2] * x[2] - 2.0 * x[1] * x[2] * ca - a2,
                             x[0] * x[0] + x[2] * x[2] - 2.0 * x[0] * x[2] * cb - b2,
                             x[0] * x[0] + x[1] * x[1] - 2.0 * x[0] * x[1] * cg - c2);
    };
    Eigen::Vector3d r = residual(s);
    for (int it = 0; it < 5 && r.norm() > 1e-15 * scale * scale; ++it) {
      Eigen::Matrix3d J;
      J << 0.0, 2.0 * s[1] - 2.0 * s[2] * ca, 2.0 * s[2] - 2.0 * s[1] * ca,
          2.0 * s[0] - 2.0 * s[2] * cb, 0.0, 2.0 * s[2] - 2.0 * s[0] * cb,
          2.0 * s[0] - 2.0 * s[1] * cg, 2.0 * s[1] - 2.0 * s[0] * cg, 0.0;
      const Eigen::Vector3d step = J.partialPivLu().solve(r);
      if (!step.allFinite()) break;
      const Eigen::Vector3d s_new = s - step;
      const Eigen::Vector3d r_new = residual(s_new);
      if (r_new.norm() >= r.norm()) break;
      s = s_new;
      r = r_new;
    }
    if (!(s.minCoeff() > 0.0) || r.norm() > 1e-6 * scale * scale) continue;
    // Drop duplicates (double roots).
    bool duplicate = false;
    for (const auto& other : depth_solutions) {
      if ((other - s).norm() < 1e-9 * scale) duplicate = true;
    }
    if (duplicate) continue;
    depth_solutions.push_back(s);
  }

  for (const auto& s : depth_solutions) {
    const Eigen::Vector3d Y1 = s[0] * j[0];
    const Eigen::Vector3d Y2 = s[1] * j[1];
    const Eigen::Vector3d Y3 = s[2] * j[2];
    Eigen::Matrix3d cam_frame;
    if (!TriangleFrame(Y1, Y2, Y3, &cam_frame)) continue;
    CameraPose pose;
    pose.rotation = cam_frame * world_frame.transpose();
    // Both frames are orthonormal to rounding, hence so is their product.
    pose.translation = (Y1 + Y2 + Y3) / 3.0 - pose.rotation * ((X1 + X2 + X3) / 3.0);
    if (!pose.rotation.allFinite() || !pose.translation.allFinite()) continue;
    cam_from_world->push_back(pose);
  }
  return static_cast<int>(cam_from_world->size());
}

}  // namespace hybridmap
