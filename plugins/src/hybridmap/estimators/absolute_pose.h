// Absolute pose estimators (RANSAC plug-ins wrapping the minimal solvers),
// non-linear refinement and the hybrid-map pose estimation entry point.
//
// Pixels at the interface, normalised inside: the estimators hold normalised
// image points and report residuals in pixels^2 (normalised residual times
// the focal length), so RANSAC thresholds are in pixels.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "hybridmap/estimators/query_camera.h"
#include "hybridmap/ransac/ransac.h"
#include "hybridmap/ransac/support_measurer.h"
#include "hybridmap/solvers/camera_pose.h"
#include "hybridmap/solvers/p4pf.h"
#include "hybridmap/solvers/p6p_dlt.h"

namespace hybridmap {

// Calibrated: P3P on normalised (undistorted) image points.
class P3PEstimator {
 public:
  using M_t = CameraPose;
  static constexpr int kMinNumSamples = 3;
  // `focal_px` converts normalised residuals to pixels.
  P3PEstimator(const std::vector<Eigen::Vector2d>& points_normalized,
               const std::vector<Eigen::Vector3d>& points3D, double focal_px);
  size_t NumData() const { return points3D_.size(); }
  void Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const;
  void Residuals(const M_t& model, std::vector<double>* squared_residuals) const;

 private:
  const std::vector<Eigen::Vector2d>& x_;
  const std::vector<Eigen::Vector3d>& points3D_;
  double scale_sq_;
};

// Unknown focal: P4Pf on points (pixel - principal point) / prior_focal_px.
class P4PfEstimator {
 public:
  using M_t = CameraPoseFocal;  // focal relative to prior_focal_px
  static constexpr int kMinNumSamples = 4;
  P4PfEstimator(const std::vector<Eigen::Vector2d>& points_scaled,
                const std::vector<Eigen::Vector3d>& points3D, double prior_focal_px,
                const P4PfOptions& options);
  size_t NumData() const { return points3D_.size(); }
  void Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const;
  void Residuals(const M_t& model, std::vector<double>* squared_residuals) const;

 private:
  const std::vector<Eigen::Vector2d>& x_;
  const std::vector<Eigen::Vector3d>& points3D_;
  double scale_sq_;
  P4PfOptions options_;
};

// Uncalibrated: 6-point DLT on pixels (Active Search).
class P6PDLTEstimator {
 public:
  using M_t = ProjectionMatrix;
  static constexpr int kMinNumSamples = 6;
  P6PDLTEstimator(const std::vector<Eigen::Vector2d>& points_px, const std::vector<Eigen::Vector3d>& points3D);
  size_t NumData() const { return points3D_.size(); }
  void Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const;
  void Residuals(const M_t& model, std::vector<double>* squared_residuals) const;

 private:
  const std::vector<Eigen::Vector2d>& x_;
  const std::vector<Eigen::Vector3d>& points3D_;
};

struct PoseRefinementOptions {
  // Robust loss on the pixel reprojection error: "cauchy", "huber" or "trivial".
  std::string loss = "cauchy";
  // Scale of the robust loss, pixels.
  double loss_scale = 1.0;
  // Ceres iterations.
  int max_num_iterations = 100;
  // Refinement/recount rounds: refine on the inliers, recount on all matches,
  // repeat while the support grows.
  int max_num_rounds = 2;
  void Check() const;
};

// Refines cam_from_world (and *focal if refine_focal) on the correspondences,
// residual = residual_scale * (focal * pi(R X + t) - x), robust loss in pixels.
// Returns false if Ceres fails or produces a non-finite pose (pose untouched).
bool RefineAbsolutePose(const PoseRefinementOptions& options, const std::vector<Eigen::Vector2d>& points2D,
                        const std::vector<Eigen::Vector3d>& points3D, double residual_scale, bool refine_focal,
                        CameraPose* cam_from_world, double* focal);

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
  void Check() const;  // sizes consistent; throws std::invalid_argument
};

struct AbsolutePoseOptions {
  RANSACOptions ransac;
  // Co-visibility guided sampling (Camposeco et al. 2019); false: uniform.
  bool covisibility_sampling = true;
  // F: failed co-visibility draws before a sample is dropped.
  int max_failed_draws = 10;
  // Score hypotheses on U and W (hybrid); false: on U only.
  bool use_multi_matches = true;
  // Non-linear refinement of the best pose (Ceres) followed by a recount.
  bool refine = true;
  PoseRefinementOptions refinement;
  P4PfOptions p4pf;
  void Check() const;
};

struct AbsolutePoseResult {
  bool success = false;              // RANSAC found a model
  CameraPose cam_from_world;
  double focal_px = 0.0;             // estimated (unknown focal) or given focal
  size_t num_inliers = 0;            // inlier query features (after refinement)
  size_t num_unique_inliers = 0;     // of which via their unique match
  size_t num_trials = 0;             // RANSAC iterations
  size_t num_dropped_samples = 0;
  std::vector<char> inlier_mask;     // per datum of HybridMatches
  double ransac_ms = 0.0, refinement_ms = 0.0;
};

// Hybrid pose estimation: P3P if `focal_known`, else P4Pf with the camera's
// focal as prior; hypotheses from U, scored on U and W; refinement; recount.
// Programmer errors (bad options, inconsistent matches) throw; a camera
// QueryCamera::Check() rejects throws std::invalid_argument too (callers
// record it as a bad query).
AbsolutePoseResult EstimateAbsolutePoseHybrid(const AbsolutePoseOptions& options, const HybridMatches& matches,
                                              const QueryCamera& camera, bool focal_known);

}  // namespace hybridmap
