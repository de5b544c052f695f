#include "hybridmap/estimators/query_camera.h"

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>

namespace hybridmap {
namespace {

// Distortion (normalised coordinates) of the supported models.
Eigen::Vector2d Distort(const std::string& m, const std::vector<double>& p,
                        const Eigen::Vector2d& u) {
  const double x = u.x(), y = u.y(), r2 = x * x + y * y;
  if (m == "SIMPLE_RADIAL") return u * (1.0 + p[3] * r2);
  if (m == "RADIAL") return u * (1.0 + p[3] * r2 + p[4] * r2 * r2);
  if (m == "OPENCV") {
    const double k1 = p[4], k2 = p[5], p1 = p[6], p2 = p[7];
    const double radial = 1.0 + k1 * r2 + k2 * r2 * r2;
    return Eigen::Vector2d(x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                           y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y);
  }
  return u;
}

Eigen::Vector2d FocalXY(const std::string& m, const std::vector<double>& p) {
  if (m == "PINHOLE" || m == "OPENCV") return Eigen::Vector2d(p[0], p[1]);
  return Eigen::Vector2d(p[0], p[0]);
}

// The u with Distort(u) = d: Newton with a numerical Jacobian.
Eigen::Vector2d Undistort(const std::string& m, const std::vector<double>& p,
                          const Eigen::Vector2d& d) {
  Eigen::Vector2d u = d;
  for (int it = 0; it < 20; ++it) {
    const Eigen::Vector2d r = Distort(m, p, u) - d;
    if (r.norm() < 1e-14) break;
    Eigen::Matrix2d J;
    const double h = 1e-7;
    for (int k = 0; k < 2; ++k) {
      Eigen::Vector2d du = u;
      du[k] += h;
      J.col(k) = (Distort(m, p, du) - Distort(m, p, u)) / h;
    }
    const Eigen::Vector2d step = J.partialPivLu().solve(r);
    if (!step.allFinite()) break;
    u -= step;
  }
  return u;
}

}  // namespace

int QueryCamera::NumParams(const std::string& m) {
  if (m == "SIMPLE_PINHOLE") return 3;
  if (m == "PINHOLE") return 4;
  if (m == "SIMPLE_RADIAL") return 4;
  if (m == "RADIAL") return 5;
  if (m == "OPENCV") return 8;
  return -1;
}

void QueryCamera::Check() const {
  const int n = NumParams(model);
  if (n < 0) throw std::invalid_argument("camera model '" + model + "' is not supported");
  if (static_cast<int>(params.size()) != n)
    throw std::invalid_argument("camera model " + model + " needs " + std::to_string(n) +
                                " params, got " + std::to_string(params.size()));
  for (double v : params)
    if (!std::isfinite(v)) throw std::invalid_argument("camera params must be finite");
  const Eigen::Vector2d f = FocalXY(model, params);
  if (!(f.x() > 0.0) || !(f.y() > 0.0))
    throw std::invalid_argument("camera focal length must be > 0");
  if (width <= 0 || height <= 0)
    throw std::invalid_argument("camera size must be positive, got " + std::to_string(width) + "x" +
                                std::to_string(height));
}

double QueryCamera::MeanFocal() const { return FocalXY(model, params).mean(); }

Eigen::Vector2d QueryCamera::PrincipalPoint() const {
  if (model == "PINHOLE" || model == "OPENCV") return Eigen::Vector2d(params[2], params[3]);
  return Eigen::Vector2d(params[1], params[2]);
}

Eigen::Vector2d QueryCamera::NormalizedToImage(const Eigen::Vector2d& u) const {
  const Eigen::Vector2d d = Distort(model, params, u);
  return FocalXY(model, params).cwiseProduct(d) + PrincipalPoint();
}

Eigen::Vector2d QueryCamera::ImageToNormalized(const Eigen::Vector2d& pixel) const {
  Eigen::Vector2d normalized;
  ImagesToNormalized(&pixel, 1, &normalized);
  return normalized;
}

void QueryCamera::ImagesToNormalized(const Eigen::Vector2d* pixels, size_t n,
                                     Eigen::Vector2d* normalized) const {
  const Eigen::Vector2d pp = PrincipalPoint(), f = FocalXY(model, params);
  const bool distorted = model != "SIMPLE_PINHOLE" && model != "PINHOLE";
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d d = (pixels[i] - pp).cwiseQuotient(f);
    normalized[i] = distorted ? Undistort(model, params, d) : d;
  }
}

}  // namespace hybridmap
