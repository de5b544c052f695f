// Vocabulary-based prioritized search (VPS) 2D-to-3D matching against the
// full points of a hybrid map, plus multi-matches against its compressed
// points.
//
// VPS (Sattler, Leibe, Kobbelt, TPAMI 2017, Sec. 3): every query feature is
// assigned to a visual word; its search cost is the number of full points in
// that word. Features are considered in ascending order of search cost (ties:
// ascending feature index, so the order is deterministic). For each feature
// the two nearest full-point descriptors in its word are found by linear
// search (squared L2 on uint8 SIFT), and a match to the nearest is accepted if
// Lowe's ratio test ||d - d1|| < tau ||d - d2|| passes (tau = 0.7). A 3D point
// keeps only its best feature (smallest descriptor distance): a later, closer
// feature replaces the earlier one. The search stops once N_t distinct points
// are matched (N_t = 100; <= 0 means no limit). Features whose word has no
// full point cost nothing and are skipped.
//
// Multi-matches (Camposeco et al., CVPR 2019, Sec. 3.2 and 4): every query
// feature is matched to every compressed point in its word (a compressed point
// stores only its word), independently of the unique matching. Features whose
// word holds more than `max_multi_matches_per_feature` compressed points get
// no multi-matches (0 = no cap): such words are too ambiguous to verify and
// would dominate the scoring time.
#pragma once

#include <cstdint>
#include <vector>

#include "hybridmap/util/types.h"

namespace hybridmap {

struct VPSOptions {
  // tau: Lowe ratio test threshold on descriptor distances (not squared).
  double ratio_test = 0.7;
  // N_t: stop after this many matched 3D points; 0 or negative = no limit.
  int max_num_matches = 100;
  // A word with a single full point offers no second neighbour for the ratio
  // test; false (the paper: two nearest points p1 != p2 are needed): no match,
  // true: accept it untested. Accepting is harmful with VPS: single-point
  // words are the cheapest, so they are searched first and fill N_t with
  // untested matches (fountain scene, 10% map: 0/3 registered with true,
  // 3/3 with false).
  bool accept_single_candidate = false;
  // Cap on the compressed points of a feature's word (see above); 0 = no cap.
  int max_multi_matches_per_feature = 0;
  // Whether to produce multi-matches at all.
  bool multi_matches = true;

  void Check() const;  // throws std::invalid_argument naming the field
};

struct UniqueMatch {
  int32_t feature = -1;  // query feature index
  int32_t point = -1;    // full point index in the map
  float distance = 0.f;  // L2 descriptor distance to the nearest
};

struct MultiMatch {
  int32_t feature = -1;  // query feature index
  int32_t point = -1;    // compressed point index in the map
};

struct VPSResult {
  std::vector<UniqueMatch> unique;  // one per matched full point
  std::vector<MultiMatch> multi;    // sorted by feature
  int64_t num_features_searched = 0;  // features whose word was searched
  int64_t num_distance_computations = 0;
};

// Inverted files of a map: full and compressed points per word.
class VPSMatcher {
 public:
  // `full_descriptors` (F x 128) and `full_word` (F) describe the full points,
  // `compressed_word` (C) the compressed points, all words in [0, num_words).
  // The matcher keeps a reference to full_descriptors (must outlive it).
  // Throws std::invalid_argument on inconsistent sizes or out-of-range words.
  VPSMatcher(const DescriptorMatrix& full_descriptors, const std::vector<int32_t>& full_word,
             const std::vector<int32_t>& compressed_word, int64_t num_words);

  // Matches `num_features` query descriptors (row-major, 128 uint8 each)
  // with words `query_words`. Thread-safe (const, no shared scratch).
  VPSResult Match(const uint8_t* descriptors, const std::vector<int32_t>& query_words,
                  const VPSOptions& options) const;

  // The two nearest full points of `descriptor` (128 uint8) in `word` by
  // linear search (squared L2): *best = nearest point (-1 if the word is
  // empty), *d1 / *d2 = squared distances of the nearest / second nearest
  // (INT64_MAX when absent). Returns the number of distance computations.
  // Shared by Match() and Active Search (active_search.h).
  int64_t NearestTwoInWord(const uint8_t* descriptor, int32_t word, int32_t* best, int64_t* d1,
                           int64_t* d2) const;
  // Lowe's ratio test of VPS on squared distances d1 <= d2 (single candidate:
  // d2 == INT64_MAX, decided by options.accept_single_candidate).
  static bool PassesRatioTest(int64_t d1, int64_t d2, const VPSOptions& options);

  int64_t num_words() const { return num_words_; }
  int64_t NumFullPointsInWord(int32_t word) const { return full_offsets_[word + 1] - full_offsets_[word]; }
  int64_t NumCompressedPointsInWord(int32_t word) const {
    return compressed_offsets_[word + 1] - compressed_offsets_[word];
  }

 private:
  const DescriptorMatrix& full_descriptors_;
  int64_t num_words_;
  std::vector<int64_t> full_offsets_;  // CSR over words
  std::vector<int32_t> full_points_;
  std::vector<int64_t> compressed_offsets_;
  std::vector<int32_t> compressed_points_;
};

}  // namespace hybridmap
