// Support measurers for hybridmap::RANSAC (see ransac.h for the concept).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace hybridmap {

// Number of inliers, ties broken by the smaller sum of squared residuals of
// the inliers (COLMAP's InlierSupportMeasurer).
struct InlierSupport {
  size_t num_inliers = 0;
  double residual_sum = 0.0;
};

class InlierSupportMeasurer {
 public:
  using Support = InlierSupport;
  explicit InlierSupportMeasurer(size_t num_data) : num_data_(num_data) {}
  Support Evaluate(const std::vector<double>& squared_residuals, double max_squared_residual,
                   std::vector<char>* inlier_mask) const;
  bool IsLeftBetter(const Support& left, const Support& right) const;
  size_t MaxSupport() const { return num_data_; }

 private:
  size_t num_data_;
};

// Hybrid verification (Camposeco et al., CVPR 2019, Sec. 4): hypotheses come
// from the unique matches U only, but are scored on U and the multi-matches W
// together. Every datum belongs to a query feature; a query feature counts
// once, as an inlier if its unique match or any one of its multi-matches has a
// squared residual within the threshold. In the inlier mask exactly one match
// is set per inlier feature: its unique match if that is an inlier, otherwise
// its multi-match with the smallest residual (so refinement uses one 3D point
// per feature).
class MultiMatchSupportMeasurer {
 public:
  using Support = InlierSupport;
  // feature_of_datum[i]: query feature index of datum i (in [0, num_features));
  // is_unique[i]: datum i is a unique match (U), else a multi-match (W).
  MultiMatchSupportMeasurer(std::vector<int32_t> feature_of_datum, std::vector<char> is_unique);
  Support Evaluate(const std::vector<double>& squared_residuals, double max_squared_residual,
                   std::vector<char>* inlier_mask) const;
  bool IsLeftBetter(const Support& left, const Support& right) const;
  // Number of distinct query features with at least one match.
  size_t MaxSupport() const { return num_distinct_features_; }

 private:
  std::vector<int32_t> feature_of_datum_;
  std::vector<char> is_unique_;
  int32_t num_features_ = 0;  // max index + 1
  size_t num_distinct_features_ = 0;
  // Scratch buffers (mutable: Evaluate is logically const).
  mutable std::vector<int64_t> best_datum_;
};

}  // namespace hybridmap
