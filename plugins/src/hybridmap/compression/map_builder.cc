#include "hybridmap/compression/map_builder.h"

#include <cmath>
#include <stdexcept>

#include "hybridmap/util/errors.h"

namespace hybridmap {

std::vector<Eigen::Vector2i> ImageSizes(const SceneCameras& cameras, const SceneImages& images) {
  std::vector<Eigen::Vector2i> sizes(images.size());
  for (int64_t i = 0; i < images.size(); ++i) {
    const int32_t c = images.camera_index[i];
    sizes[i] = Eigen::Vector2i(cameras.width[c], cameras.height[c]);
  }
  return sizes;
}

ByteBudget ComputeByteBudget(const CompressionProblem& problem, const CompressionOptions& options,
                             int64_t fixed_bytes) {
  const PointCosts costs = MapPointCosts(problem);
  ByteBudget b;
  b.fixed_bytes = fixed_bytes;
  b.uncompressed_bytes = fixed_bytes;
  for (const int32_t n : CountObservingImages(problem)) {
    b.uncompressed_bytes += costs.full_point_bytes + costs.image_ref_bytes * n;
  }
  b.budget_bytes = options.method == CompressionMethod::kNone ? b.uncompressed_bytes
                   : options.budget_size_bytes > 0
                       ? options.budget_size_bytes
                       : static_cast<int64_t>(std::floor(
                             options.budget * static_cast<double>(b.uncompressed_bytes)));
  b.point_budget_bytes = b.budget_bytes - fixed_bytes;
  if (b.point_budget_bytes < 0) {
    throw InputError("compression.budget " + options.BudgetText() + " of the uncompressed " +
                     std::to_string(b.uncompressed_bytes) + " bytes is " +
                     std::to_string(b.budget_bytes) +
                     " bytes, less than the map's fixed bytes (image table, attributes, "
                     "HDF5 metadata) of " +
                     std::to_string(fixed_bytes) + "; raise compression.budget");
  }
  return b;
}

HybridMap BuildMap(const CompressionProblem& problem, const RowMatrix<double, 3>& xyz,
                   const SceneImages& images, const CompressionOptions& options,
                   const MapAttributes& provenance, const std::string& scratch_dir,
                   CompressionResult* selection, const Progress& progress) {
  options.Check();
  problem.Check();
  if (xyz.rows() != problem.NumPoints()) {
    throw std::invalid_argument("BuildMap: xyz has " + std::to_string(xyz.rows()) + " rows for " +
                                std::to_string(problem.NumPoints()) + " points");
  }
  if (problem.point_descriptor.rows() != problem.NumPoints()) {
    throw std::invalid_argument("BuildMap: point_descriptor is required");
  }
  HybridMap map;
  map.images = MapImagesOf(images);
  map.attributes = provenance;
  map.attributes.options = options;
  map.attributes.vocabulary_num_words = problem.num_words;
  map.attributes.scene_num_points = problem.NumPoints();

  const int64_t fixed = MeasureFixedMapBytes(map, scratch_dir);
  const ByteBudget budget = ComputeByteBudget(problem, options, fixed);
  Report(progress, "budget " + std::to_string(budget.budget_bytes) + " bytes of " +
                       std::to_string(budget.uncompressed_bytes) + " uncompressed (fixed " +
                       std::to_string(fixed) + ")");

  const PointCosts costs = MapPointCosts(problem);
  CompressionResult result = SelectPoints(problem, options, costs, budget.point_budget_bytes);
  if (result.full_points.empty() && problem.NumPoints() > 0) {
    // Unique matches come only from full points: such a map could not
    // localize any query, so it is refused here rather than by localize.
    throw InputError("compression.budget " + options.BudgetText() + " leaves " +
                     std::to_string(result.full_budget_bytes) +
                     " bytes for full points, less than one full point (" +
                     std::to_string(costs.full_point_bytes + costs.image_ref_bytes) +
                     " bytes or more), and a map without full points cannot localize; raise "
                     "compression.budget");
  }
  Report(progress, CompressionMethodName(options.method) + ": " +
                       std::to_string(result.full_points.size()) + " full, " +
                       std::to_string(result.compressed_points.size()) + " compressed points, " +
                       std::to_string(result.num_rounds) + " covering rounds" +
                       (options.method == CompressionMethod::kHybrid
                            ? ", cells per image: " + std::to_string(result.cells_per_image)
                            : std::string()));

  const int64_t num_full = static_cast<int64_t>(result.full_points.size());
  map.full_xyz.resize(num_full, 3);
  map.full_descriptor.resize(num_full, kDescriptorDim);
  map.full_word.resize(num_full);
  map.full_image_offsets.assign(1, 0);
  map.full_image_offsets.reserve(num_full + 1);
  const auto& offsets = problem.tracks.offsets;
  const auto& image = problem.tracks.image_index;
  for (int64_t k = 0; k < num_full; ++k) {
    const int64_t p = result.full_points[k];
    map.full_xyz.row(k) = xyz.row(p).cast<float>().cast<double>();  // stored as float32
    map.full_point_id.push_back(p);
    map.full_descriptor.row(k) = problem.point_descriptor.row(p);
    map.full_word[k] = problem.point_word[p];
    for (int64_t o = offsets[p]; o < offsets[p + 1]; ++o) {
      if (o == offsets[p] || image[o] != image[o - 1]) {
        map.full_image_index.push_back(image[o]);
      }
    }
    map.full_image_offsets.push_back(static_cast<int64_t>(map.full_image_index.size()));
  }
  const int64_t num_compressed = static_cast<int64_t>(result.compressed_points.size());
  map.compressed_xyz.resize(num_compressed, 3);
  map.compressed_word.resize(num_compressed);
  for (int64_t k = 0; k < num_compressed; ++k) {
    const int64_t p = result.compressed_points[k];
    map.compressed_xyz.row(k) = xyz.row(p).cast<float>().cast<double>();
    map.compressed_point_id.push_back(p);
    map.compressed_word[k] = problem.point_word[p];
  }

  MapAttributes& a = map.attributes;
  a.budget_bytes = budget.budget_bytes;
  a.uncompressed_bytes = budget.uncompressed_bytes;
  a.fixed_bytes = fixed;
  a.full_bytes = result.full_bytes_used;
  a.compressed_bytes = result.compressed_bytes_used;
  a.bytes_used = fixed + a.full_bytes + a.compressed_bytes;
  if (selection != nullptr) *selection = std::move(result);
  return map;
}

}  // namespace hybridmap
