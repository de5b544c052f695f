// Samplers and support measurers; see hybridmap/ransac/sampler.h and
// hybridmap/ransac/support_measurer.h.
#include <algorithm>
#include <stdexcept>
#include <string>

#include "hybridmap/ransac/sampler.h"
#include "hybridmap/ransac/support_measurer.h"

namespace hybridmap {

bool RandomSampler::Sample(size_t sample_size, std::mt19937_64* rng, std::vector<size_t>* sample) {
  sample->clear();
  if (sample_size > num_candidates_) return false;
  std::uniform_int_distribution<size_t> dist(0, num_candidates_ - 1);
  while (sample->size() < sample_size) {
    const size_t i = dist(*rng);
    if (std::find(sample->begin(), sample->end(), i) == sample->end()) sample->push_back(i);
  }
  return true;
}

CovisibilitySampler::CovisibilitySampler(std::vector<int64_t> offsets, std::vector<int32_t> images,
                                         int max_failed_draws)
    : offsets_(std::move(offsets)),
      images_(std::move(images)),
      max_failed_draws_(max_failed_draws) {
  if (max_failed_draws_ < 1)
    throw std::invalid_argument("CovisibilitySampler: max_failed_draws must be >= 1, got " +
                                std::to_string(max_failed_draws_));
  if (offsets_.empty() || offsets_.front() != 0 ||
      offsets_.back() != static_cast<int64_t>(images_.size()))
    throw std::invalid_argument(
        "CovisibilitySampler: offsets must start at 0 and end at images.size()");
  for (size_t i = 0; i + 1 < offsets_.size(); ++i) {
    if (offsets_[i + 1] < offsets_[i])
      throw std::invalid_argument("CovisibilitySampler: offsets must be non-decreasing");
    if (!std::is_sorted(images_.begin() + offsets_[i], images_.begin() + offsets_[i + 1]))
      throw std::invalid_argument("CovisibilitySampler: observing images of candidate " +
                                  std::to_string(i) + " are not sorted");
  }
}

bool CovisibilitySampler::CoVisible(size_t a, size_t b) const {
  auto ia = images_.begin() + offsets_[a], ea = images_.begin() + offsets_[a + 1];
  auto ib = images_.begin() + offsets_[b], eb = images_.begin() + offsets_[b + 1];
  while (ia != ea && ib != eb) {
    if (*ia < *ib) {
      ++ia;
    } else if (*ib < *ia) {
      ++ib;
    } else {
      return true;
    }
  }
  return false;
}

bool CovisibilitySampler::Sample(size_t sample_size, std::mt19937_64* rng,
                                 std::vector<size_t>* sample) {
  sample->clear();
  const size_t n = NumCandidates();
  if (sample_size == 0) return true;
  if (sample_size > n) return false;
  std::uniform_int_distribution<size_t> dist(0, n - 1);
  const size_t first = dist(*rng);
  sample->push_back(first);
  int failed = 0;
  while (sample->size() < sample_size && failed < max_failed_draws_) {
    const size_t i = dist(*rng);
    if (std::find(sample->begin(), sample->end(), i) != sample->end()) {
      ++failed;  // a repeated index is a failed draw too (guarantees termination)
      continue;
    }
    if (CoVisible(first, i)) {
      sample->push_back(i);
    } else {
      ++failed;
    }
  }
  return sample->size() == sample_size;
}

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
