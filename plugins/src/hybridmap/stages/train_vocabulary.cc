#include "hybridmap/stages/train_vocabulary.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <numeric>
#include <optional>
#include <random>
#include <stdexcept>

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"
#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/util/errors.h"
#include "hybridmap/util/random.h"

namespace hybridmap {
namespace {

std::string Percent(double fraction) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f%%", 100.0 * fraction);
  return buf;
}

std::string QuotedList(const std::vector<std::string>& names) {
  std::string list;
  for (const std::string& n : names) list += (list.empty() ? "'" : ", '") + n + "'";
  return list;
}

// Observations of all scenes when `previous` was trained and now.
struct ObservationGrowth {
  int64_t then = 0;
  int64_t now = 0;
  double fraction() const { return then > 0 ? static_cast<double>(now - then) / then : 1.0; }
  std::string Describe() const {
    return "the observations grew by " + Percent(fraction()) + " since it was trained (" +
           std::to_string(then) + " -> " + std::to_string(now) + ")";
  }
};

ObservationGrowth GrowthSince(const Vocabulary& previous, const SceneObservationCounts& now) {
  const auto sum = [](const std::vector<int64_t>& v) {
    return std::accumulate(v.begin(), v.end(), int64_t{0});
  };
  return {sum(previous.source_num_observations), sum(now.observations)};
}

// The vocabulary at `path` if it exists and RetrainReason finds nothing;
// otherwise nothing, and the reason is reported.
std::optional<Vocabulary> KeepableVocabulary(const std::string& path, const std::string& request,
                                             const SceneObservationCounts& now,
                                             double retrain_growth, const Progress& progress) {
  if (path.empty() || !std::filesystem::exists(path)) return std::nullopt;
  std::string reason;
  try {
    Vocabulary previous = ReadVocabulary(path);
    reason = RetrainReason(previous, request, now, retrain_growth);
    if (reason.empty()) return previous;
  } catch (const std::exception& error) {  // a cache: report it and train a new one
    reason = std::string("it cannot be read: ") + error.what();
  }
  Report(progress, "training a new vocabulary instead of keeping '" + path + "': " + reason);
  return std::nullopt;
}

}  // namespace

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
  const SceneObservationCounts scenes = CountSceneObservations(scene_paths);
  const std::vector<int64_t>& counts = scenes.observations;
  const int64_t total = std::accumulate(counts.begin(), counts.end(), int64_t{0});
  if (total == 0) {
    throw InputError("no observation descriptors in " + QuotedList(scene_paths) +
                     ": the scenes are empty");
  }
  const int64_t M = std::min(total, max_descriptors);
  const std::vector<char> selected = SelectTrainingSample(total, M, seed);
  DescriptorMatrix out(M, kDescriptorDim);
  if (per_scene != nullptr) per_scene->clear();
  if (scene_names != nullptr) *scene_names = scenes.names;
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

SceneObservationCounts CountSceneObservations(const std::vector<std::string>& scene_paths) {
  SceneObservationCounts counts;
  for (const std::string& path : scene_paths) {
    const h5::File file = h5::File::Open(path);
    file.RequireFormatVersion(kSceneFormatVersion);
    const int64_t O = file.ReadIntAttribute("num_observations");
    file.RequireShape<uint8_t>("tracks/descriptor", {O, kDescriptorDim});
    const std::string name = file.HasAttribute("scene") ? file.ReadStringAttribute("scene") : "";
    counts.names.push_back(name.empty() ? path : name);
    counts.observations.push_back(O);
  }
  return counts;
}

std::string TrainingRequest(const TrainVocabularyOptions& o) {
  return "size=" + std::to_string(o.size) +
         " points_per_word=" + std::to_string(o.points_per_word) +
         " min_size=" + std::to_string(o.min_size) + " max_size=" + std::to_string(o.max_size) +
         " max_training_descriptors=" + std::to_string(o.max_training_descriptors) +
         " iterations=" + std::to_string(o.iterations) + " init=" + o.init +
         " seed=" + std::to_string(o.seed) + " trees=" + std::to_string(o.trees) +
         " training_checks=" + std::to_string(o.training_checks) +
         " tree_branching=" + std::to_string(o.tree_branching) +
         " tree_levels=" + std::to_string(o.tree_levels);
}

std::string RetrainReason(const Vocabulary& previous, const std::string& request,
                          const SceneObservationCounts& now, double retrain_growth) {
  if (!(retrain_growth > 0)) return "vocabulary.retrain_growth is 0";
  if (previous.training_request.empty() || previous.source_num_observations.empty()) {
    return "it does not record what it was trained on (written by an older train_vocabulary)";
  }
  if (previous.training_request != request) {
    return "it was trained with other options (" + previous.training_request + ")";
  }
  if (previous.source_scenes != now.names) {
    return "it was trained on " + QuotedList(previous.source_scenes) + ", the scenes now are " +
           QuotedList(now.names);
  }
  for (size_t s = 0; s < now.names.size(); ++s) {
    const int64_t then = previous.source_num_observations[s];
    if (now.observations[s] < then) {
      return "scene '" + now.names[s] + "' has " + std::to_string(now.observations[s]) +
             " observations, fewer than the " + std::to_string(then) + " it was trained on";
    }
  }
  const ObservationGrowth growth = GrowthSince(previous, now);
  if (growth.fraction() >= retrain_growth) {
    return growth.Describe() + ", vocabulary.retrain_growth is " + Percent(retrain_growth);
  }
  return "";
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
  if (!(inputs.retrain_growth >= 0)) {
    throw std::invalid_argument("vocabulary.retrain_growth must be >= 0, got " +
                                std::to_string(inputs.retrain_growth));
  }
  const std::string request = TrainingRequest(requested);
  const SceneObservationCounts now = CountSceneObservations(scene_paths);
  if (const std::optional<Vocabulary> kept =
          KeepableVocabulary(inputs.previous, request, now, inputs.retrain_growth, progress)) {
    CopyFileAtomically(inputs.previous, output_path);
    Report(progress, "kept the vocabulary '" + inputs.previous + "' (id " + kept->id + ", " +
                         std::to_string(kept->size()) + " words): " +
                         GrowthSince(*kept, now).Describe() + ", below vocabulary.retrain_growth " +
                         Percent(inputs.retrain_growth) + "; wrote " + output_path);
    return;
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
    throw InputError("vocabulary.size = " + std::to_string(options.size) +
                     " is larger than the number of training descriptors (" +
                     std::to_string(training.rows()) + " observations in " +
                     QuotedList(scene_paths) + "); lower vocabulary.size or add scenes");
  }
  Report(progress, "training " + std::to_string(options.size) + " words on " +
                       std::to_string(training.rows()) + " descriptors");
  Vocabulary vocabulary = TrainVocabulary(training, options, progress);
  vocabulary.source_scenes = names;
  vocabulary.source_num_descriptors = per_scene;
  vocabulary.source_num_observations = now.observations;
  vocabulary.training_request = request;
  WriteVocabulary(output_path, vocabulary);
  Report(progress, "wrote " + output_path + " (id " + vocabulary.id + ")");
  if (!inputs.previous.empty()) {
    CopyFileAtomically(output_path, inputs.previous);
    Report(progress, "kept a copy as '" + inputs.previous + "' for later runs");
  }
}

}  // namespace hybridmap
