// Stage `localize`: map.h5 + queries.h5 (+ the map's vocabulary.h5) ->
// poses.txt + localization.csv. The tool plugins/tools/localize.cc only parses
// arguments and calls RunLocalize; the per-query work is
// localization/localizer.h.
#pragma once

#include <string>
#include <vector>

#include "hybridmap/localization/localizer.h"

namespace hybridmap {

// `name qw qx qy qz tx ty tz` per registered query (cam_from_world), no
// header line (hloc / visuallocalization.net readers take every line), atomic.
void WritePoses(const std::string& path, const std::vector<QueryResult>& results);
// One row per query, atomic; columns:
// name,registered,features,unique_matches,multi_matches,inliers,
// unique_inliers,ransac_iterations,ms_words,ms_matching,ms_ransac,ms_refinement,ms_total,
// cpu_ms_total,focal_px (registered queries: the given focal, or P4Pf's estimate for
// guessed cameras; empty otherwise),error,rejection (QueryResult::rejection)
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
std::vector<QueryResult> RunLocalize(const LocalizeInputs& inputs,
                                     const LocalizationOptions& options,
                                     const LocalizeOutputs& outputs);

}  // namespace hybridmap
