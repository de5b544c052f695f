#include "hybridmap/stages/train_vocabulary.h"

#include <algorithm>
#include <numeric>
#include <random>
#include <stdexcept>

#include "hybridmap/io/hdf5.h"
#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/util/errors.h"
#include "hybridmap/util/random.h"

namespace hybridmap {

std::vector<char> SelectTrainingSample(int64_t total, int64_t count, uint64_t seed) {
  const int64_t M = std::min(total, count);
  std::vector<char> selected(static_cast<size_t>(total), M == total ? 1 : 0);
  if (M < total) {
    std::mt19937_64 rng(seed ^ 0x5A3D1EULL);
    int64_t needed = M;
    for (int64_t i = 0; i < total && needed > 0; ++i) {
      if (Uniform01(&rng) * static_cast<double>(total - i) < static_cast<double>(needed)) {
        selected[i] = 1;
        --needed;
      }
    }
  }
  return selected;
}

DescriptorMatrix SampleTrainingRows(const DescriptorMatrix& observations, int64_t max_descriptors,
                                    uint64_t seed) {
  if (max_descriptors < 1)
    throw std::invalid_argument("vocabulary.max_training_descriptors must be >= 1");
  const int64_t total = observations.rows();
  const std::vector<char> selected = SelectTrainingSample(total, max_descriptors, seed);
  DescriptorMatrix out(std::min(total, max_descriptors), kDescriptorDim);
  int64_t row = 0;
  for (int64_t o = 0; o < total; ++o) {
    if (selected[o]) out.row(row++) = observations.row(o);
  }
  return out;
}

DescriptorMatrix SampleTrainingDescriptors(const std::vector<std::string>& scene_paths,
                                           int64_t max_descriptors, uint64_t seed,
                                           std::vector<int64_t>* per_scene,
                                           std::vector<std::string>* scene_names,
                                           const Progress& progress, int64_t read_chunk_rows) {
  if (scene_paths.empty()) throw std::invalid_argument("no input scenes given");
  if (max_descriptors < 1)
    throw std::invalid_argument("vocabulary.max_training_descriptors must be >= 1");
  if (read_chunk_rows < 1) {
    throw std::invalid_argument("read_chunk_rows (--read-chunk-rows) must be >= 1, got " +
                                std::to_string(read_chunk_rows));
  }
  // Pass 1: counts (checks format and descriptor shape without loading).
  std::vector<int64_t> counts;
  for (const std::string& path : scene_paths) {
    const h5::File file = h5::File::Open(path);
    file.RequireFormatVersion(kSceneFormatVersion);
    const int64_t O = file.ReadIntAttribute("num_observations");
    file.RequireShape<uint8_t>("tracks/descriptor", {O, kDescriptorDim});
    counts.push_back(O);
  }
  const int64_t total = std::accumulate(counts.begin(), counts.end(), int64_t{0});
  if (total == 0) {
    std::string list;
    for (const std::string& p : scene_paths) list += (list.empty() ? "'" : ", '") + p + "'";
    throw InputError("no observation descriptors in " + list + ": the scenes are empty");
  }
  const int64_t M = std::min(total, max_descriptors);
  const std::vector<char> selected = SelectTrainingSample(total, M, seed);
  DescriptorMatrix out(M, kDescriptorDim);
  if (per_scene != nullptr) per_scene->clear();
  if (scene_names != nullptr) scene_names->clear();
  int64_t global = 0, row = 0;
  DescriptorMatrix block;
  for (size_t s = 0; s < scene_paths.size(); ++s) {
    const SceneDescriptorReader scene(scene_paths[s]);
    if (scene.num_observations() != counts[s]) {
      throw InputError("'" + scene_paths[s] + "' changed while it was read");
    }
    const char* flags = selected.data() + global;
    int64_t taken = 0;
    for (int64_t begin = 0; begin < counts[s]; begin += read_chunk_rows) {
      const int64_t end = std::min(counts[s], begin + read_chunk_rows);
      // The sampled rows of [begin, end) lie in [first, last].
      const char* first = std::find(flags + begin, flags + end, 1);
      if (first == flags + end) continue;
      int64_t last = end - 1;
      while (!flags[last]) --last;
      const int64_t first_row = first - flags;
      scene.Read(first_row, last + 1 - first_row, &block);
      for (int64_t o = first_row; o <= last; ++o) {
        if (!flags[o]) continue;
        out.row(row++) = block.row(o - first_row);
        ++taken;
      }
    }
    global += counts[s];
    if (per_scene != nullptr) per_scene->push_back(taken);
    const std::string& name = scene.scene_name();
    if (scene_names != nullptr) scene_names->push_back(name.empty() ? scene_paths[s] : name);
    Report(progress, "sampled " + std::to_string(taken) + " of " + std::to_string(counts[s]) +
                         " descriptors from '" + scene_paths[s] + "'");
  }
  return out;
}

int VocabularySizeForPoints(int64_t num_points, int64_t num_descriptors,
                            const TrainVocabularyOptions& options) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("vocabulary." + what); };
  if (options.points_per_word < 1) {
    fail("points_per_word must be >= 1, got " + std::to_string(options.points_per_word));
  }
  if (options.min_size < 1) fail("min_size must be >= 1, got " + std::to_string(options.min_size));
  if (options.max_size < options.min_size) {
    fail("max_size (" + std::to_string(options.max_size) + ") must be >= vocabulary.min_size (" +
         std::to_string(options.min_size) + ")");
  }
  const int64_t rule = (num_points + options.points_per_word / 2) / options.points_per_word;
  int64_t size = std::clamp<int64_t>(rule, options.min_size, options.max_size);
  size = std::min(size, std::min<int64_t>(num_descriptors, options.max_training_descriptors));
  return static_cast<int>(std::max<int64_t>(size, 1));
}

int64_t CountScenePoints(const std::vector<std::string>& scene_paths) {
  int64_t points = 0;
  for (const std::string& path : scene_paths) {
    const h5::File file = h5::File::Open(path);
    file.RequireFormatVersion(kSceneFormatVersion);
    points += file.ReadIntAttribute("num_points");
  }
  return points;
}

void RunTrainVocabulary(const TrainVocabularyInputs& inputs, const std::string& output_path,
                        const TrainVocabularyOptions& requested, const Progress& progress) {
  const std::vector<std::string>& scene_paths = inputs.scenes;
  TrainVocabularyOptions options = requested;
  if (options.size < 0) {
    throw std::invalid_argument("vocabulary.size must be >= 0 (0: the size rule), got " +
                                std::to_string(options.size));
  }
  if (options.size == 0) {
    // Fail before reading the scenes: every other option, and the rule's own.
    TrainVocabularyOptions probe = options;
    probe.size = 1;
    probe.Check();
    VocabularySizeForPoints(0, 1, options);
  } else {
    options.Check();
  }
  std::vector<int64_t> per_scene;
  std::vector<std::string> names;
  const DescriptorMatrix training =
      SampleTrainingDescriptors(scene_paths, options.max_training_descriptors, options.seed,
                                &per_scene, &names, progress, inputs.read_chunk_rows);
  if (options.size == 0) {
    const int64_t points = CountScenePoints(scene_paths);
    options.size = VocabularySizeForPoints(points, training.rows(), options);
    Report(progress, "size rule: " + std::to_string(points) + " points / " +
                         std::to_string(options.points_per_word) + " per word, clamped to [" +
                         std::to_string(options.min_size) + ", " +
                         std::to_string(options.max_size) + "] and the " +
                         std::to_string(training.rows()) +
                         " training descriptors: " + std::to_string(options.size) + " words");
    options.Check();
  }
  if (options.size > training.rows()) {
    std::string list;
    for (const std::string& p : scene_paths) list += (list.empty() ? "'" : ", '") + p + "'";
    throw InputError("vocabulary.size = " + std::to_string(options.size) +
                     " is larger than the number of training descriptors (" +
                     std::to_string(training.rows()) + " observations in " + list +
                     "); lower vocabulary.size or add scenes");
  }
  Report(progress, "training " + std::to_string(options.size) + " words on " +
                       std::to_string(training.rows()) + " descriptors");
  Vocabulary vocabulary = TrainVocabulary(training, options, progress);
  vocabulary.source_scenes = names;
  vocabulary.source_num_descriptors = per_scene;
  WriteVocabulary(output_path, vocabulary);
  Report(progress, "wrote " + output_path + " (id " + vocabulary.id + ")");
}

}  // namespace hybridmap
