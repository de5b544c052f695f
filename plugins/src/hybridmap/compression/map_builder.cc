#include "hybridmap/compression/map_builder.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>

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

std::optional<PositionGrid> ChoosePositionGrid(const RowMatrix<double, 3>& xyz,
                                               const SceneImages& images, const SceneTracks& tracks,
                                               double tolerance, double* rounding_angle) {
  if (rounding_angle != nullptr) *rounding_angle = std::numeric_limits<double>::quiet_NaN();
  if (xyz.rows() == 0 || !(tolerance > 0)) return std::nullopt;
  PositionGrid grid;
  grid.origin = xyz.colwise().minCoeff().transpose();
  const Eigen::Vector3d extent = xyz.colwise().maxCoeff().transpose() - grid.origin;
  for (int axis = 0; axis < 3; ++axis) {
    // A flat axis keeps step 1: every position lies on its origin.
    grid.step[axis] = extent[axis] > 0 ? extent[axis] / (PositionGrid::kLevels - 1) : 1.0;
  }
  // The depth of evenly spaced observations; point p's observations are
  // offsets[p] .. offsets[p + 1].
  const int64_t num_observations = tracks.num_observations();
  const int64_t stride = std::max<int64_t>(1, num_observations >> 20);
  std::vector<Eigen::RowVector4d> depth_row(images.size());  // z row of [R | t]
  for (int64_t i = 0; i < images.size(); ++i) {
    const Eigen::Quaterniond q(images.qvec(i, 0), images.qvec(i, 1), images.qvec(i, 2),
                               images.qvec(i, 3));
    depth_row[i] << q.normalized().toRotationMatrix().row(2), images.tvec(i, 2);
  }
  std::vector<double> depths;
  depths.reserve(static_cast<size_t>(num_observations / stride + 1));
  int64_t point = 0;
  for (int64_t o = 0; o < num_observations; o += stride) {
    while (tracks.offsets[point + 1] <= o) ++point;
    const double z = depth_row[tracks.image_index[o]].head<3>().dot(xyz.row(point)) +
                     depth_row[tracks.image_index[o]][3];
    if (z > 0 && std::isfinite(z)) depths.push_back(z);
  }
  if (depths.empty()) return std::nullopt;
  const auto median = depths.begin() + static_cast<int64_t>(depths.size() / 2);
  std::nth_element(depths.begin(), median, depths.end());
  const double angle = grid.MaxRounding() / *median;
  if (rounding_angle != nullptr) *rounding_angle = angle;
  if (!(angle <= tolerance)) return std::nullopt;
  return grid;
}

ByteBudget ComputeByteBudget(const CompressionProblem& problem, const CompressionOptions& options,
                             int64_t fixed_bytes, bool position_grid) {
  const PointCosts costs = MapPointCosts(problem, position_grid);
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
  double rounding_angle = 0;
  map.position_grid =
      ChoosePositionGrid(xyz, images, problem.tracks, options.position_tolerance, &rounding_angle);
  {
    std::string why;
    if (!(options.position_tolerance > 0)) {
      why = "position_tolerance 0: the grid is off";
    } else if (std::isnan(rounding_angle)) {
      why = "no point observed in front of a camera to measure the grid's rounding at";
    } else {
      char text[96];
      std::snprintf(text, sizeof(text),
                    "grid rounding %.2g rad at the median depth, tolerance %.2g", rounding_angle,
                    options.position_tolerance);
      why = text;
    }
    Report(progress, std::string("positions: ") + (map.position_grid ? "16-bit grid" : "float32") +
                         " (" + why + ")");
  }
  map.images = MapImagesOf(images);
  map.attributes = provenance;
  map.attributes.options = options;
  map.attributes.vocabulary_num_words = problem.num_words;
  map.attributes.scene_num_points = problem.NumPoints();

  const int64_t fixed = MeasureFixedMapBytes(map, scratch_dir);
  const bool grid = map.position_grid.has_value();
  const ByteBudget budget = ComputeByteBudget(problem, options, fixed, grid);
  Report(progress, "budget " + std::to_string(budget.budget_bytes) + " bytes of " +
                       std::to_string(budget.uncompressed_bytes) + " uncompressed (fixed " +
                       std::to_string(fixed) + ")");

  const PointCosts costs = MapPointCosts(problem, grid);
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
    map.full_xyz.row(k) = xyz.row(p);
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
    map.compressed_xyz.row(k) = xyz.row(p);
    map.compressed_point_id.push_back(p);
    map.compressed_word[k] = problem.point_word[p];
  }

  // Positions rounded as the file stores them, so that a map in memory
  // equals its file. (Whole matrices: GCC 12 at -O3 dropped the float
  // round trip of a row returned from a lambda.)
  for (RowMatrix<double, 3>* positions : {&map.full_xyz, &map.compressed_xyz}) {
    if (grid) {
      for (int64_t k = 0; k < positions->rows(); ++k) {
        positions->row(k) = map.position_grid->Round(positions->row(k).transpose()).transpose();
      }
    } else {
      *positions = positions->cast<float>().cast<double>().eval();
    }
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
