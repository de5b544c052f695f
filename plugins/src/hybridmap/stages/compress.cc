#include "hybridmap/stages/compress.h"

#include <filesystem>

#include "hybridmap/compression/map_builder.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/retrieval/words.h"
#include "hybridmap/retrieval/words_io.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/descriptors_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

// Cross-file consistency, naming the file that disagrees.
void CheckInputsAgree(const CompressInputs& inputs, int64_t num_points,
                      const DescriptorsFile& descriptors, const WordAssignment& words,
                      const Vocabulary& vocabulary) {
  const PointDescriptors& d = descriptors.descriptors;
  const auto mismatch = [&](const std::string& file, const std::string& what, int64_t found,
                            int64_t expected, const std::string& source) {
    throw InputError("'" + file + "' " + what + " " + std::to_string(found) + " but " + source +
                     " has " + std::to_string(expected));
  };
  if (d.num_points() != num_points) {
    mismatch(inputs.descriptors, "has descriptors for points:", d.num_points(), num_points,
             "scene '" + inputs.scene + "'");
  }
  if (words.num_points != num_points) {
    mismatch(inputs.words, "has words for points:", words.num_points, num_points,
             "scene '" + inputs.scene + "'");
  }
  if (words.size() != d.size()) {
    mismatch(inputs.words, "has words for descriptor rows:", words.size(), d.size(),
             "'" + inputs.descriptors + "'");
  }
  if (words.vocabulary_id != vocabulary.id) {
    throw InputError("'" + inputs.words + "' was assigned with vocabulary " + words.vocabulary_id +
                     ", not with '" + inputs.vocabulary + "' (id " + vocabulary.id + ")");
  }
  if (words.num_words != vocabulary.size()) {
    mismatch(inputs.words, "records num_words", words.num_words, vocabulary.size(),
             "'" + inputs.vocabulary + "'");
  }
}

// One descriptor and word per point: the point's row (integer_mean), or in
// integer_mean_per_word mode the row averaging the most observations (ties:
// the first, i.e. lowest word). Moves the tracks out of `scene`, and with one
// row per point the descriptors out of `d` (not copied: at 1.9M points a copy
// is 240 MB more peak memory).
CompressionProblem MakeProblem(const CompressInputs& inputs, PointDescriptors* descriptors,
                               const WordAssignment& words, int32_t num_words, Scene* scene) {
  const int64_t num_points = scene->points.size();
  PointDescriptors& d = *descriptors;
  CompressionProblem problem;
  problem.num_words = num_words;
  // integer_mean (or per-word with one word per point): row p is point p.
  bool one_row_per_point = d.size() == num_points;
  for (int64_t p = 0; one_row_per_point && p < num_points; ++p)
    one_row_per_point = d.offsets[p + 1] == p + 1;
  if (one_row_per_point) {
    problem.point_word = words.word;
    problem.point_descriptor = std::move(d.descriptor);
    problem.image_size = ImageSizes(scene->cameras, scene->images);
    problem.tracks = std::move(scene->tracks);
    return problem;
  }
  problem.point_word.resize(num_points);
  problem.point_descriptor.resize(num_points, kDescriptorDim);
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
  problem.image_size = ImageSizes(scene->cameras, scene->images);
  problem.tracks = std::move(scene->tracks);
  return problem;
}

// The checksum and vocabulary attributes of the map.
MapAttributes Provenance(const CompressInputs& inputs, const std::string& scene_name,
                         const Vocabulary& vocabulary, const Progress& progress) {
  MapAttributes provenance;
  provenance.scene_name = scene_name;
  Report(progress, "checksums of the inputs");
  provenance.scene_checksum = FileChecksum(inputs.scene);
  provenance.descriptors_checksum = FileChecksum(inputs.descriptors);
  provenance.words_checksum = FileChecksum(inputs.words);
  provenance.vocabulary_path = inputs.vocabulary;
  provenance.vocabulary_checksum = FileChecksum(inputs.vocabulary);
  provenance.vocabulary_id = vocabulary.id;
  provenance.vocabulary_bytes = static_cast<int64_t>(std::filesystem::file_size(inputs.vocabulary));
  return provenance;
}

}  // namespace

HybridMap RunCompress(const CompressInputs& inputs, const CompressionOptions& options,
                      const std::string& output, const Progress& progress) {
  options.Check();
  Report(progress, "reading " + inputs.scene);
  Scene scene = ReadScene(inputs.scene, /*with_descriptors=*/false);
  const int64_t num_points = scene.points.size();
  if (num_points == 0) {
    throw InputError("scene '" + inputs.scene + "' has no points to compress");
  }
  Vocabulary vocabulary;
  CompressionProblem problem;
  {  // the files' contents are released once the problem holds what it needs
    Report(progress, "reading " + inputs.descriptors);
    DescriptorsFile descriptors = ReadDescriptorsFile(inputs.descriptors);
    Report(progress, "reading " + inputs.words);
    const WordAssignment words = ReadWords(inputs.words);
    Report(progress, "reading " + inputs.vocabulary);
    vocabulary = ReadVocabulary(inputs.vocabulary);
    CheckInputsAgree(inputs, num_points, descriptors, words, vocabulary);
    problem = MakeProblem(inputs, &descriptors.descriptors, words,
                          static_cast<int32_t>(vocabulary.size()), &scene);
  }
  const MapAttributes provenance = Provenance(inputs, scene.name, vocabulary, progress);

  const std::filesystem::path out_dir = std::filesystem::absolute(output).parent_path();
  std::filesystem::create_directories(out_dir);
  const Timer timer;
  HybridMap map = BuildMap(problem, scene.points.xyz, scene.images, options, provenance,
                           out_dir.string(), nullptr, progress);
  Report(progress, "compressed in " + std::to_string(timer.Seconds()) + " s");
  WriteMap(map, output);
  const MapAttributes& a = map.attributes;
  Report(progress, "wrote " + output + ": " + std::to_string(a.bytes_used) + " of " +
                       std::to_string(a.budget_bytes) + " budget bytes (" +
                       std::to_string(a.uncompressed_bytes) + " uncompressed; vocabulary " +
                       std::to_string(a.vocabulary_bytes) + " bytes, not counted)");
  return map;
}

}  // namespace hybridmap
