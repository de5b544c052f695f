#include "hybridmap/stages/average_descriptors.h"

#include <stdexcept>

#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/descriptors_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {

void AverageDescriptorsOptions::Check() const {
  ParseDescriptorMode(mode, "descriptors.mode");
  assignment.Check();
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
  DescriptorsFile file;
  const SceneTracks tracks = ReadSceneDescriptors(scene_path, &file.scene);
  if (tracks.num_points() == 0) {
    throw InputError("'" + scene_path + "': the scene has no points; nothing to average");
  }
  if (tracks.descriptor.rows() == 0) {
    throw InputError("'" + scene_path + "': the scene has no observations; nothing to average");
  }
  Report(progress, "read " + std::to_string(tracks.num_points()) + " points, " +
                       std::to_string(tracks.descriptor.rows()) + " observation descriptors");
  if (mode == DescriptorMode::kIntegerMean) {
    file.descriptors = ComputeIntegerMeans(tracks.offsets, tracks.descriptor, options.threads);
  } else {
    const Vocabulary vocabulary = ReadVocabulary(vocabulary_path);
    WordAssignerOptions assigner_options = options.assignment;
    assigner_options.threads = options.threads;
    const WordAssigner assigner(vocabulary.words, assigner_options);
    Report(progress, "assigning observations to " + std::to_string(vocabulary.size()) + " words");
    const std::vector<int32_t> words = assigner.Assign(tracks.descriptor);
    file.descriptors =
        ComputeIntegerMeansPerWord(tracks.offsets, tracks.descriptor, words, options.threads);
    file.vocabulary_id = vocabulary.id;
    file.num_words = vocabulary.size();
  }
  Report(progress, "averaged into " + std::to_string(file.descriptors.size()) + " descriptors (" +
                       ToString(mode) + ")");
  WriteDescriptorsFile(output_path, file);
  Report(progress, "wrote " + output_path);
}

}  // namespace hybridmap
