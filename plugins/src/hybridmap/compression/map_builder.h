// A map from a compression problem: the byte budget, point selection
// (compression.h SelectPoints) and assembly of the HybridMap (map_file.h).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "hybridmap/compression/compression.h"
#include "hybridmap/compression/map_file.h"
#include "hybridmap/scene/scene.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {

// Image sizes (width, height) from the camera table.
std::vector<Eigen::Vector2i> ImageSizes(const SceneCameras& cameras, const SceneImages& images);

// The budget of a map, all in bytes (see map_file.h).
struct ByteBudget {
  int64_t fixed_bytes = 0;         // map without points
  int64_t uncompressed_bytes = 0;  // fixed + every point full
  int64_t budget_bytes = 0;        // floor(budget * uncompressed), or budget_size_bytes; kNone: all
  int64_t point_budget_bytes = 0;  // budget_bytes - fixed_bytes
};

// Throws InputError if the budget does not even cover the fixed bytes.
ByteBudget ComputeByteBudget(const CompressionProblem& problem, const CompressionOptions& options,
                             int64_t fixed_bytes);

// Selects points for `options` and assembles the map: positions from `xyz`
// ([P, 3]), descriptors and words from `problem`, the image table from
// `images` (MapImagesOf).
// `provenance` supplies the checksum / vocabulary attributes; the options and
// byte attributes are filled in here. The fixed bytes are measured with a
// scratch file in `scratch_dir`. `selection` (optional) receives the
// selection details.
HybridMap BuildMap(const CompressionProblem& problem, const RowMatrix<double, 3>& xyz,
                   const SceneImages& images, const CompressionOptions& options,
                   const MapAttributes& provenance, const std::string& scratch_dir,
                   CompressionResult* selection = nullptr, const Progress& progress = {});

}  // namespace hybridmap
