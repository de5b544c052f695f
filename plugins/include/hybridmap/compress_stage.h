// Stage `compress`: scene.h5 + descriptors.h5 + words.h5 + vocabulary.h5 ->
// map.h5 (schemas/map_h5.md). The tool plugins/tools/compress.cc only parses
// arguments and calls RunCompress.
#pragma once

#include <string>

#include "hybridmap/compression.h"
#include "hybridmap/map_file.h"
#include "hybridmap/scene.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {

// Image sizes (width, height) from the camera table.
std::vector<Eigen::Vector2i> ImageSizes(const SceneCameras& cameras,
                                        const SceneImages& images);

// The budget of a map, all in bytes (see map_file.h).
struct ByteBudget {
  int64_t fixed_bytes = 0;         // map without points
  int64_t uncompressed_bytes = 0;  // fixed + every point full
  int64_t budget_bytes = 0;        // floor(budget * uncompressed); kNone: all
  int64_t point_budget_bytes = 0;  // budget_bytes - fixed_bytes
};

// Throws InputError if the budget does not even cover the fixed bytes.
ByteBudget ComputeByteBudget(const CompressionProblem& problem,
                             const CompressionOptions& options,
                             int64_t fixed_bytes);

// Selects points for `options` and assembles the map: positions from `xyz`
// ([P, 3]), descriptors and words from `problem`, image table copied.
// `provenance` supplies the checksum / vocabulary attributes; the options and
// byte attributes are filled in here. The fixed bytes are measured with a
// scratch file in `scratch_dir`. `selection` (optional) receives the
// selection details.
HybridMap BuildMap(const CompressionProblem& problem,
                   const RowMatrix<double, 3>& xyz, const SceneCameras& cameras,
                   const SceneImages& images, const CompressionOptions& options,
                   const MapAttributes& provenance,
                   const std::string& scratch_dir,
                   CompressionResult* selection = nullptr,
                   const Progress& progress = {});

struct CompressInputs {
  std::string scene;        // scene.h5
  std::string descriptors;  // descriptors.h5
  std::string words;        // words.h5
  std::string vocabulary;   // vocabulary.h5
};

// Reads and cross-checks the inputs (point counts, word range), builds the
// map and writes it atomically to `output`. Throws InputError naming the file
// and the problem, std::invalid_argument for bad options.
HybridMap RunCompress(const CompressInputs& inputs,
                      const CompressionOptions& options,
                      const std::string& output, const Progress& progress = {});

}  // namespace hybridmap
