#include "hybridmap/stages/average_descriptors.h"

#include <algorithm>
#include <stdexcept>
#include <utility>
#include <vector>

#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/descriptors_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

// Points [begin, end) whose observations are read and averaged together.
struct PointChunk {
  int64_t begin = 0, end = 0;
};

// Consecutive chunks of whole points of at most `max_rows` observations each
// (one point a chunk when its track alone is longer).
std::vector<PointChunk> SplitIntoPointChunks(const std::vector<int64_t>& offsets,
                                             int64_t max_rows) {
  std::vector<PointChunk> chunks;
  const int64_t P = static_cast<int64_t>(offsets.size()) - 1;
  for (int64_t begin = 0; begin < P;) {
    // The last point end such that offsets[end] - offsets[begin] <= max_rows.
    const auto limit =
        std::upper_bound(offsets.begin() + begin + 1, offsets.end(), offsets[begin] + max_rows);
    int64_t end = static_cast<int64_t>(limit - offsets.begin()) - 1;
    end = std::max(end, begin + 1);
    chunks.push_back({begin, end});
    begin = end;
  }
  return chunks;
}

// Copies `part` (the descriptors of points first_point ..) into `out` from
// row `first_row` on; out's arrays are sized for all rows.
void CopyPart(const PointDescriptors& part, int64_t first_point, int64_t first_row,
              PointDescriptors* out) {
  const int64_t D = part.size();
  std::copy(part.descriptor.data(), part.descriptor.data() + part.descriptor.size(),
            out->descriptor.data() + first_row * kDescriptorDim);
  for (int64_t r = 0; r < D; ++r) {
    out->point_index[first_row + r] = static_cast<int32_t>(part.point_index[r] + first_point);
  }
  std::copy(part.num_observations.begin(), part.num_observations.end(),
            out->num_observations.begin() + first_row);
  std::copy(part.word.begin(), part.word.end(), out->word.begin() + first_row);
  for (int64_t p = 1; p <= part.num_points(); ++p) {
    out->offsets[first_point + p] = first_row + part.offsets[p];
  }
}

void Resize(int64_t num_points, int64_t num_rows, PointDescriptors* out) {
  out->offsets.assign(num_points + 1, 0);
  out->descriptor.resize(num_rows, kDescriptorDim);
  out->point_index.resize(num_rows);
  out->num_observations.resize(num_rows);
  out->word.resize(num_rows);
}

}  // namespace

void AverageDescriptorsOptions::Check() const {
  ParseDescriptorMode(mode, "descriptors.mode");
  assignment.Check();
  if (read_chunk_rows < 1) {
    throw std::invalid_argument("read_chunk_rows (--read-chunk-rows) must be >= 1, got " +
                                std::to_string(read_chunk_rows));
  }
}

void RunAverageDescriptors(const AverageDescriptorsInputs& inputs, const std::string& output_path,
                           const AverageDescriptorsOptions& options, const Progress& progress) {
  const std::string& scene_path = inputs.scene;
  const std::string& vocabulary_path = inputs.vocabulary;
  options.Check();
  const DescriptorMode mode = ParseDescriptorMode(options.mode);
  if (mode == DescriptorMode::kIntegerMeanPerWord && vocabulary_path.empty()) {
    throw std::invalid_argument(
        "descriptors.mode integer_mean_per_word needs a vocabulary (--vocabulary)");
  }
  Timer timer;
  const SceneDescriptorReader scene(scene_path);
  if (scene.num_points() == 0) {
    throw InputError("'" + scene_path + "': the scene has no points; nothing to average");
  }
  if (scene.num_observations() == 0) {
    throw InputError("'" + scene_path + "': the scene has no observations; nothing to average");
  }
  const std::vector<int64_t>& offsets = scene.offsets();
  const std::vector<PointChunk> chunks = SplitIntoPointChunks(offsets, options.read_chunk_rows);
  Report(progress, "reading " + std::to_string(scene.num_points()) + " points, " +
                       std::to_string(scene.num_observations()) + " observation descriptors in " +
                       std::to_string(chunks.size()) + " chunks");
  DescriptorsFile file;
  file.scene = scene.scene_name();
  PointDescriptors& out = file.descriptors;
  out.mode = mode;
  // The observations of chunk c, with offsets from 0.
  DescriptorMatrix observations;
  std::vector<int64_t> chunk_offsets;
  auto read_chunk = [&](const PointChunk& c) {
    const int64_t first = offsets[c.begin];
    scene.Read(first, offsets[c.end] - first, &observations);
    chunk_offsets.assign(offsets.begin() + c.begin, offsets.begin() + c.end + 1);
    for (int64_t& o : chunk_offsets) o -= first;
  };
  if (mode == DescriptorMode::kIntegerMean) {
    // One row per point with observations: the output is sized up front and
    // each chunk's means go straight to their rows.
    int64_t rows = 0;
    for (int64_t p = 0; p < scene.num_points(); ++p) rows += offsets[p + 1] > offsets[p] ? 1 : 0;
    Resize(scene.num_points(), rows, &out);
    int64_t row = 0;
    for (const PointChunk& c : chunks) {
      read_chunk(c);
      const PointDescriptors part =
          ComputeIntegerMeans(chunk_offsets, observations, options.threads);
      CopyPart(part, c.begin, row, &out);
      row += part.size();
    }
  } else {
    const Vocabulary vocabulary = ReadVocabulary(vocabulary_path);
    WordAssignerOptions assigner_options = options.assignment;
    assigner_options.threads = options.threads;
    const WordAssigner assigner(vocabulary.words, assigner_options);
    Report(progress, "assigning observations to " + std::to_string(vocabulary.size()) + " words");
    // Rows per point are known only once its observations have words: the
    // chunks' means are kept (a word's assignment does not depend on the
    // other descriptors assigned with it) and copied out at the end.
    std::vector<PointDescriptors> parts;
    int64_t rows = 0;
    for (const PointChunk& c : chunks) {
      read_chunk(c);
      const std::vector<int32_t> words = assigner.Assign(observations);
      parts.push_back(
          ComputeIntegerMeansPerWord(chunk_offsets, observations, words, options.threads));
      rows += parts.back().size();
    }
    Resize(scene.num_points(), rows, &out);
    int64_t row = 0;
    for (size_t i = 0; i < parts.size(); ++i) {
      CopyPart(parts[i], chunks[i].begin, row, &out);
      row += parts[i].size();
      parts[i] = PointDescriptors();
    }
    file.vocabulary_id = vocabulary.id;
    file.num_words = vocabulary.size();
  }
  Report(progress,
         "averaged into " + std::to_string(out.size()) + " descriptors (" + ToString(mode) + ")");
  WriteDescriptorsFile(output_path, file);
  Report(progress, "wrote " + output_path);
}

}  // namespace hybridmap
