#include "hybridmap/compress_stage.h"

#include <cmath>
#include <filesystem>

#include "hybridmap/descriptors.h"
#include "hybridmap/io/descriptors_io.h"
#include "hybridmap/io/scene_io.h"
#include "hybridmap/io/vocabulary_io.h"
#include "hybridmap/io/words_io.h"
#include "hybridmap/util/errors.h"
#include "hybridmap/vocabulary.h"
#include "hybridmap/words.h"

namespace hybridmap {

std::vector<Eigen::Vector2i> ImageSizes(const SceneCameras& cameras,
                                        const SceneImages& images) {
  std::vector<Eigen::Vector2i> sizes(images.size());
  for (int64_t i = 0; i < images.size(); ++i) {
    const int32_t c = images.camera_index[i];
    sizes[i] = Eigen::Vector2i(cameras.width[c], cameras.height[c]);
  }
  return sizes;
}

ByteBudget ComputeByteBudget(const CompressionProblem& problem,
                             const CompressionOptions& options,
                             int64_t fixed_bytes) {
  const PointCosts costs = MapPointCosts(problem);
  ByteBudget b;
  b.fixed_bytes = fixed_bytes;
  b.uncompressed_bytes = fixed_bytes;
  for (const int32_t n : CountObservingImages(problem)) {
    b.uncompressed_bytes += costs.full_point_bytes + costs.image_ref_bytes * n;
  }
  b.budget_bytes =
      options.method == CompressionMethod::kNone ? b.uncompressed_bytes
      : options.budget_size_bytes > 0            ? options.budget_size_bytes
                                                 : static_cast<int64_t>(std::floor(
                                                       options.budget *
                                                       static_cast<double>(b.uncompressed_bytes)));
  b.point_budget_bytes = b.budget_bytes - fixed_bytes;
  if (b.point_budget_bytes < 0) {
    throw InputError(
        "compression.budget " + options.BudgetText() + " of the uncompressed " +
        std::to_string(b.uncompressed_bytes) + " bytes is " +
        std::to_string(b.budget_bytes) +
        " bytes, less than the map's fixed bytes (image table, attributes, "
        "HDF5 metadata) of " +
        std::to_string(fixed_bytes) + "; raise compression.budget");
  }
  return b;
}

HybridMap BuildMap(const CompressionProblem& problem,
                   const RowMatrix<double, 3>& xyz, const SceneCameras& cameras,
                   const SceneImages& images, const CompressionOptions& options,
                   const MapAttributes& provenance,
                   const std::string& scratch_dir,
                   CompressionResult* selection, const Progress& progress) {
  options.Check();
  problem.Check();
  if (xyz.rows() != problem.NumPoints()) {
    throw std::invalid_argument("BuildMap: xyz has " +
                                std::to_string(xyz.rows()) + " rows for " +
                                std::to_string(problem.NumPoints()) + " points");
  }
  if (problem.point_descriptor.rows() != problem.NumPoints()) {
    throw std::invalid_argument("BuildMap: point_descriptor is required");
  }
  HybridMap map;
  map.cameras = cameras;
  map.images = images;
  map.attributes = provenance;
  map.attributes.options = options;
  map.attributes.vocabulary_num_words = problem.num_words;
  map.attributes.scene_num_points = problem.NumPoints();

  const int64_t fixed = MeasureFixedMapBytes(map, scratch_dir);
  const ByteBudget budget = ComputeByteBudget(problem, options, fixed);
  Report(progress, "budget " + std::to_string(budget.budget_bytes) +
                       " bytes of " + std::to_string(budget.uncompressed_bytes) +
                       " uncompressed (fixed " + std::to_string(fixed) + ")");

  const PointCosts costs = MapPointCosts(problem);
  CompressionResult result =
      SelectPoints(problem, options, costs, budget.point_budget_bytes);
  Report(progress, CompressionMethodName(options.method) + ": " +
                       std::to_string(result.full_points.size()) + " full, " +
                       std::to_string(result.compressed_points.size()) +
                       " compressed points, " +
                       std::to_string(result.num_rounds) + " covering rounds");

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
    map.full_image_offsets.push_back(
        static_cast<int64_t>(map.full_image_index.size()));
  }
  const int64_t num_compressed =
      static_cast<int64_t>(result.compressed_points.size());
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

HybridMap RunCompress(const CompressInputs& inputs,
                      const CompressionOptions& options,
                      const std::string& output, const Progress& progress) {
  options.Check();
  Report(progress, "reading " + inputs.scene);
  Scene scene = ReadScene(inputs.scene, /*with_descriptors=*/false);
  const int64_t num_points = scene.points.size();
  if (num_points == 0) {
    throw InputError("scene '" + inputs.scene + "' has no points to compress");
  }
  Report(progress, "reading " + inputs.descriptors);
  const DescriptorsFile descriptors = ReadDescriptorsFile(inputs.descriptors);
  Report(progress, "reading " + inputs.words);
  const WordAssignment words = ReadWords(inputs.words);
  Report(progress, "reading " + inputs.vocabulary);
  const Vocabulary vocabulary = ReadVocabulary(inputs.vocabulary);

  // Cross-file consistency, naming the file that disagrees.
  const PointDescriptors& d = descriptors.descriptors;
  const auto mismatch = [&](const std::string& file, const std::string& what,
                            int64_t found, int64_t expected,
                            const std::string& source) {
    throw InputError("'" + file + "' " + what + " " + std::to_string(found) +
                     " but " + source + " has " + std::to_string(expected));
  };
  if (d.num_points() != num_points) {
    mismatch(inputs.descriptors, "has descriptors for points:", d.num_points(),
             num_points, "scene '" + inputs.scene + "'");
  }
  if (words.num_points != num_points) {
    mismatch(inputs.words, "has words for points:", words.num_points, num_points,
             "scene '" + inputs.scene + "'");
  }
  if (words.size() != d.size()) {
    mismatch(inputs.words, "has words for descriptor rows:", words.size(),
             d.size(), "'" + inputs.descriptors + "'");
  }
  if (words.vocabulary_id != vocabulary.id) {
    throw InputError("'" + inputs.words + "' was assigned with vocabulary " +
                     words.vocabulary_id + ", not with '" + inputs.vocabulary +
                     "' (id " + vocabulary.id + ")");
  }
  if (words.num_words != vocabulary.size()) {
    mismatch(inputs.words, "records num_words", words.num_words,
             vocabulary.size(), "'" + inputs.vocabulary + "'");
  }

  // One descriptor and word per point: the point's row (integer_mean), or in
  // integer_mean_per_word mode the row averaging the most observations
  // (ties: the first, i.e. lowest word).
  CompressionProblem problem;
  problem.num_words = static_cast<int32_t>(vocabulary.size());
  problem.point_descriptor.resize(num_points, kDescriptorDim);
  problem.point_word.resize(num_points);
  for (int64_t p = 0; p < num_points; ++p) {
    const int64_t begin = d.offsets[p], end = d.offsets[p + 1];
    if (begin == end) {
      throw InputError("'" + inputs.descriptors + "' has no descriptor for point " +
                       std::to_string(p) + " of scene '" + inputs.scene +
                       "' (a point without observations?)");
    }
    int64_t best = begin;
    for (int64_t r = begin + 1; r < end; ++r) {
      if (d.num_observations[r] > d.num_observations[best]) best = r;
    }
    problem.point_descriptor.row(p) = d.descriptor.row(best);
    problem.point_word[p] = words.word[best];
  }
  problem.image_size = ImageSizes(scene.cameras, scene.images);
  problem.tracks = std::move(scene.tracks);

  MapAttributes provenance;
  provenance.scene_name = scene.name;
  Report(progress, "checksums of the inputs");
  provenance.scene_checksum = FileChecksum(inputs.scene);
  provenance.descriptors_checksum = FileChecksum(inputs.descriptors);
  provenance.words_checksum = FileChecksum(inputs.words);
  provenance.vocabulary_path = inputs.vocabulary;
  provenance.vocabulary_checksum = FileChecksum(inputs.vocabulary);
  provenance.vocabulary_id = vocabulary.id;
  provenance.vocabulary_bytes =
      static_cast<int64_t>(std::filesystem::file_size(inputs.vocabulary));

  const std::filesystem::path out_dir =
      std::filesystem::absolute(output).parent_path();
  std::filesystem::create_directories(out_dir);
  const Timer timer;
  HybridMap map = BuildMap(problem, scene.points.xyz, scene.cameras, scene.images,
                           options, provenance, out_dir.string(), nullptr, progress);
  Report(progress, "compressed in " + std::to_string(timer.Seconds()) + " s");
  WriteMap(map, output);
  const MapAttributes& a = map.attributes;
  Report(progress, "wrote " + output + ": " + std::to_string(a.bytes_used) +
                       " of " + std::to_string(a.budget_bytes) + " budget bytes (" +
                       std::to_string(a.uncompressed_bytes) +
                       " uncompressed; vocabulary " +
                       std::to_string(a.vocabulary_bytes) + " bytes, not counted)");
  return map;
}

}  // namespace hybridmap
