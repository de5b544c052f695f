// Stage train_vocabulary reading only its sample (read_chunk_rows): the same
// rows, hence the same vocabulary, as sampling from all observations in
// memory, for every chunk size; bad input still names the file.
#include "hybridmap/stages/train_vocabulary.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

using testing::ExpectThrowWith;
using testing::TempDir;

class TrainVocabularyChunks : public ::testing::Test {
 protected:
  void SetUp() override {
    for (int s = 0; s < 2; ++s) {
      SyntheticSceneOptions o = testing::TinySceneOptions(400 + 200 * s, 12);
      o.seed = 11 + s;
      scenes_.push_back(dir_.File("scene" + std::to_string(s) + ".h5"));
      WriteScene(scenes_.back(), GenerateSyntheticScene(o));
      const SceneTracks tracks = ReadSceneDescriptors(scenes_.back());
      all_.conservativeResize(all_.rows() + tracks.descriptor.rows(), kDescriptorDim);
      all_.bottomRows(tracks.descriptor.rows()) = tracks.descriptor;
    }
  }
  TempDir dir_;
  std::vector<std::string> scenes_;
  DescriptorMatrix all_;  // both scenes' observations, in order
};

TEST_F(TrainVocabularyChunks, SampleIsTheSameRowsForEveryChunkSize) {
  const int64_t O = all_.rows();
  ASSERT_GT(O, 3000);
  // A sparse sample (some chunks hold no sampled row), a dense one, all rows.
  for (int64_t max_descriptors : {int64_t{37}, int64_t{1000}, O + 5}) {
    // The non-streaming sample: every observation in memory.
    const DescriptorMatrix expected = SampleTrainingRows(all_, max_descriptors, 9);
    for (int64_t rows : {int64_t{1}, int64_t{3}, int64_t{256}, O - 1, kDefaultReadChunkRows}) {
      SCOPED_TRACE("max " + std::to_string(max_descriptors) + ", read_chunk_rows " +
                   std::to_string(rows));
      std::vector<int64_t> per_scene;
      const DescriptorMatrix sample =
          SampleTrainingDescriptors(scenes_, max_descriptors, 9, &per_scene, nullptr, {}, rows);
      EXPECT_TRUE(sample == expected);
      ASSERT_EQ(per_scene.size(), 2u);
      EXPECT_EQ(per_scene[0] + per_scene[1], std::min(O, max_descriptors));
    }
  }
}

TEST_F(TrainVocabularyChunks, VocabularyDoesNotDependOnTheChunks) {
  TrainVocabularyOptions options;
  options.size = 30;
  options.iterations = 3;
  options.max_training_descriptors = 2000;
  RunTrainVocabulary({scenes_}, dir_.File("whole.h5"), options);
  RunTrainVocabulary({scenes_, 7}, dir_.File("chunked.h5"), options);
  const Vocabulary whole = ReadVocabulary(dir_.File("whole.h5"));
  const Vocabulary chunked = ReadVocabulary(dir_.File("chunked.h5"));
  EXPECT_EQ(chunked.id, whole.id);
  EXPECT_TRUE(chunked.words == whole.words);
  EXPECT_EQ(chunked.training_count, whole.training_count);
  EXPECT_EQ(chunked.source_num_descriptors, whole.source_num_descriptors);
  EXPECT_EQ(chunked.source_scenes, whole.source_scenes);
}

TEST_F(TrainVocabularyChunks, BadInputNamesTheFileAndLeavesNoOutput) {
  const std::string out = dir_.File("vocabulary.h5");
  TrainVocabularyOptions options;
  options.size = 30;
  options.iterations = 2;
  ExpectThrowWith<std::invalid_argument>(
      [&] {
        RunTrainVocabulary({scenes_, 0}, out, options);
      },
      {"read_chunk_rows", ">= 1"});
  // The second scene truncated: the descriptors are the last dataset
  // written, so the sampled rows read past the end; the message names it.
  testing::TruncateFile(scenes_[1], 0.8);
  ExpectThrowWith<InputError>(
      [&] {
        RunTrainVocabulary({scenes_, 100}, out, options);
      },
      {scenes_[1]});
  EXPECT_FALSE(std::filesystem::exists(out));
  EXPECT_EQ(dir_.NumEntries(), 2);
}

}  // namespace
}  // namespace hybridmap
