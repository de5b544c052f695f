// Vocabulary-based prioritized search (VPS) 2D-to-3D matching against the
// full points of a hybrid map, plus multi-matches against its compressed
// points.
//
// VPS (Sattler, Leibe, Kobbelt, TPAMI 2017, Sec. 3): every query feature is
// assigned to a visual word; its search cost is the number of full points in
// that word. Features are considered in ascending order of search cost (ties:
// ascending feature index, so the order is deterministic). A match to the
// nearest full point is accepted if Lowe's ratio test ||d - d1|| < tau
// ||d - d2|| passes (tau = 0.7). A 3D point keeps only its best feature
// (smallest descriptor distance): a later, closer feature replaces the
// earlier one. The search stops once N_t distinct points are matched (N_t =
// 100; <= 0 means no limit); the Localizer searches every feature when the
// first N_t give no pose (LocalizationOptions::retry_without_limit).
//
// Where d1 and d2 come from (VPSOptions::ratio_test_scope):
//   * "global" (default): the two nearest full points of the whole map, by an
//     exact scan of all full points (ByteDescriptorScan,
//     byte_descriptor_scan.h: exact integer distances, 8 queries at a time). The word only orders
//     the search: features whose word holds k >= 1 full points in ascending k, then features whose
//     word holds none (searched only while fewer than N_t points are matched;
//     search_empty_words).
//     The second neighbour exists whenever the map has two full points, so
//     the test works at any density of full points. This is the "standard
//     ratio test against the full points" of Camposeco et al. (Sec. 4).
//     On maps with many full points the scan is restricted to a cell: the
//     full points whose word lies under the query word's node on a coarse
//     vocabulary-tree level, the deepest level whose nodes hold on average
//     at least `ratio_test_cell_points` full points (RatioTestCellLevel; 250
//     by default: level 1 of a 10-branch tree from 2,500 full points on, of
//     a 16-branch one from 4,000, the
//     whole map below, so every compressed map of the shared scenes keeps
//     the exact global test). The cost per searched feature then stays near
//     that number instead of growing with the map. A nearest neighbour in
//     another cell is missed, so the test is approximate there. Measured
//     (one thread, median per query, tests/benchmarks/
//     bench_localization_scale.py and the shared scenes' uncompressed maps):
//     - 1.9M-point synthetic map at 1.5% (6,307 full points, 10 cells):
//       matching 1.92 -> 0.66 ms, 98 instead of 99 of 100 queries
//       registered, all correct. This includes the packed-key priority
//       sort and the word-ordered multi-matches of the same change.
//     - 1M points (3,748 full points): 1.39 -> 0.59 ms, 99 registered
//       either way.
//     - Method-none maps of the shared scenes (5K-17K full points): the same
//       registrations (16, 3, 3 and 15 queries). DTU scan37's matching
//       takes 4.7 ms instead of 35.4 ms.
//     Compressed maps at small budgets hold 30-1,000 full points spread over
//     distinct words by the occupancy penalty (at 1.5% of 6K words no word
//     holds two), where the in-word test finds 0-1 matches per query.
//     Measured (tests/benchmarks/bench_matching.py, hybrid maps of the four
//     shared scenes at 1-5%, 106 localizations of 10 maps): word scope 8
//     registered, median 0 unique matches per query; global 82 registered,
//     median 51; DTU scan37 at 1.5% (61 full points): 0/16 -> 15/16, 32
//     unique matches. The scan costs a few ms per query at 13K features
//     (all features searched when N_t is not reached); a kd-forest over the
//     full points would serve maps with many thousands of full points.
//   * "word": VPS's in-word test: the two nearest full points of the
//     feature's word by linear search; features whose word holds no full
//     point are skipped; a word with a single full point has no second
//     neighbour (accept_single_candidate). Needs dense full points (words
//     with >= 2 points); Active Search (active_search.h) uses this form.
//
// Multi-matches (Camposeco et al., CVPR 2019, Sec. 3.2 and 4, Algorithm 1's
// W): every query feature is matched to every compressed point in its word (a
// compressed point stores only its word), independently of the unique
// matching. Features whose word holds more than
// `max_multi_matches_per_feature` compressed points get no multi-matches (0 =
// no cap): such words are too ambiguous to verify and would dominate the
// scoring time.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hybridmap/util/types.h"

namespace hybridmap {

struct VPSOptions {
  // tau: Lowe ratio test threshold on descriptor distances (not squared).
  double ratio_test = 0.7;
  // Neighbours of the ratio test: "global" (the two nearest full points of
  // the map) or "word" (the two nearest in the feature's word); see above.
  std::string ratio_test_scope = "global";
  // Scope "global": also search the features whose word holds no full point
  // (after all others, while fewer than N_t points are matched); false:
  // only the features VPS searches (words holding full points). At small
  // budgets false halves matching but needs larger maps for the same
  // registrations (schemas/config.schema.yaml gives the measurement).
  bool search_empty_words = true;
  // Scope "global": least average full points of a ratio-test cell (see
  // above; config localization.ratio_test_cell_points); 0: always the whole
  // map. Applied by the Localizer when it builds the index.
  int ratio_test_cell_points = 250;
  // N_t: stop after this many matched 3D points; 0 or negative = no limit.
  int max_num_matches = 100;
  // Scope "word" only: a word with a single full point offers no second
  // neighbour for the ratio test; false (the paper: two nearest points p1 != p2 are needed): no
  // match, true: accept it untested. Accepting is harmful with VPS: single-point words are the
  // cheapest, so they are searched first and fill N_t with untested matches (fountain scene, 10%
  // map: 0/3 registered with true, 3/3 with false).
  bool accept_single_candidate = false;
  // Cap on the compressed points of a feature's word (see above); 0 = no cap.
  int max_multi_matches_per_feature = 0;
  // Whether to produce multi-matches at all (Localizer sets it from
  // AbsolutePoseOptions::use_multi_matches: config localization.multi_matches).
  bool multi_matches = true;

  void Check() const;  // throws std::invalid_argument naming the field
};

struct UniqueMatch {
  int32_t feature = -1;  // query feature index
  int32_t point = -1;    // full point index in the map
  float distance = 0.f;  // L2 descriptor distance to the nearest
  // Lowe ratio d1 / d2 of the distances to the nearest and second nearest
  // (the ratio test's value, below tau); 1 when the match had no second
  // neighbour (ratio_test_scope "word", accept_single_candidate).
  float ratio = 1.f;
};

struct MultiMatch {
  int32_t feature = -1;  // query feature index
  int32_t point = -1;    // compressed point index in the map
  // Position of the point in the compressed points' inverted file
  // (VPSMatcher::compressed_points_by_word()): consecutive for one word, so
  // data kept in that order is read sequentially.
  int32_t slot = -1;
};

struct VPSResult {
  std::vector<UniqueMatch> unique;    // one per matched full point
  std::vector<MultiMatch> multi;      // sorted by feature
  int64_t num_features_searched = 0;  // features whose word was searched
  int64_t num_distance_computations = 0;
  // N_t ended the matching while features were left to search.
  bool stopped_at_limit = false;
};

// Feature indices in VPS's priority order: ascending cost, ties by index;
// negative costs are left out, costs >= 2^32 - 1 tie after all others. A
// stable radix sort, one pass per byte of the largest cost (costs count the
// points of a word: one or two passes; 12.5K features of DTU scan37 took
// ~0.4 ms as one std::sort of packed (cost, index) keys).
std::vector<int32_t> PriorityOrder(const std::vector<int64_t>& costs);

// Inverted files of a map: full and compressed points per word.
class ByteDescriptorScan;

// The vocabulary-tree level of the ratio-test cells (see above): the deepest
// level l in [1, num_levels] whose b^l nodes hold on average at least
// `min_cell_points` full points, or 0 (the whole map) if none does or
// min_cell_points is 0.
int RatioTestCellLevel(int64_t num_full_points, int branching, int num_levels, int min_cell_points);

class VPSMatcher {
 public:
  // `full_descriptors` (F x 128) and `full_word` (F) describe the full points,
  // `compressed_word` (C) the compressed points, all words in [0, num_words).
  // The matcher keeps a reference to full_descriptors (must outlive it).
  // Throws std::invalid_argument on inconsistent sizes or out-of-range words.
  VPSMatcher(const DescriptorMatrix& full_descriptors, const std::vector<int32_t>& full_word,
             const std::vector<int32_t>& compressed_word, int64_t num_words);

  // Prepares the exact scan of the full points (two byte copies, ~0.26 KB
  // per full point) that ratio_test_scope "global" needs: over all full
  // points, or, given `word_cell` (num_words entries >= 0: the cell of each
  // word), per cell, the two nearest of a query feature then being searched
  // among the full points of its word's cell. Not thread-safe; call once
  // before matching. Throws std::invalid_argument on a malformed word_cell.
  void BuildGlobalIndex(const std::vector<int32_t>& word_cell = {});
  bool has_global_index() const { return global_built_; }
  int64_t num_cells() const { return static_cast<int64_t>(cells_.size()); }

  // Matches `num_features` query descriptors (row-major, 128 uint8 each)
  // with words `query_words`. Thread-safe (const, no shared scratch). Scope
  // "global" without BuildGlobalIndex() throws std::logic_error.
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
  // The two nearest full points of cell `cell` (the whole map with a
  // BuildGlobalIndex() without cells) for `count` <= 8 descriptors
  // (row-major) by the exact scan: best[i] (-1 without full points), d1[i] /
  // d2[i] squared distances (INT64_MAX when absent); ties go to the lower
  // point index. Needs BuildGlobalIndex(). `scores` is scratch space.
  void NearestTwoGlobal(const uint8_t* const* descriptors, int count, int32_t* best, int64_t* d1,
                        int64_t* d2, std::vector<int32_t>* scores, int32_t cell = 0) const;
  int64_t num_full_points() const { return full_descriptors_.rows(); }

  int64_t num_words() const { return num_words_; }
  int64_t NumFullPointsInWord(int32_t word) const {
    return full_offsets_[word + 1] - full_offsets_[word];
  }
  int64_t NumCompressedPointsInWord(int32_t word) const {
    return compressed_offsets_[word + 1] - compressed_offsets_[word];
  }
  // The compressed points grouped by word (MultiMatch::slot indexes it).
  const std::vector<int32_t>& compressed_points_by_word() const { return compressed_points_; }

 private:
  const DescriptorMatrix& full_descriptors_;
  int64_t num_words_;
  std::vector<int64_t> full_offsets_;  // CSR over words
  std::vector<int32_t> full_points_;
  std::vector<int64_t> compressed_offsets_;
  std::vector<int32_t> compressed_points_;
  // Exact scans of the full descriptors, one per cell (one cell: all), and
  // each cell's full points (ascending, so ties keep the lower point index).
  std::vector<std::shared_ptr<const ByteDescriptorScan>> cells_;
  std::vector<std::vector<int32_t>> cell_points_;
  std::vector<int32_t> word_cell_;  // empty: one cell
  bool global_built_ = false;

  VPSResult MatchInWords(const uint8_t* descriptors, const std::vector<int32_t>& query_words,
                         const VPSOptions& options) const;
  VPSResult MatchGlobal(const uint8_t* descriptors, const std::vector<int32_t>& query_words,
                        const VPSOptions& options) const;
  void AddMultiMatches(const std::vector<int32_t>& query_words, const VPSOptions& options,
                       VPSResult* result) const;
};

}  // namespace hybridmap
