// Reader for queries.h5 (schemas/queries_h5.md, format_version 1).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/scene/scene.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

constexpr int64_t kQueriesFormatVersion = 1;

struct QuerySet {
  std::string scene;
  std::vector<std::string> name;
  std::vector<int32_t> width, height;                 // pixels
  std::vector<std::string> camera_model;              // COLMAP model name
  RowMatrix<double, kMaxCameraParams> camera_params;  // NaN padded
  std::vector<int32_t> camera_num_params;
  std::vector<std::string> camera_source;  // known / exif / guessed
  std::vector<int64_t> feature_offsets;    // [Q + 1]
  RowMatrix<float, 2> keypoint;            // [F, 2] pixels
  std::vector<float> scale, orientation;   // [F]
  DescriptorMatrix descriptor;             // [F, 128]

  int64_t size() const { return static_cast<int64_t>(name.size()); }
  int64_t NumFeatures(int64_t q) const { return feature_offsets[q + 1] - feature_offsets[q]; }
};

// Reads and validates the whole file: format_version, dtypes, shapes (the
// descriptor must be [F, 128] uint8), CSR offsets. Per-query problems that
// only affect one query (an unsupported camera model, NaN parameters) are
// not errors here; the localizer reports them per query.
// Throws InputError naming the file and the field.
QuerySet ReadQueries(const std::string& path);

// Writes a query set (tests and synthetic data); atomic. Throws OutputError.
void WriteQueries(const std::string& path, const QuerySet& queries);

}  // namespace hybridmap
