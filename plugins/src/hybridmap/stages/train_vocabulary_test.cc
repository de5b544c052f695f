// Stage train_vocabulary reading only its sample (read_chunk_rows): the same
// rows, hence the same vocabulary, as sampling from all observations in
// memory, for every chunk size; bad input still names the file. Keeping the
// previous vocabulary (inputs.previous, retrain_growth): only for the same
// request and scenes grown by less than the fraction.
#include "hybridmap/stages/train_vocabulary.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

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

std::string FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// What RunTrainVocabulary reported, joined.
struct Messages {
  std::string text;
  Progress progress() {
    return [this](const std::string& m) { text += m + "\n"; };
  }
};

TEST(RetrainReason, KeepsOnlyTheSameRequestOnTheSameScenesGrownLessThanTheFraction) {
  TrainVocabularyOptions options;
  const std::string request = TrainingRequest(options);
  Vocabulary previous;
  previous.training_request = request;
  previous.source_scenes = {"a", "b"};
  previous.source_num_observations = {1000, 3000};
  const SceneObservationCounts same{{"a", "b"}, {1000, 3000}};
  EXPECT_EQ(RetrainReason(previous, request, same, 0.1), "");
  // 399 of 4000 more (9.975%) is kept, 400 (10%) is not.
  EXPECT_EQ(RetrainReason(previous, request, {{"a", "b"}, {1399, 3000}}, 0.1), "");
  EXPECT_NE(RetrainReason(previous, request, {{"a", "b"}, {1400, 3000}}, 0.1)
                .find("grew by 10.0% since it was trained (4000 -> 4400)"),
            std::string::npos);
  EXPECT_NE(RetrainReason(previous, request, same, 0).find("retrain_growth is 0"),
            std::string::npos);
  // A scene that lost observations (rebuilt), another scene set, other options.
  EXPECT_NE(RetrainReason(previous, request, {{"a", "b"}, {999, 3100}}, 0.1)
                .find("scene 'a' has 999 observations, fewer than the 1000"),
            std::string::npos);
  EXPECT_NE(RetrainReason(previous, request, {{"a", "c"}, {1000, 3000}}, 0.1)
                .find("the scenes now are 'a', 'c'"),
            std::string::npos);
  EXPECT_NE(RetrainReason(previous, request, {{"a"}, {1000}}, 0.1).find("trained on 'a', 'b'"),
            std::string::npos);
  TrainVocabularyOptions other = options;
  other.seed = 3;
  EXPECT_NE(RetrainReason(previous, TrainingRequest(other), same, 0.1).find("other options"),
            std::string::npos);
  other = options;
  other.threads = 8;  // not part of the request: the result does not depend on it
  EXPECT_EQ(RetrainReason(previous, TrainingRequest(other), same, 0.1), "");
  Vocabulary old_file = previous;  // written before the record existed
  old_file.training_request.clear();
  old_file.source_num_observations.clear();
  EXPECT_NE(RetrainReason(old_file, request, same, 0.1).find("older train_vocabulary"),
            std::string::npos);
}

TEST_F(TrainVocabularyChunks, KeepsThePreviousVocabularyWhileTheScenesGrewLittle) {
  TrainVocabularyOptions options;
  options.size = 30;
  options.iterations = 3;
  options.max_training_descriptors = 2000;
  TrainVocabularyInputs inputs{{scenes_[0]}};
  inputs.previous = dir_.File("vocabulary.previous.h5");
  const std::string out = dir_.File("vocabulary.h5");

  Messages first;
  RunTrainVocabulary(inputs, out, options, first.progress());
  EXPECT_NE(first.text.find("training 30 words"), std::string::npos) << first.text;
  ASSERT_TRUE(std::filesystem::exists(inputs.previous));
  EXPECT_EQ(FileBytes(inputs.previous), FileBytes(out));
  const Vocabulary trained = ReadVocabulary(out);
  EXPECT_EQ(trained.training_request, TrainingRequest(options));
  EXPECT_EQ(trained.source_num_observations, CountSceneObservations({scenes_[0]}).observations);

  // The same scene again (Snakemake removed the output): kept, byte for byte.
  std::filesystem::remove(out);
  Messages again;
  RunTrainVocabulary(inputs, out, options, again.progress());
  EXPECT_NE(again.text.find("kept the vocabulary"), std::string::npos) << again.text;
  EXPECT_EQ(again.text.find("training 30 words"), std::string::npos) << again.text;
  EXPECT_EQ(FileBytes(out), FileBytes(inputs.previous));

  // The scene grown by a few observations (same name): kept; grown by more
  // than the fraction: trained again, on the grown scene.
  const SceneTracks tracks = ReadSceneDescriptors(scenes_[0]);
  const int64_t observations = tracks.descriptor.rows();
  SyntheticSceneOptions grown_options = testing::TinySceneOptions(440, 12);
  grown_options.seed = 11;
  WriteScene(scenes_[0], GenerateSyntheticScene(grown_options));
  const int64_t grown = CountSceneObservations({scenes_[0]}).observations[0];
  const double growth = static_cast<double>(grown - observations) / observations;
  ASSERT_GT(growth, 0.02);
  ASSERT_LT(growth, 0.2);
  inputs.retrain_growth = 0.25;
  Messages small;
  RunTrainVocabulary(inputs, out, options, small.progress());
  EXPECT_NE(small.text.find("kept the vocabulary"), std::string::npos) << small.text;
  EXPECT_EQ(ReadVocabulary(out).id, trained.id);
  inputs.retrain_growth = growth / 2;
  Messages large;
  RunTrainVocabulary(inputs, out, options, large.progress());
  EXPECT_NE(large.text.find("training a new vocabulary instead of keeping"), std::string::npos)
      << large.text;
  EXPECT_NE(large.text.find("training 30 words"), std::string::npos) << large.text;
  const Vocabulary retrained = ReadVocabulary(out);
  EXPECT_EQ(retrained.source_num_observations, std::vector<int64_t>{grown});
  EXPECT_EQ(ReadVocabulary(inputs.previous).id, retrained.id);

  // Other options: trained again. An unreadable copy: reported, replaced.
  options.seed = 5;
  Messages reseeded;
  RunTrainVocabulary(inputs, out, options, reseeded.progress());
  EXPECT_NE(reseeded.text.find("other options"), std::string::npos) << reseeded.text;
  testing::TruncateFile(inputs.previous, 0.5);
  Messages truncated;
  RunTrainVocabulary(inputs, out, options, truncated.progress());
  EXPECT_NE(truncated.text.find("cannot be read"), std::string::npos) << truncated.text;
  EXPECT_EQ(FileBytes(inputs.previous), FileBytes(out));
  EXPECT_EQ(ReadVocabulary(out).id, ReadVocabulary(inputs.previous).id);

  inputs.retrain_growth = -1;
  ExpectThrowWith<std::invalid_argument>([&] { RunTrainVocabulary(inputs, out, options); },
                                         {"vocabulary.retrain_growth", ">= 0"});
}

}  // namespace
}  // namespace hybridmap
