// Stage `localize`: map.h5 + queries.h5 (+ the map's vocabulary.h5) ->
// poses.txt + localization.csv. The tool plugins/tools/localize.cc only parses
// arguments and calls RunLocalize.
//
// Per query (mode "hybrid", Camposeco et al. CVPR 2019 on top of VPS):
//   1. word assignment of the query descriptors (WordAssigner, the map's
//      vocabulary, the same trees/checks/seed as the map's words);
//   2. VPS matching against the full points (unique matches U) and
//      multi-matches against the compressed points (W), vps_matcher.h;
//   3. RANSAC with hypotheses from U (co-visibility guided sampling) scored on
//      U and W (MultiMatchSupportMeasurer): P3P when the camera is known
//      (camera_source known / exif), P4Pf when it is guessed;
//   4. Ceres refinement of the best pose on its inliers and a recount;
//   5. registered if the number of inlier query features >= min_num_inliers.
// Queries are independent; each one's RANSAC seed is derived from `seed` and
// the query's index, so results do not depend on `threads`.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hybridmap/estimators/absolute_pose.h"
#include "hybridmap/io/queries_io.h"
#include "hybridmap/localization/vps_matcher.h"
#include "hybridmap/map_file.h"
#include "hybridmap/word_assigner.h"

namespace hybridmap {

struct LocalizationOptions {
  // Localization method; only "hybrid" is implemented.
  std::string mode = "hybrid";
  // VPS and multi-matching (ratio test, N_t, multi-match cap).
  VPSOptions matching;
  // RANSAC, sampling, scoring, refinement, P4Pf search range.
  AbsolutePoseOptions pose;
  // A query is registered with at least this many inlier features (the 12 of
  // Sattler et al.); also the 12 in RANSAC's max(R, 12 / |M|) bound.
  int min_num_inliers = 12;
  // Word assignment of query descriptors (same keys as the map's words).
  WordAssignerOptions words;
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
  int64_t num_inliers = 0;
  int64_t num_ransac_iterations = 0;
  double ms_words = 0, ms_matching = 0, ms_ransac = 0, ms_refinement = 0, ms_total = 0;
  CameraPose cam_from_world;
  double focal_px = 0.0;
  bool focal_known = true;
  std::string error;  // non-empty for a bad query (no features, unusable camera)
};

class Localizer {
 public:
  // Throws InputError if the map cannot be used (no full points, vocabulary
  // size differs from the map's words) and std::invalid_argument for options.
  Localizer(const HybridMap& map, const FloatDescriptorMatrix& vocabulary, const LocalizationOptions& options);
  // Never throws for a bad query: the problem goes to QueryResult::error.
  QueryResult Localize(const QuerySet& queries, int64_t index) const;
  std::vector<QueryResult> LocalizeAll(const QuerySet& queries) const;

 private:
  const HybridMap& map_;
  LocalizationOptions options_;
  WordAssigner assigner_;
  VPSMatcher matcher_;
};

// Per-query RANSAC seed (SplitMix64 of the base seed and the index).
uint64_t QuerySeed(uint64_t seed, int64_t index);

// `name qw qx qy qz tx ty tz` per registered query (cam_from_world), atomic.
void WritePoses(const std::string& path, const std::vector<QueryResult>& results);
// One row per query, atomic; columns:
// name,registered,features,unique_matches,multi_matches,inliers,
// ransac_iterations,ms_words,ms_matching,ms_ransac,ms_refinement,ms_total,
// focal_px (registered queries: the given focal, or P4Pf's estimate for
// guessed cameras; empty otherwise),error
void WriteLocalizationCsv(const std::string& path, const std::vector<QueryResult>& results);

struct LocalizeInputs {
  std::string map;         // map.h5
  std::string queries;     // queries.h5
  std::string vocabulary;  // vocabulary.h5; "" = the map's vocabulary_path
};

struct LocalizeOutputs {
  std::string poses;  // poses.txt
  std::string csv;    // localization.csv
};

// Reads, localizes, writes. Throws InputError for unusable inputs (corrupt
// map, no full points, wrong descriptor width, vocabulary mismatch).
std::vector<QueryResult> RunLocalize(const LocalizeInputs& inputs, const LocalizationOptions& options,
                                     const LocalizeOutputs& outputs);

}  // namespace hybridmap
