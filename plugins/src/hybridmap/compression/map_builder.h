// A map from a compression problem: the byte budget, point selection
// (compression.h SelectPoints) and assembly of the HybridMap (map_file.h).
#pragma once

#include <Eigen/Core>
#include <optional>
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
// `position_grid`: positions on a grid (2 bytes an axis) or float32.
ByteBudget ComputeByteBudget(const CompressionProblem& problem, const CompressionOptions& options,
                             int64_t fixed_bytes, bool position_grid);

// The grid a map of this scene stores its positions on (map_file.h
// PositionGrid): the bounding box of all scene points `xyz` in
// PositionGrid::kLevels steps per axis, when its worst rounding (half the
// step's diagonal) is at most `tolerance` times the median depth of the
// scene's observations (their z in the observing camera, `images` poses,
// `tracks` observations; at most 2^20 of them, evenly spaced); none (float32
// positions) otherwise or with tolerance 0. Chosen before the selection, as the
// point costs depend on it. `rounding_angle` (optional) receives the
// worst rounding over the median depth.
std::optional<PositionGrid> ChoosePositionGrid(const RowMatrix<double, 3>& xyz,
                                               const SceneImages& images, const SceneTracks& tracks,
                                               double tolerance, double* rounding_angle = nullptr);

// Selects points for `options` and assembles the map: positions from `xyz`
// ([P, 3]), descriptors and words from `problem`, the image table from
// `images` (MapImagesOf), positions on ChoosePositionGrid's grid when there is one.
// `provenance` supplies the checksum / vocabulary attributes; the options and
// byte attributes are filled in here. The fixed bytes are measured with a
// scratch file in `scratch_dir`. `selection` (optional) receives the
// selection details.
HybridMap BuildMap(const CompressionProblem& problem, const RowMatrix<double, 3>& xyz,
                   const SceneImages& images, const CompressionOptions& options,
                   const MapAttributes& provenance, const std::string& scratch_dir,
                   CompressionResult* selection = nullptr, const Progress& progress = {});

}  // namespace hybridmap
