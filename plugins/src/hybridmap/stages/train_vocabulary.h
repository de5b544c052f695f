// Stage train_vocabulary: scene.h5 files -> vocabulary.h5
// (schemas/vocabulary_h5.md). The tool plugins/tools/train_vocabulary.cc only
// parses arguments and calls RunTrainVocabulary.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/util/progress.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

// Uniform sample of at most `max_descriptors` observation descriptors from
// the scenes (all of them if there are fewer). `per_scene` receives how many
// came from each file. Only the sample is held: each scene is read in ranges
// of at most `read_chunk_rows` rows (SceneDescriptorReader), from the first
// to the last sampled row of each range, and the sampled rows are kept; the
// sample does not depend on read_chunk_rows. Throws InputError for
// unreadable/empty scenes.
DescriptorMatrix SampleTrainingDescriptors(const std::vector<std::string>& scene_paths,
                                           int64_t max_descriptors, uint64_t seed,
                                           std::vector<int64_t>* per_scene = nullptr,
                                           std::vector<std::string>* scene_names = nullptr,
                                           const Progress& progress = {},
                                           int64_t read_chunk_rows = kDefaultReadChunkRows);

// Selection sampling (Knuth, Algorithm S) of the training descriptors: flags
// of a uniform sample of min(count, total) of [0, total), without
// replacement, seeded. SampleTrainingDescriptors numbers the observations of
// all its scenes consecutively and takes the flagged ones.
std::vector<char> SelectTrainingSample(int64_t total, int64_t count, uint64_t seed);

// The sample SampleTrainingDescriptors draws from a single scene, from
// observation descriptors in memory (benchmarks on generated scenes).
DescriptorMatrix SampleTrainingRows(const DescriptorMatrix& observations, int64_t max_descriptors,
                                    uint64_t seed);

// The size rule of vocabulary.size 0: round(num_points / points_per_word)
// clamped to [min_size, max_size] and to the training descriptors. Why: the
// words must be specific enough that a query feature's word holds few
// compressed points of a scene (multi-matches stay verifiable: about
// points_per_word scene points per word when the vocabulary is trained on the
// scenes it serves), and few enough that the vocabulary (128 B a word plus its
// tree, counted in eval.json device_bytes) stays small next to compressed
// maps of a few percent. Measured on the shared scenes: README "Vocabulary
// policy". Throws std::invalid_argument for a rule parameter < 1 or
// min_size > max_size.
int VocabularySizeForPoints(int64_t num_points, int64_t num_descriptors,
                            const TrainVocabularyOptions& options);

// 3D points of the scenes (their num_points attributes).
int64_t CountScenePoints(const std::vector<std::string>& scene_paths);

// Names (the `scene` attribute, or the path when there is none) and
// observation counts of scene.h5 files, checking their format and descriptor
// dataset without reading descriptors. Throws InputError.
struct SceneObservationCounts {
  std::vector<std::string> names;
  std::vector<int64_t> observations;
};
SceneObservationCounts CountSceneObservations(const std::vector<std::string>& scene_paths);

// The training options as asked for (before the size rule resolves size 0),
// as one canonical text; threads are left out (they do not change the
// result). Recorded in vocabulary.h5 (`training_request`).
std::string TrainingRequest(const TrainVocabularyOptions& options);

// Why `previous` must be retrained for scenes that now have `now` (with the
// options `request`, TrainingRequest), or "" when it can be kept: it was
// trained with the same request on the same scenes (by name, in order),
// no scene has fewer observations than then, and all of them together grew
// by less than `retrain_growth` (a fraction of the observations then; 0:
// never kept). Why keep it: training samples at most max_training_descriptors
// of the observations, so photos adding a few percent change the sample
// little, while a retrained vocabulary changes every word id, so every map
// that uses it is rebuilt and every device holding it downloads it again.
std::string RetrainReason(const Vocabulary& previous, const std::string& request,
                          const SceneObservationCounts& now, double retrain_growth);

struct TrainVocabularyInputs {
  std::vector<std::string> scenes;  // scene.h5 files to sample from
  // Observation descriptors read at once while sampling (CLI
  // --read-chunk-rows): how the scenes are read, not what is trained (the
  // vocabulary does not depend on it); memory does. Must be >= 1.
  int64_t read_chunk_rows = kDefaultReadChunkRows;
  // Where the stage keeps a copy of the vocabulary it writes (CLI
  // --previous; "" : none). When the file exists and RetrainReason finds
  // nothing, it is copied to the output instead of training; otherwise the
  // new vocabulary is trained and copied there. An unreadable file is
  // reported and replaced, never an error: it is only a cache.
  std::string previous = "";
  // config vocabulary.retrain_growth (RetrainReason), >= 0.
  double retrain_growth = 0.1;
};

// The stage: keep the previous vocabulary (above), or sample, resolve the
// size (size 0: VocabularySizeForPoints), train (retrieval/vocabulary.h),
// write vocabulary.h5 atomically to `output` (and to inputs.previous).
void RunTrainVocabulary(const TrainVocabularyInputs& inputs, const std::string& output,
                        const TrainVocabularyOptions& options, const Progress& progress = {});

}  // namespace hybridmap
