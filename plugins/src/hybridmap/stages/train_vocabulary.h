// Stage train_vocabulary: scene.h5 files -> vocabulary.h5
// (schemas/vocabulary_h5.md). The tool plugins/tools/train_vocabulary.cc only
// parses arguments and calls RunTrainVocabulary.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/util/progress.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

// Uniform sample of at most `max_descriptors` observation descriptors from
// the scenes (all of them if there are fewer). `per_scene` receives how many
// came from each file. Throws InputError for unreadable/empty scenes.
DescriptorMatrix SampleTrainingDescriptors(const std::vector<std::string>& scene_paths,
                                           int64_t max_descriptors, uint64_t seed,
                                           std::vector<int64_t>* per_scene = nullptr,
                                           std::vector<std::string>* scene_names = nullptr,
                                           const Progress& progress = {});

struct TrainVocabularyInputs {
  std::vector<std::string> scenes;  // scene.h5 files to sample from
};

// The stage: sample, train (retrieval/vocabulary.h), write vocabulary.h5
// atomically to `output`.
void RunTrainVocabulary(const TrainVocabularyInputs& inputs, const std::string& output,
                        const TrainVocabularyOptions& options, const Progress& progress = {});

}  // namespace hybridmap
