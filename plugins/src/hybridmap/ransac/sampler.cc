// Samplers; see hybridmap/ransac/sampler.h.
#include "hybridmap/ransac/sampler.h"

#include <algorithm>
#include <stdexcept>
#include <string>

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

}  // namespace hybridmap
