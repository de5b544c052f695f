// In-memory entry of stage `localize` for services and the Python bindings:
// read a map and its vocabulary once (with the checks of RunLocalize), then
// localize one query's keypoints and descriptors at a time through the same
// Localizer the stage runs, so that results equal the `localize` binary's.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "hybridmap/compression/map_file.h"
#include "hybridmap/estimators/query_camera.h"
#include "hybridmap/localization/localizer.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

// A map and the vocabulary its words were assigned with, checked against each
// other (vocabulary checksum and size), immutable once read.
struct LocalizationMap {
  std::string map_path;
  std::string vocabulary_path;
  HybridMap map;
  Vocabulary vocabulary;
};

// Reads `map_path` and `vocabulary_path` ("" = the map's vocabulary_path
// attribute) with the checks of RunLocalize. Throws InputError naming the
// file and the problem.
std::shared_ptr<const LocalizationMap> ReadLocalizationMap(const std::string& map_path,
                                                           const std::string& vocabulary_path = "");

// One query: features in pixels (COLMAP convention) and its camera.
struct QueryFeatures {
  std::string name = "query";
  QueryCamera camera;
  std::string camera_source =
      "guessed";                 // known / exif / guessed (guessed: the focal is only a prior)
  RowMatrix<float, 2> keypoint;  // [F, 2] pixels
  DescriptorMatrix descriptor;   // [F, 128] SIFT, uint8
};

// Localizes one query. `index` is its position in a query set: the RANSAC
// seed is QuerySeed(options.seed, index), so passing a queries.h5 row gives
// exactly that row's result of the `localize` binary. Never throws for a bad
// query (QueryResult::error); throws std::invalid_argument if the keypoint
// and descriptor counts differ or index < 0.
QueryResult LocalizeQuery(const Localizer& localizer, const QueryFeatures& query,
                          int64_t index = 0);

}  // namespace hybridmap
