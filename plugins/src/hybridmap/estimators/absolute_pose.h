// Absolute pose estimators (RANSAC plug-ins wrapping the minimal solvers),
// non-linear refinement and the hybrid-map pose estimation entry point.
//
// Pixels at the interface, normalised inside: the estimators hold normalised
// image points and report residuals in pixels^2 (normalised residual times
// the focal length), so RANSAC thresholds are in pixels.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "hybridmap/estimators/pose_refinement.h"
#include "hybridmap/estimators/query_camera.h"
#include "hybridmap/ransac/ransac.h"
#include "hybridmap/ransac/support_measurer.h"
#include "hybridmap/solvers/camera_pose.h"
#include "hybridmap/solvers/p4pf.h"
#include "hybridmap/solvers/p6p_dlt.h"

namespace hybridmap {

// Correspondences as five columns (image x, y; point X, Y, Z), a copy of
// packed ones: the layout in which residual scoring loads each coordinate of
// 4 data in one vector, without the shuffles packed Eigen vectors need, for
// data that many hypotheses score (the multi-matches of hybrid RANSAC).
// Estimators given it score with the same residuals bit for bit, 1.75 times
// faster a datum on AVX2 (Zen 2, 33K data: 0.93 against 1.63 ns); a query's
// RANSAC took 1.21 instead of 1.36 ms on the 1.9M-point synthetic map and
// 0.72-0.78 instead of 0.81 ms on DTU scan37 at 1.5%, with the same poses.
class CorrespondenceColumns {
 public:
  CorrespondenceColumns(const Eigen::Vector2d* x, const Eigen::Vector3d* X, size_t n);
  size_t size() const { return n_; }
  // Column c (0: x, 1: y, 2: X, 3: Y, 4: Z), size() values.
  const double* column(int c) const { return values_.data() + static_cast<size_t>(c) * n_; }

 private:
  size_t n_;
  std::vector<double> values_;
};

// Calibrated: P3P on normalised (undistorted) image points.
class P3PEstimator {
 public:
  using M_t = CameraPose;
  static constexpr int kMinNumSamples = 3;
  // `focal_px` converts normalised residuals to pixels. The estimator keeps
  // pointers to the data (which must outlive it): the vectors', or `n`
  // points from `points_normalized` and `points3D` (a range of larger
  // arrays, such as the multi-matches of all matches, without a copy).
  // `columns`, if given, holds the same n correspondences, and Residuals
  // reads them from it (faster); it must outlive the estimator too.
  P3PEstimator(const std::vector<Eigen::Vector2d>& points_normalized,
               const std::vector<Eigen::Vector3d>& points3D, double focal_px);
  P3PEstimator(const Eigen::Vector2d* points_normalized, const Eigen::Vector3d* points3D, size_t n,
               double focal_px, const CorrespondenceColumns* columns = nullptr);
  size_t NumData() const { return n_; }
  void Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const;
  void Residuals(const M_t& model, std::vector<double>* squared_residuals) const;

 private:
  const Eigen::Vector2d* x_;
  const Eigen::Vector3d* points3D_;
  size_t n_;
  double scale_sq_;
  const CorrespondenceColumns* columns_;
};

// Unknown focal: P4Pf on points (pixel - principal point) / prior_focal_px.
class P4PfEstimator {
 public:
  using M_t = CameraPoseFocal;  // focal relative to prior_focal_px
  static constexpr int kMinNumSamples = 4;
  // Keeps pointers to the data and reads `columns` if given, as P3PEstimator.
  P4PfEstimator(const std::vector<Eigen::Vector2d>& points_scaled,
                const std::vector<Eigen::Vector3d>& points3D, double prior_focal_px,
                const P4PfOptions& options);
  P4PfEstimator(const Eigen::Vector2d* points_scaled, const Eigen::Vector3d* points3D, size_t n,
                double prior_focal_px, const P4PfOptions& options,
                const CorrespondenceColumns* columns = nullptr);
  size_t NumData() const { return n_; }
  void Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const;
  void Residuals(const M_t& model, std::vector<double>* squared_residuals) const;

 private:
  const Eigen::Vector2d* x_;
  const Eigen::Vector3d* points3D_;
  size_t n_;
  double scale_sq_;
  P4PfOptions options_;
  const CorrespondenceColumns* columns_;
};

// Uncalibrated: 6-point DLT on pixels (Active Search).
class P6PDLTEstimator {
 public:
  using M_t = ProjectionMatrix;
  static constexpr int kMinNumSamples = 6;
  P6PDLTEstimator(const std::vector<Eigen::Vector2d>& points_px,
                  const std::vector<Eigen::Vector3d>& points3D);
  size_t NumData() const { return points3D_.size(); }
  void Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const;
  void Residuals(const M_t& model, std::vector<double>* squared_residuals) const;

 private:
  const std::vector<Eigen::Vector2d>& x_;
  const std::vector<Eigen::Vector3d>& points3D_;
};

// Pose and focal of a model, for the refinement loop: CameraPose (known focal,
// `unit` stands for the focal) or CameraPoseFocal.
inline CameraPose& PoseOfModel(CameraPose& m) { return m; }
inline CameraPose& PoseOfModel(CameraPoseFocal& m) { return m.cam_from_world; }
inline double* FocalOfModel(CameraPose&, double* unit) { return unit; }
inline double* FocalOfModel(CameraPoseFocal& m, double*) { return &m.focal; }

// The refine-on-inliers-then-recount loop of both localizers (hybrid and
// Active Search): up to options.max_num_rounds times, refine *model on the
// data of *mask (RefineAbsolutePose on x, X with `residual_scale`, focal too
// if refine_focal), recount with estimator.Residuals and measurer.Evaluate at
// max_squared_error; keep the refined model unless its support is smaller,
// stop when the support does not grow or the refinement fails.
// `support_is_current`: *support and *mask are the support of *model under
// (estimator, measurer), as RANSAC reports it. If false (Active Search's
// DLT pose, counted by another model), the first successful refinement is
// kept whatever its support (the loop goes on only if it grew beyond
// *support), and if none succeeds *model is recounted.
// Returns true if at least one refinement was kept.
template <typename Estimator, typename SupportMeasurer>
bool RefineAndRecount(const PoseRefinementOptions& options, double max_squared_error,
                      const std::vector<Eigen::Vector2d>& x, const std::vector<Eigen::Vector3d>& X,
                      const Estimator& estimator, const SupportMeasurer& measurer,
                      double residual_scale, bool refine_focal, bool support_is_current,
                      typename Estimator::M_t* model, typename SupportMeasurer::Support* support,
                      std::vector<char>* mask) {
  std::vector<double> residuals;
  std::vector<char> new_mask;
  bool refined_any = false;
  for (int round = 0; round < options.max_num_rounds; ++round) {
    std::vector<Eigen::Vector2d> xi;
    std::vector<Eigen::Vector3d> Xi;
    for (size_t i = 0; i < mask->size(); ++i) {
      if (!(*mask)[i]) continue;
      xi.push_back(x[i]);
      Xi.push_back(X[i]);
    }
    auto refined = *model;
    double unit = 1.0;
    if (!RefineAbsolutePose(options, xi, Xi, residual_scale, refine_focal, &PoseOfModel(refined),
                            FocalOfModel(refined, &unit))) {
      break;
    }
    estimator.Residuals(refined, &residuals);
    const auto new_support = measurer.Evaluate(residuals, max_squared_error, &new_mask);
    const bool current = support_is_current || refined_any;
    if (current && new_support.num_inliers < support->num_inliers) break;
    const bool grew = new_support.num_inliers > support->num_inliers;
    *model = refined;
    *support = new_support;
    *mask = new_mask;
    refined_any = true;
    if (!grew) break;
  }
  if (!refined_any && !support_is_current) {
    estimator.Residuals(*model, &residuals);
    *support = measurer.Evaluate(residuals, max_squared_error, mask);
  }
  return refined_any;
}

// 2D-3D matches of one query for the hybrid method. Data [0, num_unique) are
// the unique matches U, [num_unique, size) the multi-matches W.
struct HybridMatches {
  std::vector<Eigen::Vector2d> points2D;  // keypoint of the query feature, pixels
  std::vector<Eigen::Vector3d> points3D;  // world position of the matched point
  std::vector<int32_t> feature_index;     // query feature of each datum
  size_t num_unique = 0;
  // Observing database images of the 3D point of each unique match (CSR,
  // num_unique + 1 offsets, sorted ranges); empty disables co-visibility sampling.
  std::vector<int64_t> covis_offsets;
  std::vector<int32_t> covis_images;
  // Sampling weight of each unique match (num_unique entries, finite, > 0;
  // RatioSamplingWeights), or empty. Co-visibility sampling draws by them
  // when AbsolutePoseOptions::sampling_weights is "ratio", uniformly
  // otherwise or when empty.
  std::vector<double> sample_weights;
  void Check() const;  // sizes consistent; throws std::invalid_argument
};

struct AbsolutePoseOptions {
  RANSACOptions ransac;
  // Co-visibility guided sampling (Camposeco et al. 2019); false: uniform.
  bool covisibility_sampling = true;
  // Draws of co-visibility sampling (config localization.sampling_weights):
  // "ratio" (default): in proportion to the unique matches' ratio-test
  // margins (HybridMatches::sample_weights, which the localizer fills with
  // RatioSamplingWeights); "uniform": the paper's uniform draws.
  std::string sampling_weights = "ratio";
  // Floor of the ratio weights, relative to a match with d1 = 0
  // (localization.sampling_weight_floor): every match keeps at least this
  // weight, so a query whose correct matches all pass the ratio test narrowly
  // is still sampled.
  double sampling_weight_floor = 0.02;
  // Score hypotheses on U and W (hybrid); false: on U only.
  bool use_multi_matches = true;
  // Non-linear refinement of the best pose (RefineAbsolutePose) followed by a recount.
  bool refine = true;
  PoseRefinementOptions refinement;
  P4PfOptions p4pf;
  // Acceptance of the final pose (CheckPoseAcceptance): minimal spread of the
  // inlier keypoints, as a fraction of the image's shorter side (standard
  // deviation along their narrowest direction).
  double min_inlier_spread = 0.02;
  // Acceptance: largest rotation deviation of the final pose, degrees:
  // LeaveOneOutRotationStdDeg (at 1 px) times the reprojection noise its
  // inliers show, InlierReprojectionNoisePx, but at least
  // kMinReprojectionNoisePx; 0 disables the check. 1.5: a pose that fits
  // its inliers within 0.5 px keeps the 3 degrees at 1 px of the check
  // before it took the noise into account. On the shared scenes' maps of all
  // four methods (both grids of tests/benchmarks/bench_operating_point.py)
  // it refuses 7 of the 14 hybrid poses more than 0.5 m / 5 degrees off and
  // 22 of about 7,400 correct poses of all methods; 3 degrees at 1 px
  // refused none of the 14, 1.5 degrees at 1 px 7 of them and 90 correct
  // poses. The wrong poses fit their inliers loosely (0.9-1.4 px against a
  // median of 0.54 px for the correct hybrid poses), as an ill-determined
  // pose pulled onto a few wrong matches does.
  double max_rotation_uncertainty_deg = 1.5;
  void Check() const;
};

struct AbsolutePoseResult {
  bool success = false;   // RANSAC found a model and CheckPoseAcceptance accepted it
  std::string rejection;  // why a found pose was not accepted ("" otherwise)
  CameraPose cam_from_world;
  double focal_px = 0.0;          // estimated (unknown focal) or given focal
  size_t num_inliers = 0;         // inlier query features (after refinement)
  size_t num_unique_inliers = 0;  // of which via their unique match
  size_t num_trials = 0;          // RANSAC iterations
  size_t num_dropped_samples = 0;
  std::vector<char> inlier_mask;  // per datum of HybridMatches
  double ransac_ms = 0.0, refinement_ms = 0.0;
};

// Acceptance of a pose estimate, after refinement (both localizers). A pose
// is accepted, and "" returned, if
//   1. support: num_inliers >= max(ransac.min_num_inliers, min_sample_size)
//      inlier query features (the paper's 12 inliers to register);
//   2. cheirality: every inlier's 3D point is in front of the camera (the
//      residuals of points behind are infinite, so recounts already exclude
//      them; checked again on the final pose);
//   3. spread: the inlier keypoints are not concentrated in a small patch:
//      the standard deviation along their narrowest direction (square root
//      of the smaller eigenvalue of their 2x2 covariance, pixels) is at least
//      min_inlier_spread times the image's shorter side. A pose supported by
//      one patch is ill-conditioned, and wrong matches that agree with a
//      wrong pose by chance concentrate where a wrong hypothesis projects
//      many points (e.g. a far-away camera);
//   4. focal (unknown focal only; focal_ratio = estimated / prior, 1 when
//      known): within [p4pf.min_focal, p4pf.max_focal];
//   5. determinacy: LeaveOneOutRotationStdDeg of the inliers, scaled by
//      max(InlierReprojectionNoisePx, kMinReprojectionNoisePx), is at most
//      max_rotation_uncertainty_deg (0: not checked). Near the 12-inlier
//      threshold the inliers can lie on one small, nearly planar patch that
//      leaves the rotation free but for one further inlier, a wrong match
//      that pins a wrong pose: templeRing query R0018 at 1.5% registered
//      11.7 degrees off with 12 inliers, 11 of them on a patch that the
//      true pose fits as well; the rotation's deviation (at 1 px) is 0.7
//      degrees with all 12 and 3.4 without the thirteenth point. Scaled by
//      the noise, because a pose that fits its inliers loosely is less
//      determined than 1 px assumes.
// Otherwise the reason is returned. points2D_px are pixels, one per datum.
std::string CheckPoseAcceptance(const AbsolutePoseOptions& options, const QueryCamera& camera,
                                const std::vector<Eigen::Vector2d>& points2D_px,
                                const std::vector<Eigen::Vector3d>& points3D,
                                const std::vector<char>& inlier_mask, size_t num_inliers,
                                int min_sample_size, const CameraPose& cam_from_world,
                                double focal_ratio);

// How well the inliers determine a pose's rotation: the standard deviation,
// in degrees, of the rotation about its least determined axis at 1 px
// reprojection noise (the Gauss-Newton covariance of the rotation and
// translation from the pinhole reprojection of the inliers with focal
// `focal_px`, held fixed), with the one inlier left out whose removal raises
// it most (a pose that only one match pins is not determined by its
// inliers). Infinite with fewer than 4 inliers in front of the camera or a
// singular normal matrix.
double LeaveOneOutRotationStdDeg(const CameraPose& cam_from_world, double focal_px,
                                 const std::vector<Eigen::Vector3d>& points3D,
                                 const std::vector<char>& inlier_mask);

// The reprojection noise a pose's inliers show, pixels: the a-posteriori
// standard deviation sqrt(sum |r_i|^2 / (2 n - 6)) of the n inliers in front
// of the camera (6 pose parameters), r_i = MeanFocal * (focal_ratio *
// pi(R X_i + t) - x_i) for the undistorted normalised keypoint x_i (the
// refinement's residual). 0 with n <= 3.
double InlierReprojectionNoisePx(const QueryCamera& camera,
                                 const std::vector<Eigen::Vector2d>& points2D_px,
                                 const std::vector<Eigen::Vector3d>& points3D,
                                 const std::vector<char>& inlier_mask,
                                 const CameraPose& cam_from_world, double focal_ratio);

// Floor of the noise that scales the determinacy check: a pose that fits its
// inliers more tightly than SIFT keypoints are located is not determined
// better than they are.
inline constexpr double kMinReprojectionNoisePx = 0.5;

// Sampling weights of matches with Lowe ratios `ratios` (d1 / d2 of
// descriptor distances, below `ratio_test`): max(floor, (1 - ratio /
// ratio_test)^2). Lowe's ratio is the best single predictor of a correct
// match (Lowe, IJCV 2004, Fig. 11). Measured on the unique matches of the
// localizer (inliers of the final pose against the rest, ratio medians):
// 1.9M-point synthetic map 0.28 against 0.51 (12 of 100 correct), the shared
// scenes at 1.5-3% 0.24-0.52 against 0.61-0.68. With these weights RANSAC's
// stopping rule needs far fewer trials for the same confidence (ransac.h,
// sampler.h): median 374 -> 28 at 1.9M points, 11 -> 4 at 100K
// (tests/benchmarks/bench_localization_scale.py), 2-9 -> 2-3 on the shared
// scenes' hybrid maps at 1.5% and 3%, with the same or one more registered
// query per map. Of the weight functions tried on the logged matches of
// these runs, the square of the margin with this floor needed the fewest
// trials at every size (the margin alone: 72 at 1.9M).
std::vector<double> RatioSamplingWeights(const std::vector<float>& ratios, double ratio_test,
                                         double floor);

// Hybrid pose estimation: P3P if `focal_known`, else P4Pf with the camera's
// focal as prior; hypotheses from U, scored on U and W; refinement; recount.
// Programmer errors (bad options, inconsistent matches) throw; a camera
// QueryCamera::Check() rejects throws std::invalid_argument too (callers
// record it as a bad query).
AbsolutePoseResult EstimateAbsolutePoseHybrid(const AbsolutePoseOptions& options,
                                              const HybridMatches& matches,
                                              const QueryCamera& camera, bool focal_known);

}  // namespace hybridmap
