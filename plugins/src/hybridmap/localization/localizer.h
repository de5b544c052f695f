// Localizer: one query against a map (stages/localize.h runs it over a
// queries.h5 and writes the results).
//
// Per query (mode "hybrid", Camposeco et al. CVPR 2019 on top of VPS):
//   1. word assignment of the query descriptors with the map's vocabulary
//      (localization.query_assignment): by default a descent of the
//      vocabulary tree (tree_word_assigner.h, beam query_tree_beam), or the
//      kd-forest with query_checks, or the exact scan (word_assigner.h);
//   2. VPS matching against the full points (unique matches U; ratio test
//      against the two nearest full points of the map by default,
//      localization.ratio_test_scope) and multi-matches against the
//      compressed points (W), vps_matcher.h;
//   3. RANSAC with hypotheses from U (co-visibility guided sampling, draws
//      weighted by the ratio-test margin: localization.sampling_weights) scored on
//      U and W (MultiMatchSupportMeasurer): P3P when the camera is known
//      (camera_source known / exif), P4Pf when it is guessed;
//   4. refinement of the best pose on its inliers (pose_refinement.h) and a recount;
//   5. registered if the number of inlier query features >= min_num_inliers;
//   6. if not, and N_t stopped the matching of step 2, steps 2-5 once more
//      with every feature searched (retry_without_limit).
// Mode "active_search" (Sattler et al. TPAMI 2017, active_search.h): VPS plus
// 3D-to-2D matching of the 3D neighbours of every 2D-to-3D match against the
// full points, visibility filtering, then RANSAC with P3P (known / EXIF
// cameras) or the 6-point DLT (guessed), refinement, 12 inliers. It needs
// the vocabulary tree (Localizer's `tree` argument). In localization.csv,
// `unique_matches` are then the matches given to RANSAC (both directions) and
// `multi_matches` those of them found by 3D-to-2D search.
// Queries are independent; each one's RANSAC seed is derived from `seed` and
// the query's index, so results do not depend on `threads`.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hybridmap/compression/map_file.h"
#include "hybridmap/estimators/absolute_pose.h"
#include "hybridmap/localization/active_search.h"
#include "hybridmap/localization/vps_matcher.h"
#include "hybridmap/retrieval/tree_word_assigner.h"
#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/scene/queries_io.h"

namespace hybridmap {

inline WordAssignerOptions QueryWordAssignerOptions() {
  WordAssignerOptions o;
  o.checks = 64;
  return o;
}

struct LocalizationOptions {
  // Localization method: "hybrid" or "active_search".
  std::string mode = "hybrid";
  // Active Search (mode "active_search"); shares `matching` (tau, N_t).
  ActiveSearchOptions active_search;
  // VPS and multi-matching (ratio test, N_t, multi-match cap).
  VPSOptions matching;
  // RANSAC, sampling, scoring, refinement, P4Pf search range.
  AbsolutePoseOptions pose;
  // When N_t (matching.max_num_matches) stopped the matching and the pose
  // from those matches is not accepted, match again with every feature
  // searched and estimate once more. Costs time only for such queries; maps
  // of many full points need it (1M-point synthetic map, kcover at 1.5 / 3 /
  // 5% of the map bytes: 99 / 99 / 99 of 100 registered instead of 94 / 77 /
  // 55; schemas/config.schema.yaml, tests/benchmarks/bench_localization_scale.py).
  bool retry_without_limit = true;
  // A query is registered with at least this many inlier features (the 12 of
  // Sattler et al.); also the 12 in RANSAC's max(R, 12 / |M|) bound.
  int min_num_inliers = 12;
  // Word assignment of query descriptors (localization.query_assignment):
  // "tree" (default): descent of the vocabulary tree keeping `tree_words.beam`
  // nodes per level (localization.query_tree_beam); "forest": the same
  // kd-forest as the map's words (vocabulary.trees / seed) with its own
  // search effort `words.checks` (localization.query_checks); "exact": the
  // exact scan of all words. The mapping side runs once and can afford exact
  // assignment, a query has to be fast (Active Search descends its tree); a
  // wrong word costs a match, not the query. Measured on the real scenes
  // (tests/benchmarks/bench_matching.py, 10 hybrid maps at 1-5%): the tree
  // (beam 2) registers 82 of 106 as the exact scan, at a fraction of its time
  // (DTU scan37, 1.5%, AVX2: 14-16 ms per query in total against 26-29 ms;
  // tests/benchmarks/bench_query_speed.py).
  std::string query_assignment = "tree";
  TreeWordAssignerOptions tree_words;
  WordAssignerOptions words = QueryWordAssignerOptions();
  // Base seed of the per-query RANSAC seeds.
  uint64_t seed = 0;
  // Queries localized in parallel (<= 0: all hardware threads).
  int threads = 1;

  void Check() const;  // throws std::invalid_argument naming the field
};

struct QueryResult {
  std::string name;
  bool registered = false;
  int64_t num_features = 0;
  int64_t num_unique_matches = 0;
  int64_t num_multi_matches = 0;
  int64_t num_2d3d_matches = 0, num_3d2d_matches = 0;  // active_search, before the pre-filter
  int64_t num_prefiltered = 0;                         // active_search: removed by the pre-filter
  int64_t num_inliers = 0;
  int64_t num_unique_inliers = 0;  // of which via their unique match (a full point)
  int64_t num_ransac_iterations = 0;
  double ms_words = 0, ms_matching = 0, ms_ransac = 0, ms_refinement = 0, ms_total = 0;
  double cpu_ms_total = 0;  // CPU time of the thread for the whole query (shared machines)
  CameraPose cam_from_world;
  double focal_px = 0.0;
  bool focal_known = true;
  std::string error;  // non-empty for a bad query (no features, unusable camera)
  // Why a query that could be processed did not register: the failed check of
  // CheckPoseAcceptance ("inliers: 11 < 12", "determinacy: ..."), or "ransac:
  // no pose"; "" when registered or when `error` is set.
  std::string rejection;
  // Inliers of the final pose, one per inlier query feature (its first inlier
  // match, unique matches first): the feature's row within the query and the
  // world position of the matched point. Empty when RANSAC found no model.
  std::vector<int32_t> inlier_feature;
  std::vector<Eigen::Vector3d> inlier_xyz;
};

class Localizer {
 public:
  // Throws InputError if the map cannot be used (no full points, vocabulary
  // size differs from the map's words) and std::invalid_argument for options.
  // `tree` (the vocabulary's tree) is required by mode active_search (else
  // std::invalid_argument) and must outlive the localizer; query_assignment
  // "tree" without a tree builds one over the words (branching 10, 3 levels,
  // seed 0; tests), RunLocalize (stages/localize.h) passes vocabulary.h5's.
  Localizer(const HybridMap& map, const FloatDescriptorMatrix& vocabulary,
            const LocalizationOptions& options, const VocabularyTree* tree = nullptr);
  // Never throws for a bad query: the problem goes to QueryResult::error.
  // The RANSAC seed is QuerySeed(options.seed, seed_index): `seed_index` is
  // the query's row in its queries.h5, so that a query localized on its own
  // (a one-row set, LocalizeQuery) reproduces that row's result.
  QueryResult Localize(const QuerySet& queries, int64_t index, int64_t seed_index) const;
  QueryResult Localize(const QuerySet& queries, int64_t index) const {
    return Localize(queries, index, index);
  }
  std::vector<QueryResult> LocalizeAll(const QuerySet& queries) const;

 private:
  QueryResult LocalizeActiveSearch(const QuerySet& queries, int64_t q, uint64_t ransac_seed,
                                   const QueryCamera& camera, const std::vector<int32_t>& words,
                                   std::chrono::steady_clock::time_point t0,
                                   std::chrono::steady_clock::time_point t2, QueryResult r) const;

  std::vector<int32_t> AssignWords(const uint8_t* descriptors, int64_t n) const;
  // RANSAC's input from the VPS matches of query row `q`: unique matches
  // with their co-visibility and sampling weights, then the multi-matches.
  HybridMatches BuildHybridMatches(const QuerySet& queries, int64_t q,
                                   const VPSResult& matches) const;

  const HybridMap& map_;
  LocalizationOptions options_;
  WordAssigner assigner_;
  std::unique_ptr<VocabularyTree> own_tree_;  // query_assignment "tree" without a given tree
  std::unique_ptr<TreeWordAssigner> tree_assigner_;
  VPSMatcher matcher_;
  // Compressed point positions in the matcher's word order (MultiMatch::slot):
  // a query's multi-matches then read each word's points from one place
  // instead of one random row of the map each (9K multi-matches a query on
  // the 1.9M-point synthetic map).
  std::vector<Eigen::Vector3d> compressed_xyz_by_word_;
  std::unique_ptr<ActiveSearchMatcher> active_search_;
};

// Per-query RANSAC seed (SplitMix64 of the base seed and the index).
uint64_t QuerySeed(uint64_t seed, int64_t index);

}  // namespace hybridmap
