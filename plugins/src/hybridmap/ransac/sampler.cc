// Samplers; see hybridmap/ransac/sampler.h.
#include "hybridmap/ransac/sampler.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

namespace hybridmap {

double AllGoodDrawProbability(size_t good, size_t total, size_t sample_size) {
  if (good < sample_size || total < sample_size) return 0.0;
  double p = 1.0;
  for (size_t j = 0; j < sample_size; ++j)
    p *= static_cast<double>(good - j) / static_cast<double>(total - j);
  return p;
}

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

double RandomSampler::AllInlierProbability(const std::vector<char>& inlier_mask,
                                           size_t sample_size) const {
  const size_t n = std::min(num_candidates_, inlier_mask.size());
  const size_t good = static_cast<size_t>(
      std::count_if(inlier_mask.begin(), inlier_mask.begin() + static_cast<std::ptrdiff_t>(n),
                    [](char c) { return c != 0; }));
  return AllGoodDrawProbability(good, num_candidates_, sample_size);
}

namespace {

// Probability that `draws` further weighted draws without replacement from a
// set of total weight `total` pick only items of `good` (the good items'
// weights; `chosen` marks those already picked, `good_total` their unpicked
// weight): a sum over ordered draws, the last in closed form.
double WeightedAllGoodProbability(const std::vector<double>& good, std::vector<char>* chosen,
                                  double good_total, double total, size_t draws) {
  if (draws == 0) return 1.0;
  if (good_total <= 0.0 || total <= 0.0) return 0.0;
  if (draws == 1) return std::min(1.0, good_total / total);
  double p = 0.0;
  for (size_t j = 0; j < good.size(); ++j) {
    if ((*chosen)[j]) continue;
    (*chosen)[j] = 1;
    p += good[j] / total *
         WeightedAllGoodProbability(good, chosen, good_total - good[j], total - good[j], draws - 1);
    (*chosen)[j] = 0;
  }
  return p;
}

}  // namespace

CovisibilitySampler::CovisibilitySampler(const std::vector<int64_t>& offsets,
                                         const std::vector<int32_t>& images,
                                         std::vector<double> weights)
    : weights_(std::move(weights)) {
  if (offsets.empty() || offsets.front() != 0 ||
      offsets.back() != static_cast<int64_t>(images.size()))
    throw std::invalid_argument(
        "CovisibilitySampler: offsets must start at 0 and end at images.size()");
  const size_t n = offsets.size() - 1;
  int32_t max_image = -1;
  for (size_t i = 0; i < n; ++i) {
    if (offsets[i + 1] < offsets[i])
      throw std::invalid_argument("CovisibilitySampler: offsets must be non-decreasing");
    if (!std::is_sorted(images.begin() + offsets[i], images.begin() + offsets[i + 1]))
      throw std::invalid_argument("CovisibilitySampler: observing images of candidate " +
                                  std::to_string(i) + " are not sorted");
  }
  if (!weights_.empty()) {
    if (weights_.size() != n)
      throw std::invalid_argument("CovisibilitySampler: " + std::to_string(weights_.size()) +
                                  " weights for " + std::to_string(n) + " candidates");
    for (size_t i = 0; i < n; ++i)
      if (!(weights_[i] > 0.0 && std::isfinite(weights_[i])))
        throw std::invalid_argument("CovisibilitySampler: weight " + std::to_string(i) +
                                    " must be finite and > 0, got " + std::to_string(weights_[i]));
  }
  for (const int32_t image : images) {
    if (image < 0)
      throw std::invalid_argument("CovisibilitySampler: negative image index " +
                                  std::to_string(image));
    max_image = std::max(max_image, image);
  }
  // Candidates of each observing image as a bitset, then each candidate's
  // partners as the union over its images: O(observations x n / 64), where
  // pairs per shared image would be quadratic in the candidates an image
  // shares (long tracks on large maps).
  const size_t words = (n + 63) / 64;
  std::vector<int32_t> slot(static_cast<size_t>(max_image + 1), -1);
  std::vector<uint64_t> image_bits;
  for (size_t i = 0; i < n; ++i) {
    for (int64_t k = offsets[i]; k < offsets[i + 1]; ++k) {
      int32_t& s = slot[images[k]];
      if (s < 0) {
        s = static_cast<int32_t>(image_bits.size() / words);
        image_bits.resize(image_bits.size() + words, 0);
      }
      image_bits[static_cast<size_t>(s) * words + i / 64] |= uint64_t{1} << (i % 64);
    }
  }
  std::vector<uint64_t> row(words);
  partner_offsets_.reserve(n + 1);
  partner_offsets_.push_back(0);
  for (size_t i = 0; i < n; ++i) {
    std::fill(row.begin(), row.end(), 0);
    for (int64_t k = offsets[i]; k < offsets[i + 1]; ++k) {
      const uint64_t* bits = image_bits.data() + static_cast<size_t>(slot[images[k]]) * words;
      for (size_t w = 0; w < words; ++w) row[w] |= bits[w];
    }
    row[i / 64] &= ~(uint64_t{1} << (i % 64));
    for (size_t w = 0; w < words; ++w) {
      for (uint64_t b = row[w]; b != 0; b &= b - 1)
        partners_.push_back(
            static_cast<uint32_t>(w * 64 + static_cast<size_t>(__builtin_ctzll(b))));
    }
    partner_offsets_.push_back(static_cast<int64_t>(partners_.size()));
  }
  if (weights_.empty()) return;
  cumulative_.resize(n);
  std::partial_sum(weights_.begin(), weights_.end(), cumulative_.begin());
  partner_cumulative_.resize(partners_.size());
  for (size_t i = 0; i < n; ++i) {
    double sum = 0.0;
    for (int64_t k = partner_offsets_[i]; k < partner_offsets_[i + 1]; ++k)
      partner_cumulative_[k] = sum += weights_[partners_[k]];
  }
}

bool CovisibilitySampler::CoVisible(size_t a, size_t b) const {
  const auto begin = partners_.begin() + partner_offsets_[a];
  const auto end = partners_.begin() + partner_offsets_[a + 1];
  return std::binary_search(begin, end, static_cast<uint32_t>(b));
}

bool CovisibilitySampler::Sample(size_t sample_size, std::mt19937_64* rng,
                                 std::vector<size_t>* sample) {
  sample->clear();
  const size_t n = NumCandidates();
  if (sample_size == 0) return true;
  if (sample_size > n) return false;
  const bool weighted = !weights_.empty();
  // Weighted: the first index whose cumulative weight exceeds u (a draw in
  // proportion to the weights).
  auto weighted_draw = [&](const double* cumulative, size_t count) {
    std::uniform_real_distribution<double> u(0.0, cumulative[count - 1]);
    const size_t k =
        static_cast<size_t>(std::upper_bound(cumulative, cumulative + count, u(*rng)) - cumulative);
    return std::min(k, count - 1);
  };
  const size_t first = weighted ? weighted_draw(cumulative_.data(), n)
                                : std::uniform_int_distribution<size_t>(0, n - 1)(*rng);
  sample->push_back(first);
  if (sample_size == 1) return true;
  const int64_t begin = partner_offsets_[first];
  const size_t num_partners = static_cast<size_t>(partner_offsets_[first + 1] - begin);
  if (num_partners + 1 < sample_size) return false;
  // Distinct partners by rejection of repeats (for weighted draws, exactly
  // the draw without replacement in proportion to the remaining weights):
  // sample_size is 3-4 and a first with enough partners has at least
  // sample_size - 1, so this ends quickly.
  std::uniform_int_distribution<size_t> dist(0, num_partners - 1);
  while (sample->size() < sample_size) {
    const size_t k =
        weighted ? weighted_draw(partner_cumulative_.data() + begin, num_partners) : dist(*rng);
    const size_t i = partners_[begin + static_cast<int64_t>(k)];
    if (std::find(sample->begin() + 1, sample->end(), i) == sample->end()) sample->push_back(i);
  }
  return true;
}

double CovisibilitySampler::AllInlierProbability(const std::vector<char>& inlier_mask,
                                                 size_t sample_size) const {
  const size_t n = NumCandidates();
  if (sample_size == 0) return 1.0;
  if (inlier_mask.size() < n || n == 0) return 0.0;
  if (weights_.empty()) {
    double sum = 0.0;
    for (size_t i = 0; i < n; ++i) {
      if (!inlier_mask[i]) continue;
      size_t good = 0;
      for (int64_t k = partner_offsets_[i]; k < partner_offsets_[i + 1]; ++k)
        good += inlier_mask[partners_[k]] ? 1 : 0;
      sum += AllGoodDrawProbability(
          good, static_cast<size_t>(partner_offsets_[i + 1] - partner_offsets_[i]),
          sample_size - 1);
    }
    return sum / static_cast<double>(n);
  }
  double sum = 0.0;
  std::vector<double> good;
  std::vector<char> chosen;
  for (size_t i = 0; i < n; ++i) {
    if (!inlier_mask[i]) continue;
    const size_t num_partners = static_cast<size_t>(partner_offsets_[i + 1] - partner_offsets_[i]);
    if (num_partners + 1 < sample_size) continue;  // dropped samples are no draws of inliers
    good.clear();
    double good_total = 0.0;
    for (int64_t k = partner_offsets_[i]; k < partner_offsets_[i + 1]; ++k) {
      if (!inlier_mask[partners_[k]]) continue;
      good.push_back(weights_[partners_[k]]);
      good_total += good.back();
    }
    if (good.size() + 1 < sample_size) continue;
    chosen.assign(good.size(), 0);
    sum += weights_[i] / cumulative_.back() *
           WeightedAllGoodProbability(good, &chosen, good_total, PartnerWeight(i), sample_size - 1);
  }
  return sum;
}

}  // namespace hybridmap
