// VPS matching; see hybridmap/localization/vps_matcher.h.
#include "hybridmap/localization/vps_matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

namespace hybridmap {
namespace {

void BuildInvertedFile(const std::vector<int32_t>& words, int64_t num_words, const char* what,
                       std::vector<int64_t>* offsets, std::vector<int32_t>* points) {
  offsets->assign(num_words + 1, 0);
  for (size_t i = 0; i < words.size(); ++i) {
    const int32_t w = words[i];
    if (w < 0 || w >= num_words)
      throw std::invalid_argument(std::string("VPSMatcher: ") + what + " point " + std::to_string(i) +
                                  " has word " + std::to_string(w) + " outside [0, " + std::to_string(num_words) +
                                  ")");
    ++(*offsets)[w + 1];
  }
  for (int64_t w = 0; w < num_words; ++w) (*offsets)[w + 1] += (*offsets)[w];
  points->assign(words.size(), 0);
  std::vector<int64_t> fill(offsets->begin(), offsets->end() - 1);
  for (size_t i = 0; i < words.size(); ++i) (*points)[fill[words[i]]++] = static_cast<int32_t>(i);
}

}  // namespace

void VPSOptions::Check() const {
  if (!(ratio_test > 0.0 && ratio_test <= 1.0))
    throw std::invalid_argument("VPSOptions: ratio_test must be in (0, 1], got " + std::to_string(ratio_test));
  if (max_multi_matches_per_feature < 0)
    throw std::invalid_argument("VPSOptions: max_multi_matches_per_feature must be >= 0, got " +
                                std::to_string(max_multi_matches_per_feature));
}

VPSMatcher::VPSMatcher(const DescriptorMatrix& full_descriptors, const std::vector<int32_t>& full_word,
                       const std::vector<int32_t>& compressed_word, int64_t num_words)
    : full_descriptors_(full_descriptors), num_words_(num_words) {
  if (num_words < 1) throw std::invalid_argument("VPSMatcher: num_words must be >= 1");
  if (static_cast<int64_t>(full_word.size()) != full_descriptors.rows())
    throw std::invalid_argument("VPSMatcher: " + std::to_string(full_descriptors.rows()) +
                                " full descriptors but " + std::to_string(full_word.size()) + " words");
  BuildInvertedFile(full_word, num_words, "full", &full_offsets_, &full_points_);
  BuildInvertedFile(compressed_word, num_words, "compressed", &compressed_offsets_, &compressed_points_);
}

int64_t VPSMatcher::NearestTwoInWord(const uint8_t* d, int32_t w, int32_t* best, int64_t* d1, int64_t* d2) const {
  *best = -1;
  *d1 = std::numeric_limits<int64_t>::max();
  *d2 = std::numeric_limits<int64_t>::max();
  for (int64_t k = full_offsets_[w]; k < full_offsets_[w + 1]; ++k) {
    const int32_t p = full_points_[k];
    const int64_t dist = DescriptorDistanceSquared(d, full_descriptors_.row(p).data());
    if (dist < *d1) {
      *d2 = *d1;
      *d1 = dist;
      *best = p;
    } else if (dist < *d2) {
      *d2 = dist;
    }
  }
  return full_offsets_[w + 1] - full_offsets_[w];
}

bool VPSMatcher::PassesRatioTest(int64_t d1, int64_t d2, const VPSOptions& options) {
  if (d2 == std::numeric_limits<int64_t>::max()) return options.accept_single_candidate;
  const double tau2 = options.ratio_test * options.ratio_test;
  return static_cast<double>(d1) < tau2 * static_cast<double>(d2);
}

VPSResult VPSMatcher::Match(const uint8_t* descriptors, const std::vector<int32_t>& query_words,
                            const VPSOptions& options) const {
  options.Check();
  VPSResult result;
  const int64_t n = static_cast<int64_t>(query_words.size());
  for (int64_t i = 0; i < n; ++i) {
    if (query_words[i] < 0 || query_words[i] >= num_words_)
      throw std::invalid_argument("VPSMatcher::Match: query feature " + std::to_string(i) + " has word " +
                                  std::to_string(query_words[i]) + " outside the vocabulary");
  }
  // Prioritisation: ascending search cost, ties by feature index.
  std::vector<int32_t> order;
  order.reserve(n);
  for (int64_t i = 0; i < n; ++i) {
    if (NumFullPointsInWord(query_words[i]) > 0) order.push_back(static_cast<int32_t>(i));
  }
  std::stable_sort(order.begin(), order.end(), [&](int32_t a, int32_t b) {
    return NumFullPointsInWord(query_words[a]) < NumFullPointsInWord(query_words[b]);
  });

  const size_t limit = options.max_num_matches > 0 ? static_cast<size_t>(options.max_num_matches)
                                                   : std::numeric_limits<size_t>::max();
  // point -> index into result.unique (sparse: only touched points).
  std::vector<std::pair<int32_t, int32_t>> point_slot;  // (point, slot), kept sorted
  auto find_slot = [&](int32_t point) -> int32_t {
    auto it = std::lower_bound(point_slot.begin(), point_slot.end(), std::make_pair(point, -1));
    return (it != point_slot.end() && it->first == point) ? it->second : -1;
  };
  for (const int32_t f : order) {
    if (result.unique.size() >= limit) break;
    const int32_t w = query_words[f];
    const uint8_t* d = descriptors + static_cast<int64_t>(f) * kDescriptorDim;
    int32_t best = -1;
    int64_t d1 = 0, d2 = 0;
    result.num_distance_computations += NearestTwoInWord(d, w, &best, &d1, &d2);
    ++result.num_features_searched;
    if (best < 0) continue;
    if (!PassesRatioTest(d1, d2, options)) continue;
    const float distance = static_cast<float>(std::sqrt(static_cast<double>(d1)));
    const int32_t slot = find_slot(best);
    if (slot >= 0) {
      UniqueMatch& m = result.unique[slot];
      if (distance < m.distance) {
        m.feature = f;
        m.distance = distance;
      }
      continue;
    }
    const int32_t new_slot = static_cast<int32_t>(result.unique.size());
    result.unique.push_back({f, best, distance});
    point_slot.insert(std::lower_bound(point_slot.begin(), point_slot.end(), std::make_pair(best, -1)),
                      std::make_pair(best, new_slot));
  }

  if (options.multi_matches) {
    for (int64_t i = 0; i < n; ++i) {
      const int32_t w = query_words[i];
      const int64_t count = NumCompressedPointsInWord(w);
      if (count == 0) continue;
      if (options.max_multi_matches_per_feature > 0 && count > options.max_multi_matches_per_feature) continue;
      for (int64_t k = compressed_offsets_[w]; k < compressed_offsets_[w + 1]; ++k) {
        result.multi.push_back({static_cast<int32_t>(i), compressed_points_[k]});
      }
    }
  }
  return result;
}

}  // namespace hybridmap
