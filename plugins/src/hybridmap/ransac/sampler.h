// Samplers for hybridmap::RANSAC (see ransac.h for the concept).
#pragma once

#include <cstdint>
#include <random>
#include <vector>

namespace hybridmap {

// Probability that `sample_size` draws without replacement from `total`
// items, `good` of them good, are all good (hypergeometric; 0 if good <
// sample_size).
double AllGoodDrawProbability(size_t good, size_t total, size_t sample_size);

// Uniform sampling of distinct indices in [0, num_candidates).
class RandomSampler {
 public:
  explicit RandomSampler(size_t num_candidates) : num_candidates_(num_candidates) {}
  size_t NumCandidates() const { return num_candidates_; }
  bool Sample(size_t sample_size, std::mt19937_64* rng, std::vector<size_t>* sample);
  // Probability that one Sample() is all inliers of `inlier_mask` (its first
  // NumCandidates() entries).
  double AllInlierProbability(const std::vector<char>& inlier_mask, size_t sample_size) const;

 private:
  size_t num_candidates_;
};

// Co-visibility guided sampling (Camposeco et al., CVPR 2019, Sec. 4 and
// Algorithm 1, lines 2-12): the first match m_1 is drawn from all candidates;
// each further match is drawn among the not yet chosen candidates whose 3D
// point shares at least one observing database image with the point of m_1
// (C(p_i) ∩ C(p_1) ≠ ∅, m_1's co-visible partners). A sample is dropped
// (Sample returns false) only if m_1 has fewer partners than it needs.
//
// Algorithm 1 draws each further match from all candidates and rejects it if
// it is not co-visible, dropping the sample after F rejections. Given m_1,
// its accepted samples are exactly these draws; drawing from the partners
// directly spends no trial on a dropped sample. That matters on large maps:
// with 100 unique matches of which ~10 are correct (1.9M-point synthetic map
// at 1.5%, bench_localization_scale.py), a correct m_1 has ~10% of the
// candidates as partners and F = 10 rejections dropped about two thirds of
// its samples.
//
// Draws are uniform (the paper), or, given per-candidate weights, in
// proportion to them: the first among all candidates, each further one among
// m_1's remaining partners (weighted sampling without replacement; guided
// sampling by match quality, Tordoff & Murray, PAMI 2005, here inside
// co-visibility sampling). AllInlierProbability follows the same draws, so
// RANSAC's stopping rule stays exact for the sampling in use.
//
// Observing images per candidate are given in CSR form: candidate i owns
// images[offsets[i] .. offsets[i+1]-1], each range sorted ascending (the
// map's observing-images CSR is sorted; the constructor verifies it).
class CovisibilitySampler {
 public:
  // `weights`: one per candidate, finite and > 0, or empty for uniform draws;
  // otherwise std::invalid_argument.
  CovisibilitySampler(const std::vector<int64_t>& offsets, const std::vector<int32_t>& images,
                      std::vector<double> weights = {});
  size_t NumCandidates() const { return partner_offsets_.size() - 1; }
  bool Sample(size_t sample_size, std::mt19937_64* rng, std::vector<size_t>* sample);
  // Probability that one Sample() is all inliers of `inlier_mask` (its first
  // NumCandidates() entries): the sum over inlier firsts m_1 of the
  // probability of drawing m_1 times the probability that the further draws
  // among m_1's partners are inliers (uniform: hypergeometric; weighted: the
  // sum over ordered draws of inlier partners, O(g^(n-2)) for an m_1 with g
  // inlier partners and sample size n). The RANSAC stopping rule uses it in
  // place of eps^n, which assumes uniform sampling and overstates the trials
  // co-visibility sampling needs.
  double AllInlierProbability(const std::vector<char>& inlier_mask, size_t sample_size) const;
  // True if candidates a and b share an observing image.
  bool CoVisible(size_t a, size_t b) const;

 private:
  // Co-visible partners of candidate i (sorted, i itself excluded):
  // partners_[partner_offsets_[i] .. partner_offsets_[i+1]-1].
  std::vector<int64_t> partner_offsets_;
  std::vector<uint32_t> partners_;
  // Weighted draws only (empty otherwise): cumulative weights of the
  // candidates, and of each candidate's partners within its range.
  std::vector<double> weights_;
  std::vector<double> cumulative_;
  std::vector<double> partner_cumulative_;

  double PartnerWeight(size_t i) const {
    const int64_t b = partner_offsets_[i], e = partner_offsets_[i + 1];
    return e > b ? partner_cumulative_[e - 1] : 0.0;
  }
};

}  // namespace hybridmap
