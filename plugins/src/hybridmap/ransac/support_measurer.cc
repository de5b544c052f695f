// Support measurers; see hybridmap/ransac/support_measurer.h.
#include "hybridmap/ransac/support_measurer.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace hybridmap {

InlierSupport InlierSupportMeasurer::Evaluate(const std::vector<double>& r, double max_sq,
                                              std::vector<char>* mask) const {
  InlierSupport s;
  mask->assign(r.size(), 0);
  for (size_t i = 0; i < r.size(); ++i) {
    if (r[i] <= max_sq) {
      (*mask)[i] = 1;
      ++s.num_inliers;
      s.residual_sum += r[i];
    }
  }
  return s;
}

bool InlierSupportMeasurer::IsLeftBetter(const InlierSupport& a, const InlierSupport& b) const {
  if (a.num_inliers != b.num_inliers) return a.num_inliers > b.num_inliers;
  return a.residual_sum < b.residual_sum;
}

MultiMatchSupportMeasurer::MultiMatchSupportMeasurer(std::vector<int32_t> feature_of_datum,
                                                     std::vector<char> is_unique)
    : feature_of_datum_(std::move(feature_of_datum)), is_unique_(std::move(is_unique)) {
  if (feature_of_datum_.size() != is_unique_.size())
    throw std::invalid_argument(
        "MultiMatchSupportMeasurer: feature_of_datum and is_unique differ in size");
  for (int32_t f : feature_of_datum_) {
    if (f < 0) throw std::invalid_argument("MultiMatchSupportMeasurer: negative feature index");
    num_features_ = std::max(num_features_, f + 1);
  }
  std::vector<char> seen(num_features_, 0);
  for (int32_t f : feature_of_datum_) {
    if (!seen[f]) ++num_distinct_features_;
    seen[f] = 1;
  }
  best_datum_.assign(num_features_, -1);
}

InlierSupport MultiMatchSupportMeasurer::Evaluate(const std::vector<double>& r, double max_sq,
                                                  std::vector<char>* mask) const {
  if (r.size() != feature_of_datum_.size())
    throw std::invalid_argument("MultiMatchSupportMeasurer: residuals do not match the data");
  std::fill(best_datum_.begin(), best_datum_.end(), -1);
  // Per feature: its unique match if inlier, else its best inlying multi-match.
  for (size_t i = 0; i < r.size(); ++i) {
    if (!(r[i] <= max_sq)) continue;
    const int32_t f = feature_of_datum_[i];
    const int64_t cur = best_datum_[f];
    if (cur < 0) {
      best_datum_[f] = static_cast<int64_t>(i);
    } else if (is_unique_[cur]) {
      continue;
    } else if (is_unique_[i] || r[i] < r[cur]) {
      best_datum_[f] = static_cast<int64_t>(i);
    }
  }
  InlierSupport s;
  mask->assign(r.size(), 0);
  for (int32_t f = 0; f < num_features_; ++f) {
    const int64_t d = best_datum_[f];
    if (d < 0) continue;
    (*mask)[d] = 1;
    ++s.num_inliers;
    s.residual_sum += r[d];
  }
  return s;
}

bool MultiMatchSupportMeasurer::IsLeftBetter(const InlierSupport& a, const InlierSupport& b) const {
  if (a.num_inliers != b.num_inliers) return a.num_inliers > b.num_inliers;
  return a.residual_sum < b.residual_sum;
}

}  // namespace hybridmap
