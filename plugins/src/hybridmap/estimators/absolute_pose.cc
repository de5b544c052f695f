// Estimators and the hybrid pose estimation entry point;
// see hybridmap/estimators/absolute_pose.h.
#include "hybridmap/estimators/absolute_pose.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "hybridmap/ransac/sampler.h"
#include "hybridmap/solvers/p3p.h"

namespace hybridmap {
namespace {

constexpr double kBehindCamera = std::numeric_limits<double>::max();

// residuals[i] = scale_sq * ||(P X_i)_xy / (P X_i)_z - x_i||^2, or kBehindCamera
// if (P X_i)_z <= 0 (or NaN): the scoring of every RANSAC hypothesis against
// every match, the hot loop of localization (34K multi-matches a query on DTU
// scan37 at 1.5%, 33K on the 1.9M-point synthetic map). P is 3x4
// column-major. The data come packed (x and X as Eigen vectors, 2 and 3
// doubles each) or as CorrespondenceColumns; every path gives the same
// residuals bit for bit (ProjectedSquaredError's operations in its order).
inline double ProjectedSquaredError(const double* P, double scale_sq, double xu, double xv,
                                    double wx, double wy, double wz) {
  const double u = P[0] * wx + P[3] * wy + P[6] * wz + P[9];
  const double v = P[1] * wx + P[4] * wy + P[7] * wz + P[10];
  const double z = P[2] * wx + P[5] * wy + P[8] * wz + P[11];
  const double du = u / z - xu, dv = v / z - xv;
  const double e = scale_sq * (du * du + dv * dv);
  return z > 0.0 ? e : kBehindCamera;
}

void ProjectedSquaredErrorsPortable(const double* P, double scale_sq, const double* x,
                                    const double* X, size_t n, double* residuals) {
  for (size_t i = 0; i < n; ++i) {
    residuals[i] = ProjectedSquaredError(P, scale_sq, x[2 * i], x[2 * i + 1], X[3 * i],
                                         X[3 * i + 1], X[3 * i + 2]);
  }
}

// Columns [begin, n) of `c` (x, y, X, Y, Z).
void ProjectedSquaredErrorsPortable(const double* P, double scale_sq, const double* const* c,
                                    size_t begin, size_t n, double* residuals) {
  for (size_t i = begin; i < n; ++i)
    residuals[i] = ProjectedSquaredError(P, scale_sq, c[0][i], c[1][i], c[2][i], c[3][i], c[4][i]);
}

#if defined(__x86_64__)
// ProjectedSquaredError on 4 data per step: the same operations in the same
// order (no FMA, so every residual is bit-identical to the portable loop's).
struct ProjectionAvx2 {
  __m256d p[12], scale, behind, zero;
  __attribute__((target("avx2"))) ProjectionAvx2(const double* P, double scale_sq) {
    for (int k = 0; k < 12; ++k) p[k] = _mm256_set1_pd(P[k]);
    scale = _mm256_set1_pd(scale_sq);
    behind = _mm256_set1_pd(kBehindCamera);
    zero = _mm256_setzero_pd();
  }
  __attribute__((target("avx2"))) __m256d SquaredErrors(__m256d xu, __m256d xv, __m256d wx,
                                                        __m256d wy, __m256d wz) const {
    // Row r of P X: ((P[r] wx + P[3 + r] wy) + P[6 + r] wz) + P[9 + r].
    __m256d projected[3];
    for (int r = 0; r < 3; ++r) {
      projected[r] = _mm256_add_pd(
          _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(p[r], wx), _mm256_mul_pd(p[3 + r], wy)),
                        _mm256_mul_pd(p[6 + r], wz)),
          p[9 + r]);
    }
    const __m256d u = projected[0], v = projected[1], z = projected[2];
    const __m256d du = _mm256_sub_pd(_mm256_div_pd(u, z), xu);
    const __m256d dv = _mm256_sub_pd(_mm256_div_pd(v, z), xv);
    const __m256d e =
        _mm256_mul_pd(scale, _mm256_add_pd(_mm256_mul_pd(du, du), _mm256_mul_pd(dv, dv)));
    return _mm256_blendv_pd(behind, e, _mm256_cmp_pd(z, zero, _CMP_GT_OQ));
  }
};

// Packed data: GCC 12 does not vectorize the portable loop's stride-3 loads
// itself; 25K points: 108 -> 44 us.
__attribute__((target("avx2"))) void ProjectedSquaredErrorsAvx2(const double* P, double scale_sq,
                                                                const double* x, const double* X,
                                                                size_t n, double* residuals) {
  const ProjectionAvx2 projection(P, scale_sq);
  size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    // a = [x0 y0 z0 x1], b = [y1 z1 x2 y2], c = [z2 x3 y3 z3]: each coordinate
    // by two blends (one element per position) and a lane permutation.
    const __m256d a = _mm256_loadu_pd(X + 3 * i), b = _mm256_loadu_pd(X + 3 * i + 4);
    const __m256d c = _mm256_loadu_pd(X + 3 * i + 8);
    const __m256d wx = _mm256_permute4x64_pd(
        _mm256_blend_pd(_mm256_blend_pd(a, c, 0b0010), b, 0b0100), _MM_SHUFFLE(1, 2, 3, 0));
    const __m256d wy = _mm256_permute4x64_pd(
        _mm256_blend_pd(_mm256_blend_pd(b, a, 0b0010), c, 0b0100), _MM_SHUFFLE(2, 3, 0, 1));
    const __m256d wz = _mm256_permute4x64_pd(
        _mm256_blend_pd(_mm256_blend_pd(c, b, 0b0010), a, 0b0100), _MM_SHUFFLE(3, 0, 1, 2));
    // [u0 v0 u1 v1], [u2 v2 u3 v3] -> [u0 u1 u2 u3], [v0 v1 v2 v3].
    const __m256d x01 = _mm256_loadu_pd(x + 2 * i), x23 = _mm256_loadu_pd(x + 2 * i + 4);
    const __m256d xu = _mm256_permute4x64_pd(_mm256_unpacklo_pd(x01, x23), _MM_SHUFFLE(3, 1, 2, 0));
    const __m256d xv = _mm256_permute4x64_pd(_mm256_unpackhi_pd(x01, x23), _MM_SHUFFLE(3, 1, 2, 0));
    _mm256_storeu_pd(residuals + i, projection.SquaredErrors(xu, xv, wx, wy, wz));
  }
  ProjectedSquaredErrorsPortable(P, scale_sq, x + 2 * i, X + 3 * i, n - i, residuals + i);
}

// Columns: one load per coordinate, no shuffles (33K data, Zen 2: 0.93
// against the packed loop's 1.63 ns a datum).
__attribute__((target("avx2"))) void ProjectedSquaredErrorsAvx2(const double* P, double scale_sq,
                                                                const double* const* c, size_t n,
                                                                double* residuals) {
  const ProjectionAvx2 projection(P, scale_sq);
  size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    _mm256_storeu_pd(residuals + i,
                     projection.SquaredErrors(_mm256_loadu_pd(c[0] + i), _mm256_loadu_pd(c[1] + i),
                                              _mm256_loadu_pd(c[2] + i), _mm256_loadu_pd(c[3] + i),
                                              _mm256_loadu_pd(c[4] + i)));
  }
  ProjectedSquaredErrorsPortable(P, scale_sq, c, i, n, residuals);
}

bool HasAvx2() {
  static const bool avx2 = __builtin_cpu_supports("avx2");
  return avx2;
}
#endif

void ProjectedSquaredErrors(const double* P, double scale_sq, const double* x, const double* X,
                            size_t n, double* residuals) {
#if defined(__x86_64__)
  if (HasAvx2()) return ProjectedSquaredErrorsAvx2(P, scale_sq, x, X, n, residuals);
#endif
  ProjectedSquaredErrorsPortable(P, scale_sq, x, X, n, residuals);
}

void ProjectedSquaredErrors(const Eigen::Matrix<double, 3, 4>& P, double scale_sq,
                            const CorrespondenceColumns& data, std::vector<double>* residuals) {
  const size_t n = data.size();
  residuals->resize(n);
  if (n == 0) return;
  const double* c[5];
  for (int k = 0; k < 5; ++k) c[k] = data.column(k);
#if defined(__x86_64__)
  if (HasAvx2()) return ProjectedSquaredErrorsAvx2(P.data(), scale_sq, c, n, residuals->data());
#endif
  ProjectedSquaredErrorsPortable(P.data(), scale_sq, c, 0, n, residuals->data());
}

void ProjectedSquaredErrors(const Eigen::Matrix<double, 3, 4>& P, double scale_sq,
                            const Eigen::Vector2d* x, const Eigen::Vector3d* X, size_t n,
                            std::vector<double>* residuals) {
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double), "packed Eigen::Vector3d");
  static_assert(sizeof(Eigen::Vector2d) == 2 * sizeof(double), "packed Eigen::Vector2d");
  residuals->resize(n);
  if (n == 0) return;
  ProjectedSquaredErrors(P.data(), scale_sq, x[0].data(), X[0].data(), n, residuals->data());
}

void ProjectedSquaredErrors(const Eigen::Matrix<double, 3, 4>& P, double scale_sq,
                            const std::vector<Eigen::Vector2d>& x,
                            const std::vector<Eigen::Vector3d>& X, std::vector<double>* residuals) {
  ProjectedSquaredErrors(P, scale_sq, x.data(), X.data(), X.size(), residuals);
}

// [R | t] with the rows of the image plane scaled by `focal`.
Eigen::Matrix<double, 3, 4> ProjectionOf(const CameraPose& pose, double focal) {
  Eigen::Matrix<double, 3, 4> P;
  P.leftCols<3>() = pose.rotation;
  P.col(3) = pose.translation;
  P.topRows<2>() *= focal;
  return P;
}

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

void CheckColumns(const CorrespondenceColumns* columns, size_t n, const char* estimator) {
  if (columns != nullptr && columns->size() != n)
    throw std::invalid_argument(std::string(estimator) + ": " + std::to_string(columns->size()) +
                                " columns for " + std::to_string(n) + " correspondences");
}

}  // namespace

CorrespondenceColumns::CorrespondenceColumns(const Eigen::Vector2d* x, const Eigen::Vector3d* X,
                                             size_t n)
    : n_(n), values_(5 * n) {
  for (size_t i = 0; i < n; ++i) {
    values_[i] = x[i].x();
    values_[n + i] = x[i].y();
    for (int k = 0; k < 3; ++k) values_[(2 + k) * n + i] = X[i](k);
  }
}

P3PEstimator::P3PEstimator(const std::vector<Eigen::Vector2d>& x,
                           const std::vector<Eigen::Vector3d>& X, double focal_px)
    : P3PEstimator(x.data(), X.data(), X.size(), focal_px) {
  if (x.size() != X.size()) throw std::invalid_argument("P3PEstimator: 2D and 3D sizes differ");
}

P3PEstimator::P3PEstimator(const Eigen::Vector2d* x, const Eigen::Vector3d* X, size_t n,
                           double focal_px, const CorrespondenceColumns* columns)
    : x_(x), points3D_(X), n_(n), scale_sq_(focal_px * focal_px), columns_(columns) {
  CheckColumns(columns, n, "P3PEstimator");
}

void P3PEstimator::Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const {
  std::vector<Eigen::Vector3d> bearings(3), points(3);
  for (int i = 0; i < 3; ++i) {
    bearings[i] = x_[sample[i]].homogeneous().normalized();
    points[i] = points3D_[sample[i]];
  }
  P3P(bearings, points, models);
}

void P3PEstimator::Residuals(const M_t& model, std::vector<double>* r) const {
  const Eigen::Matrix<double, 3, 4> P = ProjectionOf(model, 1.0);
  if (columns_ != nullptr) return ProjectedSquaredErrors(P, scale_sq_, *columns_, r);
  ProjectedSquaredErrors(P, scale_sq_, x_, points3D_, n_, r);
}

P4PfEstimator::P4PfEstimator(const std::vector<Eigen::Vector2d>& x,
                             const std::vector<Eigen::Vector3d>& X, double prior_focal_px,
                             const P4PfOptions& options)
    : P4PfEstimator(x.data(), X.data(), X.size(), prior_focal_px, options) {
  if (x.size() != X.size()) throw std::invalid_argument("P4PfEstimator: 2D and 3D sizes differ");
}

P4PfEstimator::P4PfEstimator(const Eigen::Vector2d* x, const Eigen::Vector3d* X, size_t n,
                             double prior_focal_px, const P4PfOptions& options,
                             const CorrespondenceColumns* columns)
    : x_(x),
      points3D_(X),
      n_(n),
      scale_sq_(prior_focal_px * prior_focal_px),
      options_(options),
      columns_(columns) {
  options_.Check();
  CheckColumns(columns, n, "P4PfEstimator");
}

void P4PfEstimator::Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const {
  std::vector<Eigen::Vector2d> x(4);
  std::vector<Eigen::Vector3d> X(4);
  for (int i = 0; i < 4; ++i) {
    x[i] = x_[sample[i]];
    X[i] = points3D_[sample[i]];
  }
  if (options_.solver == "minimal") {
    P4PfMinimal(x, X, models, options_);
  } else if (options_.solver == "macaulay") {
    P4PfClosedForm(x, X, models, options_);
  } else {
    P4Pf(x, X, models, options_);
  }
}

void P4PfEstimator::Residuals(const M_t& model, std::vector<double>* r) const {
  const Eigen::Matrix<double, 3, 4> P = ProjectionOf(model.cam_from_world, model.focal);
  if (columns_ != nullptr) return ProjectedSquaredErrors(P, scale_sq_, *columns_, r);
  ProjectedSquaredErrors(P, scale_sq_, x_, points3D_, n_, r);
}

P6PDLTEstimator::P6PDLTEstimator(const std::vector<Eigen::Vector2d>& x,
                                 const std::vector<Eigen::Vector3d>& X)
    : x_(x), points3D_(X) {
  if (x.size() != X.size()) throw std::invalid_argument("P6PDLTEstimator: 2D and 3D sizes differ");
}

void P6PDLTEstimator::Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const {
  std::vector<Eigen::Vector2d> x(6);
  std::vector<Eigen::Vector3d> X(6);
  for (int i = 0; i < 6; ++i) {
    x[i] = x_[sample[i]];
    X[i] = points3D_[sample[i]];
  }
  P6PDLT(x, X, models);
}

void P6PDLTEstimator::Residuals(const M_t& P, std::vector<double>* r) const {
  ProjectedSquaredErrors(P, 1.0, x_, points3D_, r);
}

void HybridMatches::Check() const {
  const size_t n = points2D.size();
  if (points3D.size() != n || feature_index.size() != n)
    throw std::invalid_argument(
        "HybridMatches: points2D, points3D and feature_index must have equal sizes");
  if (num_unique > n)
    throw std::invalid_argument("HybridMatches: num_unique exceeds the number of matches");
  if (!covis_offsets.empty() && covis_offsets.size() != num_unique + 1)
    throw std::invalid_argument(
        "HybridMatches: covis_offsets must have num_unique + 1 entries, has " +
        std::to_string(covis_offsets.size()));
  if (!sample_weights.empty() && sample_weights.size() != num_unique)
    throw std::invalid_argument("HybridMatches: sample_weights must have num_unique entries, has " +
                                std::to_string(sample_weights.size()));
}

std::vector<double> RatioSamplingWeights(const std::vector<float>& ratios, double ratio_test,
                                         double floor) {
  if (!(ratio_test > 0.0) || !(floor > 0.0 && floor <= 1.0))
    throw std::invalid_argument("RatioSamplingWeights: ratio_test must be > 0 and floor in (0, 1]");
  std::vector<double> weights(ratios.size());
  for (size_t i = 0; i < ratios.size(); ++i) {
    const double margin = std::max(0.0, 1.0 - static_cast<double>(ratios[i]) / ratio_test);
    weights[i] = std::max(floor, margin * margin);
  }
  return weights;
}

void AbsolutePoseOptions::Check() const {
  ransac.Check();
  refinement.Check();
  p4pf.Check();
  if (!(min_inlier_spread >= 0.0 && min_inlier_spread < 1.0))
    throw std::invalid_argument("AbsolutePoseOptions: min_inlier_spread must be in [0, 1), got " +
                                std::to_string(min_inlier_spread));
  if (!(max_rotation_uncertainty_deg >= 0.0))
    throw std::invalid_argument(
        "AbsolutePoseOptions: max_rotation_uncertainty_deg must be >= 0, got " +
        std::to_string(max_rotation_uncertainty_deg));
  if (sampling_weights != "ratio" && sampling_weights != "uniform")
    throw std::invalid_argument(
        "AbsolutePoseOptions: sampling_weights must be 'ratio' or 'uniform', got '" +
        sampling_weights + "'");
  if (!(sampling_weight_floor > 0.0 && sampling_weight_floor <= 1.0))
    throw std::invalid_argument(
        "AbsolutePoseOptions: sampling_weight_floor must be in (0, 1], got " +
        std::to_string(sampling_weight_floor));
}

double LeaveOneOutRotationStdDeg(const CameraPose& cam_from_world, double focal_px,
                                 const std::vector<Eigen::Vector3d>& points3D,
                                 const std::vector<char>& inlier_mask) {
  using Jacobian = Eigen::Matrix<double, 2, 6>;
  constexpr double kInfinite = std::numeric_limits<double>::infinity();
  const size_t n = std::min(points3D.size(), inlier_mask.size());
  // d(pixel) / d(w, t) for cam_from_world = (exp([w]) R, t + dt).
  std::vector<Jacobian> jacobians;
  Eigen::Matrix<double, 6, 6> normal = Eigen::Matrix<double, 6, 6>::Zero();
  for (size_t i = 0; i < n; ++i) {
    if (!inlier_mask[i]) continue;
    const Eigen::Vector3d rotated = cam_from_world.rotation * points3D[i];
    const Eigen::Vector3d p = rotated + cam_from_world.translation;
    if (!(p.z() > 0.0)) continue;
    jacobians.push_back(
        ReprojectionJacobian(rotated, p.x() / p.z(), p.y() / p.z(), focal_px / p.z()));
    normal.noalias() += jacobians.back().transpose() * jacobians.back();
  }
  if (jacobians.size() < 4) return kInfinite;
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(normal);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive() ||
      ldlt.vectorD().minCoeff() <= 1e-12 * ldlt.vectorD().maxCoeff()) {
    return kInfinite;
  }
  const Eigen::Matrix<double, 6, 6> covariance =
      ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
  // Leaving out inlier i: (H - A_i^T A_i)^-1 = C + C A_i^T (I - A_i C A_i^T)^-1 A_i C
  // (Woodbury); only its rotation block is needed.
  double worst = 0.0;
  for (const Jacobian& a : jacobians) {
    const Eigen::Matrix<double, 6, 2> ca = covariance * a.transpose();
    const Eigen::Matrix2d s = Eigen::Matrix2d::Identity() - a * ca;
    if (!(s.determinant() > 1e-12)) return kInfinite;  // the pose rests on this inlier
    const Eigen::Matrix3d rotation_block =
        covariance.topLeftCorner<3, 3>() +
        ca.topRows<3>() * s.inverse() * ca.topRows<3>().transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen;
    eigen.computeDirect(rotation_block, Eigen::EigenvaluesOnly);
    worst = std::max(worst, eigen.eigenvalues().maxCoeff());
  }
  return std::sqrt(worst) * 180.0 / EIGEN_PI;
}

double InlierReprojectionNoisePx(const QueryCamera& camera,
                                 const std::vector<Eigen::Vector2d>& points2D_px,
                                 const std::vector<Eigen::Vector3d>& points3D,
                                 const std::vector<char>& inlier_mask,
                                 const CameraPose& cam_from_world, double focal_ratio) {
  const size_t n = std::min({inlier_mask.size(), points2D_px.size(), points3D.size()});
  std::vector<Eigen::Vector2d> x;
  std::vector<Eigen::Vector3d> X;
  for (size_t i = 0; i < n; ++i) {
    if (!inlier_mask[i] || !(cam_from_world.Transform(points3D[i]).z() > 0.0)) continue;
    x.push_back(camera.ImageToNormalized(points2D_px[i]));
    X.push_back(points3D[i]);
  }
  if (x.size() <= 3) return 0.0;
  // The refinement's residuals, squared and summed (its cost without a robust loss).
  PoseRefinementOptions squared;
  squared.loss = "trivial";
  const double sum = PoseRefinementCost(squared, x.data(), X.data(), x.size(), camera.MeanFocal(),
                                        cam_from_world, focal_ratio);
  return std::sqrt(sum / static_cast<double>(2 * x.size() - 6));
}

std::string CheckPoseAcceptance(const AbsolutePoseOptions& options, const QueryCamera& camera,
                                const std::vector<Eigen::Vector2d>& points2D_px,
                                const std::vector<Eigen::Vector3d>& points3D,
                                const std::vector<char>& inlier_mask, size_t num_inliers,
                                int min_sample_size, const CameraPose& cam_from_world,
                                double focal_ratio) {
  const size_t min_inliers = std::max<size_t>(
      static_cast<size_t>(std::max(0, options.ransac.min_num_inliers)), min_sample_size);
  if (num_inliers < min_inliers)
    return "inliers: " + std::to_string(num_inliers) + " < " + std::to_string(min_inliers);
  const size_t n = std::min({inlier_mask.size(), points2D_px.size(), points3D.size()});
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  size_t count = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!inlier_mask[i]) continue;
    if (!(cam_from_world.Transform(points3D[i]).z() > 0.0))
      return "cheirality: an inlier is behind the camera";
    mean += points2D_px[i];
    ++count;
  }
  if (count == 0) return "inliers: none";
  mean /= static_cast<double>(count);
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (size_t i = 0; i < n; ++i) {
    if (!inlier_mask[i]) continue;
    const Eigen::Vector2d d = points2D_px[i] - mean;
    cov += d * d.transpose();
  }
  cov /= static_cast<double>(count);
  // Smaller eigenvalue of the symmetric 2x2 covariance.
  const double half_trace = 0.5 * cov.trace();
  const double det = cov.determinant();
  const double lambda_min = half_trace - std::sqrt(std::max(0.0, half_trace * half_trace - det));
  const double spread = std::sqrt(std::max(0.0, lambda_min));
  const double min_spread =
      options.min_inlier_spread * static_cast<double>(std::min(camera.width, camera.height));
  if (spread < min_spread)
    return "spread: inlier keypoints spread " + std::to_string(spread) + " px < " +
           std::to_string(min_spread) + " px";
  if (!(focal_ratio >= options.p4pf.min_focal && focal_ratio <= options.p4pf.max_focal))
    return "focal: " + std::to_string(focal_ratio) + " x the prior, outside [" +
           std::to_string(options.p4pf.min_focal) + ", " + std::to_string(options.p4pf.max_focal) +
           "]";
  if (options.max_rotation_uncertainty_deg > 0.0) {
    const double noise = InlierReprojectionNoisePx(camera, points2D_px, points3D, inlier_mask,
                                                   cam_from_world, focal_ratio);
    const double scale = std::max(noise, kMinReprojectionNoisePx);
    const double uncertainty =
        scale * LeaveOneOutRotationStdDeg(cam_from_world, camera.MeanFocal() * focal_ratio,
                                          points3D, inlier_mask);
    if (!(uncertainty <= options.max_rotation_uncertainty_deg))
      return "determinacy: the rotation's deviation without the most influential inlier is " +
             std::to_string(uncertainty) + " deg at " + std::to_string(scale) +
             " px reprojection noise > " + std::to_string(options.max_rotation_uncertainty_deg) +
             " deg";
  }
  return "";
}

namespace {

template <typename Estimator, typename Measurer>
RANSACReport<typename Estimator::M_t, InlierSupport> RunRansac(const AbsolutePoseOptions& options,
                                                               const HybridMatches& matches,
                                                               const Estimator& estimator,
                                                               const Measurer& measurer) {
  if (options.covisibility_sampling && !matches.covis_offsets.empty()) {
    CovisibilitySampler sampler(
        matches.covis_offsets, matches.covis_images,
        options.sampling_weights == "ratio" ? matches.sample_weights : std::vector<double>{});
    RANSAC<Estimator, Measurer, CovisibilitySampler> ransac(options.ransac, estimator, measurer,
                                                            sampler);
    return ransac.Estimate();
  }
  RandomSampler sampler(matches.num_unique);
  RANSAC<Estimator, Measurer, RandomSampler> ransac(options.ransac, estimator, measurer, sampler);
  return ransac.Estimate();
}

// The hypotheses' scoring of hybrid RANSAC with a pre-test (the T(d,d)
// pre-verification of randomized RANSAC, Matas & Chum, BMVC 2002): a
// hypothesis is scored on all multi-matches W only if
//   (a) a unique match other than its sample's agrees with it (more than
//       kMinNumSamples inliers in U, the data hypotheses are drawn from), or
//   (b) one datum of the probe, every kProbeStride-th datum of W (W is
//       sorted by feature, so the probe spreads over the features), is an
//       inlier;
// otherwise only U's residuals are returned, and UniquePretestMeasurer
// scores such a short residual vector on U alone (W all outliers) without
// going through the data of W. A sample with a wrong match gives a pose that
// fits no other unique match and, by chance, no probe datum; the correct pose
// fits every correct unique match, and (b) keeps the poses that register
// through W with no fourth correct unique match: on the 1.9M-point map below
// two queries do so (37 and 47 inliers after refinement) with a single probe
// inlier before it, so (b) asks for one (two lost both).
// Why: on large maps most query features carry several multi-matches
// (1.9M-point synthetic map at 1.5%, tests/benchmarks/
// bench_localization_scale.py: median 8,127 multi-matches against 100 unique
// ones, ~10% unique inliers, 2,250 trials), and scoring every hypothesis on
// every datum took 79 ms of the 117 ms per query (16 ms with the pre-test,
// the same 98 of 100 queries registered with the same inlier counts).
template <typename Estimator>
class UniquePretestEstimator {
 public:
  using M_t = typename Estimator::M_t;
  static constexpr int kMinNumSamples = Estimator::kMinNumSamples;
  static constexpr int kProbeStride = 8;
  static constexpr int kMinProbeInliers = 1;
  // `unique` holds the data [0, |U|), `multi` the data [|U|, n), `probe`
  // every kProbeStride-th datum of `multi`.
  UniquePretestEstimator(const Estimator& unique, const Estimator& multi, const Estimator& probe,
                         double max_squared_error)
      : unique_(unique), multi_(multi), probe_(probe), max_squared_error_(max_squared_error) {}
  size_t NumData() const { return unique_.NumData() + multi_.NumData(); }
  // Samples are drawn from U (the samplers' candidates).
  void Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const {
    unique_.Estimate(sample, models);
  }
  void Residuals(const M_t& model, std::vector<double>* squared_residuals) const {
    unique_.Residuals(model, squared_residuals);
    const size_t num_unique = squared_residuals->size();
    const auto is_inlier = [&](double r) { return r <= max_squared_error_; };
    if (std::count_if(squared_residuals->begin(), squared_residuals->end(), is_inlier) <=
        kMinNumSamples) {
      probe_.Residuals(model, &multi_residuals_);
      if (std::count_if(multi_residuals_.begin(), multi_residuals_.end(), is_inlier) <
          kMinProbeInliers)
        return;  // U only
    }
    multi_.Residuals(model, &multi_residuals_);
    squared_residuals->resize(num_unique + multi_residuals_.size());
    std::copy(multi_residuals_.begin(), multi_residuals_.end(),
              squared_residuals->begin() + static_cast<std::ptrdiff_t>(num_unique));
  }

 private:
  const Estimator& unique_;
  const Estimator& multi_;
  const Estimator& probe_;
  double max_squared_error_;
  mutable std::vector<double> multi_residuals_;  // scratch (one RANSAC per estimator)
};

// The support of UniquePretestEstimator's residuals: all data, or U's alone
// (a shorter vector: W outliers), whose features are distinct (VPS gives a
// feature one unique match), so the support is U's inlier count.
class UniquePretestMeasurer {
 public:
  using Support = InlierSupport;
  UniquePretestMeasurer(const MultiMatchSupportMeasurer& measurer, size_t num_data)
      : measurer_(measurer), num_data_(num_data) {}
  Support Evaluate(const std::vector<double>& r, double max_sq, std::vector<char>* mask) const {
    if (r.size() == num_data_) return measurer_.Evaluate(r, max_sq, mask);
    Support s;
    mask->assign(num_data_, 0);
    for (size_t i = 0; i < r.size(); ++i) {
      if (!(r[i] <= max_sq)) continue;
      (*mask)[i] = 1;
      ++s.num_inliers;
      s.residual_sum += r[i];
    }
    return s;
  }
  bool IsLeftBetter(const Support& a, const Support& b) const {
    return measurer_.IsLeftBetter(a, b);
  }
  size_t MaxSupport() const { return measurer_.MaxSupport(); }

 private:
  const MultiMatchSupportMeasurer& measurer_;
  size_t num_data_;
};

template <typename Estimator, typename RansacEstimator>
void EstimateWith(const AbsolutePoseOptions& options, const HybridMatches& matches,
                  const std::vector<Eigen::Vector2d>& x, const std::vector<Eigen::Vector3d>& X,
                  const Estimator& estimator, const RansacEstimator& ransac_estimator,
                  const MultiMatchSupportMeasurer& measurer, double scale, bool refine_focal,
                  double prior_focal_px, const QueryCamera& camera, AbsolutePoseResult* result) {
  const auto t0 = std::chrono::steady_clock::now();
  auto report = RunRansac(options, matches, ransac_estimator,
                          UniquePretestMeasurer(measurer, ransac_estimator.NumData()));
  const auto t1 = std::chrono::steady_clock::now();
  result->ransac_ms = Ms(t0, t1);
  result->num_trials = report.num_trials;
  result->num_dropped_samples = report.num_dropped_samples;
  result->success = report.success;
  if (!report.success) {
    result->inlier_mask.assign(x.size(), 0);
    return;
  }
  auto model = report.model;
  auto support = report.support;
  auto mask = report.inlier_mask;
  if (options.refine) {
    const double max_sq = options.ransac.max_error * options.ransac.max_error;
    RefineAndRecount(options.refinement, max_sq, x, X, estimator, measurer, scale, refine_focal,
                     /*support_is_current=*/true, &model, &support, &mask);
    result->refinement_ms = Ms(t1, std::chrono::steady_clock::now());
  }
  result->cam_from_world = PoseOfModel(model);
  double unit = 1.0;
  result->focal_px = refine_focal ? *FocalOfModel(model, &unit) * prior_focal_px : prior_focal_px;
  result->num_inliers = support.num_inliers;
  result->inlier_mask = mask;
  result->num_unique_inliers = 0;
  for (size_t i = 0; i < std::min(matches.num_unique, mask.size()); ++i)
    result->num_unique_inliers += mask[i];
  result->rejection = CheckPoseAcceptance(
      options, camera, matches.points2D, X, mask, support.num_inliers, Estimator::kMinNumSamples,
      result->cam_from_world, refine_focal ? result->focal_px / prior_focal_px : 1.0);
  result->success = result->rejection.empty();
}

}  // namespace

AbsolutePoseResult EstimateAbsolutePoseHybrid(const AbsolutePoseOptions& options,
                                              const HybridMatches& matches,
                                              const QueryCamera& camera, bool focal_known) {
  options.Check();
  matches.Check();
  camera.Check();
  AbsolutePoseResult result;
  // Data: all matches (hybrid) or the unique matches only.
  const size_t n = options.use_multi_matches ? matches.points2D.size() : matches.num_unique;
  // Hybrid scoring takes every datum: X is then matches.points3D itself (a
  // copy would be ~1 MB a query on DTU scan37 at 1.5%).
  std::vector<Eigen::Vector3d> unique_points3D;
  if (n < matches.points3D.size())
    unique_points3D.assign(matches.points3D.begin(), matches.points3D.begin() + n);
  const std::vector<Eigen::Vector3d>& X =
      n < matches.points3D.size() ? unique_points3D : matches.points3D;
  std::vector<int32_t> features(matches.feature_index.begin(), matches.feature_index.begin() + n);
  std::vector<char> is_unique(n, 0);
  for (size_t i = 0; i < std::min(n, matches.num_unique); ++i) is_unique[i] = 1;
  MultiMatchSupportMeasurer measurer(std::move(features), std::move(is_unique));
  std::vector<Eigen::Vector2d> x(n);
  const double focal = camera.MeanFocal();
  const double max_sq = options.ransac.max_error * options.ransac.max_error;
  // U and W apart for the pre-test (UniquePretestEstimator), as ranges of x
  // and X; RANSAC without multi-matches (n = |U|) scores U only anyway. The
  // probe is every kProbeStride-th datum of W; W is scored from its columns.
  const size_t nu = std::min(n, matches.num_unique), nw = n - nu;
  std::vector<Eigen::Vector2d> xp;
  std::vector<Eigen::Vector3d> Xp;
  // Once x is set: the probe, and W as columns.
  auto multi_data = [&] {
    for (size_t i = nu; i < n; i += UniquePretestEstimator<P3PEstimator>::kProbeStride) {
      xp.push_back(x[i]);
      Xp.push_back(X[i]);
    }
    return CorrespondenceColumns(x.data() + nu, X.data() + nu, nw);
  };
  if (focal_known) {
    // Once per query feature, not per datum: a feature has a datum per
    // multi-match (~9 a feature on the 1.9M-point synthetic map), the same
    // keypoint in each, and undistortion is iterative. (The measurer above
    // has rejected negative feature indices.)
    int32_t max_feature = -1;
    for (size_t i = 0; i < n; ++i) max_feature = std::max(max_feature, matches.feature_index[i]);
    std::vector<int32_t> slot(static_cast<size_t>(max_feature + 1), -1);
    std::vector<Eigen::Vector2d> pixels;
    for (size_t i = 0; i < n; ++i) {
      int32_t& s = slot[matches.feature_index[i]];
      if (s >= 0) continue;
      s = static_cast<int32_t>(pixels.size());
      pixels.push_back(matches.points2D[i]);
    }
    std::vector<Eigen::Vector2d> feature_point(pixels.size());
    camera.ImagesToNormalized(pixels.data(), pixels.size(), feature_point.data());
    for (size_t i = 0; i < n; ++i) x[i] = feature_point[slot[matches.feature_index[i]]];
    const CorrespondenceColumns multi_columns = multi_data();
    P3PEstimator estimator(x, X, focal), unique(x.data(), X.data(), nu, focal),
        multi(x.data() + nu, X.data() + nu, nw, focal, &multi_columns), probe(xp, Xp, focal);
    const UniquePretestEstimator<P3PEstimator> pretest(unique, multi, probe, max_sq);
    EstimateWith(options, matches, x, X, estimator, pretest, measurer, focal, false, focal, camera,
                 &result);
  } else {
    // Unknown focal: the camera's focal is only a prior; distortion ignored.
    const Eigen::Vector2d pp = camera.PrincipalPoint();
    for (size_t i = 0; i < n; ++i) x[i] = (matches.points2D[i] - pp) / focal;
    const CorrespondenceColumns multi_columns = multi_data();
    P4PfEstimator estimator(x, X, focal, options.p4pf),
        unique(x.data(), X.data(), nu, focal, options.p4pf),
        multi(x.data() + nu, X.data() + nu, nw, focal, options.p4pf, &multi_columns),
        probe(xp, Xp, focal, options.p4pf);
    const UniquePretestEstimator<P4PfEstimator> pretest(unique, multi, probe, max_sq);
    EstimateWith(options, matches, x, X, estimator, pretest, measurer, focal, true, focal, camera,
                 &result);
  }
  result.inlier_mask.resize(matches.points2D.size(), 0);
  return result;
}

}  // namespace hybridmap
