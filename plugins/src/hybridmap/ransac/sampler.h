// Samplers for hybridmap::RANSAC (see ransac.h for the concept).
#pragma once

#include <cstdint>
#include <random>
#include <vector>

namespace hybridmap {

// Uniform sampling of distinct indices in [0, num_candidates).
class RandomSampler {
 public:
  explicit RandomSampler(size_t num_candidates) : num_candidates_(num_candidates) {}
  size_t NumCandidates() const { return num_candidates_; }
  bool Sample(size_t sample_size, std::mt19937_64* rng, std::vector<size_t>* sample);

 private:
  size_t num_candidates_;
};

// Co-visibility guided sampling (Camposeco et al., CVPR 2019, Sec. 4 and
// Algorithm 1, lines 2-12): the first match m_1 is drawn uniformly; each
// further match is drawn uniformly among the not yet chosen candidates and
// accepted only if its 3D point shares at least one observing database image
// with the point of m_1 (C(p_i) ∩ C(p_1) ≠ ∅); after `max_failed_draws` (F)
// rejected draws the whole sample is dropped (Sample returns false).
//
// Observing images per candidate are given in CSR form: candidate i owns
// images[offsets[i] .. offsets[i+1]-1], each range sorted ascending (the
// map's observing-images CSR is sorted; Check() verifies it).
class CovisibilitySampler {
 public:
  // Default F: the paper does not state its value; 10 draws keeps sampling at
  // ~1 us while rarely dropping a sample whose first point is co-visible.
  static constexpr int kDefaultMaxFailedDraws = 10;

  CovisibilitySampler(std::vector<int64_t> offsets, std::vector<int32_t> images,
                      int max_failed_draws = kDefaultMaxFailedDraws);
  size_t NumCandidates() const { return offsets_.empty() ? 0 : offsets_.size() - 1; }
  bool Sample(size_t sample_size, std::mt19937_64* rng, std::vector<size_t>* sample);
  // True if candidates a and b share an observing image.
  bool CoVisible(size_t a, size_t b) const;

 private:
  std::vector<int64_t> offsets_;
  std::vector<int32_t> images_;
  int max_failed_draws_;
};

}  // namespace hybridmap
