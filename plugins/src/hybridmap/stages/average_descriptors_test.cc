// Stage average_descriptors reading the scene in chunks of whole points
// (read_chunk_rows): the output equals the means over all observations read
// at once, for every chunk size, and bad input still names the file.
#include "hybridmap/stages/average_descriptors.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <limits>

#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/descriptors_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/stages/train_vocabulary.h"
#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

using testing::ExpectThrowWith;
using testing::TempDir;

void ExpectSameFile(const DescriptorsFile& a, const DescriptorsFile& b) {
  EXPECT_EQ(a.scene, b.scene);
  EXPECT_EQ(a.vocabulary_id, b.vocabulary_id);
  EXPECT_EQ(a.num_words, b.num_words);
  EXPECT_EQ(a.descriptors.mode, b.descriptors.mode);
  EXPECT_EQ(a.descriptors.offsets, b.descriptors.offsets);
  EXPECT_TRUE(a.descriptors.descriptor == b.descriptors.descriptor);
  EXPECT_EQ(a.descriptors.point_index, b.descriptors.point_index);
  EXPECT_EQ(a.descriptors.num_observations, b.descriptors.num_observations);
  EXPECT_EQ(a.descriptors.word, b.descriptors.word);
}

class AverageDescriptorsChunks : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_ = dir_.File("scene.h5");
    WriteScene(scene_, GenerateSyntheticScene(testing::TinySceneOptions(600, 16)));
    tracks_ = ReadSceneDescriptors(scene_, &name_);
    ASSERT_GT(tracks_.descriptor.rows(), 2000);  // many chunks at the sizes below
  }
  // The non-streaming result: every observation in memory at once.
  DescriptorsFile WholeSceneMeans() const {
    DescriptorsFile expected;
    expected.scene = name_;
    expected.descriptors = ComputeIntegerMeans(tracks_.offsets, tracks_.descriptor);
    return expected;
  }
  DescriptorsFile Run(int64_t chunk_rows, AverageDescriptorsOptions options = {}) {
    options.read_chunk_rows = chunk_rows;
    const std::string out = dir_.File("descriptors_" + std::to_string(chunk_rows) + ".h5");
    RunAverageDescriptors({scene_, vocabulary_}, out, options);
    return ReadDescriptorsFile(out);
  }
  int64_t LongestTrack() const {
    int64_t longest = 0;
    for (size_t p = 1; p < tracks_.offsets.size(); ++p) {
      longest = std::max(longest, tracks_.offsets[p] - tracks_.offsets[p - 1]);
    }
    return longest;
  }
  TempDir dir_;
  std::string scene_, vocabulary_, name_;
  SceneTracks tracks_;
};

TEST_F(AverageDescriptorsChunks, EveryChunkSizeGivesTheWholeSceneMeans) {
  const DescriptorsFile expected = WholeSceneMeans();
  // 1: a chunk per point (every track is longer); 2, 7, 333: tracks cross
  // the nominal boundaries; the longest track: exactly one fits; the
  // default: one chunk.
  const int64_t O = tracks_.descriptor.rows();
  for (int64_t rows : {int64_t{1}, int64_t{2}, int64_t{7}, int64_t{333}, LongestTrack(), O - 1, O,
                       kDefaultReadChunkRows}) {
    SCOPED_TRACE("read_chunk_rows " + std::to_string(rows));
    ExpectSameFile(Run(rows), expected);
  }
}

TEST_F(AverageDescriptorsChunks, PointsWithoutObservationsAtChunkEdges) {
  // Points 0, 1 and the last one lose their observations to their neighbours
  // (tracks/offsets stays valid: non-decreasing, 0 .. O).
  std::vector<int64_t> offsets = tracks_.offsets;
  const size_t P = offsets.size() - 1;
  offsets[1] = offsets[2] = 0;
  offsets[P - 1] = offsets[P];
  testing::ReplaceDataset<int64_t>(scene_, "tracks/offsets", {static_cast<int64_t>(P + 1)},
                                   offsets);
  tracks_.offsets = offsets;
  const DescriptorsFile expected = WholeSceneMeans();
  ASSERT_EQ(expected.descriptors.size(), static_cast<int64_t>(P) - 3);
  for (int64_t rows : {int64_t{1}, int64_t{5}, int64_t{64}}) {
    SCOPED_TRACE("read_chunk_rows " + std::to_string(rows));
    ExpectSameFile(Run(rows), expected);
  }
}

TEST_F(AverageDescriptorsChunks, PerWordMeansDoNotDependOnTheChunks) {
  vocabulary_ = dir_.File("vocabulary.h5");
  TrainVocabularyOptions vo;
  vo.size = 50;
  vo.iterations = 3;
  RunTrainVocabulary({{scene_}}, vocabulary_, vo);
  AverageDescriptorsOptions options;
  options.mode = "integer_mean_per_word";
  const Vocabulary vocabulary = ReadVocabulary(vocabulary_);
  const std::vector<int32_t> words =
      WordAssigner(vocabulary.words, options.assignment).Assign(tracks_.descriptor);
  DescriptorsFile expected;
  expected.scene = name_;
  expected.vocabulary_id = vocabulary.id;
  expected.num_words = vocabulary.size();
  expected.descriptors = ComputeIntegerMeansPerWord(tracks_.offsets, tracks_.descriptor, words);
  ASSERT_GT(expected.descriptors.size(), static_cast<int64_t>(tracks_.offsets.size()));
  for (int64_t rows : {int64_t{1}, int64_t{7}, int64_t{500}, kDefaultReadChunkRows}) {
    SCOPED_TRACE("read_chunk_rows " + std::to_string(rows));
    ExpectSameFile(Run(rows, options), expected);
  }
}

TEST_F(AverageDescriptorsChunks, BadInputNamesTheFileAndLeavesNoOutput) {
  const std::string out = dir_.File("descriptors.h5");
  AverageDescriptorsOptions options;
  options.read_chunk_rows = 0;
  ExpectThrowWith<std::invalid_argument>(
      [&] {
        RunAverageDescriptors({scene_, ""}, out, options);
      },
      {"read_chunk_rows", ">= 1"});
  options.read_chunk_rows = 100;
  // Descriptor rows of the wrong width: refused when the scene is opened.
  std::filesystem::copy_file(scene_, dir_.File("narrow.h5"));
  const int64_t O = tracks_.descriptor.rows();
  testing::ReplaceDataset<uint8_t>(dir_.File("narrow.h5"), "tracks/descriptor", {O, 64},
                                   std::vector<uint8_t>(O * 64, 1));
  ExpectThrowWith<InputError>(
      [&] {
        RunAverageDescriptors({dir_.File("narrow.h5"), ""}, out, options);
      },
      {dir_.File("narrow.h5"), "tracks/descriptor", "expected [" + std::to_string(O) + ", 128]"});
  // Truncated: the descriptors are the last dataset written, so a chunk read
  // past the end fails; the message names the file.
  testing::TruncateFile(scene_, 0.7);
  ExpectThrowWith<InputError>([&] { RunAverageDescriptors({scene_, ""}, out, options); }, {scene_});
  EXPECT_FALSE(std::filesystem::exists(out));
  EXPECT_EQ(dir_.NumEntries(), 2);  // scene.h5, narrow.h5: no temp file left
}

}  // namespace
}  // namespace hybridmap
