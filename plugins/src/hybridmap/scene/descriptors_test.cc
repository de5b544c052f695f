#include "hybridmap/scene/descriptors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/descriptors_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/stages/average_descriptors.h"
#include "hybridmap/stages/train_vocabulary.h"
#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

using testing::ExpectThrowWith;
using testing::TempDir;

TEST(IntegerMean, RoundsHalfUpExactly) {
  // mean 1.5 -> 2, 2.5 -> 3, 254.5 -> 255, 0.5 -> 1
  DescriptorMatrix m(2, kDescriptorDim);
  m.setZero();
  m(0, 0) = 1, m(1, 0) = 2;
  m(0, 1) = 2, m(1, 1) = 3;
  m(0, 2) = 254, m(1, 2) = 255;
  m(0, 3) = 0, m(1, 3) = 1;
  m(0, 4) = 255, m(1, 4) = 255;
  const std::vector<int64_t> offsets = {0, 2};
  const PointDescriptors d = ComputeIntegerMeans(offsets, m);
  ASSERT_EQ(d.size(), 1);
  EXPECT_EQ(d.descriptor(0, 0), 2);
  EXPECT_EQ(d.descriptor(0, 1), 3);
  EXPECT_EQ(d.descriptor(0, 2), 255);
  EXPECT_EQ(d.descriptor(0, 3), 1);
  EXPECT_EQ(d.descriptor(0, 4), 255);
  EXPECT_EQ(d.descriptor(0, 5), 0);
  EXPECT_EQ(d.num_observations[0], 2);
  EXPECT_EQ(d.word[0], -1);
}

TEST(IntegerMean, ThirdsAndLargeCounts) {
  // Three observations: 1/3 -> 0, 2/3 -> 1, 4/3 -> 1, 5/3 -> 2.
  DescriptorMatrix m(3, kDescriptorDim);
  m.setZero();
  m(0, 0) = 1;                            // 1/3
  m(0, 1) = 1, m(1, 1) = 1;               // 2/3
  m(0, 2) = 2, m(1, 2) = 1, m(2, 2) = 1;  // 4/3
  m(0, 3) = 2, m(1, 3) = 2, m(2, 3) = 1;  // 5/3
  const PointDescriptors d = ComputeIntegerMeans({0, 3}, m);
  EXPECT_EQ(d.descriptor(0, 0), 0);
  EXPECT_EQ(d.descriptor(0, 1), 1);
  EXPECT_EQ(d.descriptor(0, 2), 1);
  EXPECT_EQ(d.descriptor(0, 3), 2);

  // 1001 observations of 255 and 1000 of 0: mean 127.56 -> 128; no overflow.
  DescriptorMatrix big(2001, kDescriptorDim);
  big.topRows(1001).setConstant(255);
  big.bottomRows(1000).setZero();
  const PointDescriptors b = ComputeIntegerMeans({0, 2001}, big);
  EXPECT_EQ(b.descriptor(0, 7), 128);
}

TEST(IntegerMean, MatchesLroundOnRandomData) {
  const Scene scene = GenerateSyntheticScene(testing::TinySceneOptions(200, 10));
  const PointDescriptors d = ComputeIntegerMeans(scene.tracks.offsets, scene.tracks.descriptor, 2);
  ASSERT_EQ(d.size(), scene.points.size());
  for (int64_t p = 0; p < d.size(); ++p) {
    for (int k = 0; k < kDescriptorDim; ++k) {
      int64_t sum = 0;
      const int64_t n = scene.tracks.offsets[p + 1] - scene.tracks.offsets[p];
      for (int64_t o = scene.tracks.offsets[p]; o < scene.tracks.offsets[p + 1]; ++o) {
        sum += scene.tracks.descriptor(o, k);
      }
      // m = floor(sum / n + 1/2)  <=>  2*sum - n < 2*m*n <= 2*sum + n.
      const int64_t m = d.descriptor(p, k);
      EXPECT_LT(2 * sum - n, 2 * m * n);
      EXPECT_LE(2 * m * n, 2 * sum + n);
      EXPECT_EQ(m, std::lround(static_cast<double>(sum) / n));
    }
  }
}

TEST(IntegerMean, PointsWithoutObservationsGetNoRow) {
  DescriptorMatrix m(2, kDescriptorDim);
  m.setConstant(4);
  const PointDescriptors d = ComputeIntegerMeans({0, 1, 1, 2}, m);
  EXPECT_EQ(d.num_points(), 3);
  EXPECT_EQ(d.size(), 2);
  EXPECT_EQ(d.offsets, (std::vector<int64_t>{0, 1, 1, 2}));
  EXPECT_EQ(d.point_index, (std::vector<int32_t>{0, 2}));
}

TEST(IntegerMeanPerWord, OneMeanPerDistinctWord) {
  // Point 0: observations in words 5, 2, 5, 2, 9 -> rows for words 2, 5, 9.
  // Point 1: both in word 3 -> one row.
  DescriptorMatrix m(7, kDescriptorDim);
  const int values[7] = {10, 20, 11, 21, 30, 40, 41};
  for (int r = 0; r < 7; ++r) m.row(r).setConstant(static_cast<uint8_t>(values[r]));
  const std::vector<int32_t> words = {5, 2, 5, 2, 9, 3, 3};
  const PointDescriptors d = ComputeIntegerMeansPerWord({0, 5, 7}, m, words);
  ASSERT_EQ(d.size(), 4);
  EXPECT_EQ(d.offsets, (std::vector<int64_t>{0, 3, 4}));
  EXPECT_EQ(d.word, (std::vector<int32_t>{2, 5, 9, 3}));
  EXPECT_EQ(d.num_observations, (std::vector<int32_t>{2, 2, 1, 2}));
  EXPECT_EQ(d.point_index, (std::vector<int32_t>{0, 0, 0, 1}));
  EXPECT_EQ(d.descriptor(0, 0), 21);  // (20 + 21) / 2 = 20.5 -> 21
  EXPECT_EQ(d.descriptor(1, 0), 11);  // (10 + 11) / 2 = 10.5 -> 11
  EXPECT_EQ(d.descriptor(2, 0), 30);
  EXPECT_EQ(d.descriptor(3, 0), 41);  // 40.5 -> 41
  EXPECT_NO_THROW(d.Validate("test"));
}

TEST(AverageDescriptorsOptions, CheckNamesField) {
  AverageDescriptorsOptions o;
  o.mode = "median";
  ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"descriptors.mode", "median"});
  o.mode = "integer_mean";
  o.assignment.checks = 0;
  ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"vocabulary.checks"});
}

class AverageStageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_ = GenerateSyntheticScene(testing::TinySceneOptions());
    scene_path_ = dir_.File("scene.h5");
    WriteScene(scene_path_, scene_);
    output_ = dir_.File("out/descriptors.h5");
  }
  void ExpectNoOutput() {
    EXPECT_FALSE(std::filesystem::exists(output_));
    if (std::filesystem::exists(dir_.File("out"))) {
      EXPECT_TRUE(std::filesystem::is_empty(dir_.File("out"))) << "temp file left behind";
    }
  }
  void ExpectInputError(const std::vector<std::string>& parts, const std::string& vocabulary = "",
                        const std::string& mode = "integer_mean") {
    AverageDescriptorsOptions options;
    options.mode = mode;
    ExpectThrowWith<InputError>(
        [&] {
          RunAverageDescriptors({scene_path_, vocabulary}, output_, options);
        },
        parts);
    ExpectNoOutput();
  }

  TempDir dir_;
  Scene scene_;
  std::string scene_path_;
  std::string output_;
};

TEST_F(AverageStageTest, WritesIntegerMeans) {
  RunAverageDescriptors({scene_path_, ""}, output_, AverageDescriptorsOptions());
  const DescriptorsFile file = ReadDescriptorsFile(output_);
  EXPECT_EQ(file.scene, "synthetic");
  EXPECT_EQ(file.descriptors.mode, DescriptorMode::kIntegerMean);
  const PointDescriptors expected =
      ComputeIntegerMeans(scene_.tracks.offsets, scene_.tracks.descriptor);
  EXPECT_EQ(file.descriptors.descriptor, expected.descriptor);
  EXPECT_EQ(file.descriptors.offsets, expected.offsets);
  EXPECT_EQ(dir_.NumEntries(), 2);  // scene.h5 and out/
}

TEST_F(AverageStageTest, PerWordModeUsesVocabulary) {
  TrainVocabularyOptions vo;
  vo.size = 20;
  vo.iterations = 5;
  const std::string vocabulary_path = dir_.File("vocabulary.h5");
  RunTrainVocabulary({{scene_path_}}, vocabulary_path, vo);
  AverageDescriptorsOptions options;
  options.mode = "integer_mean_per_word";
  RunAverageDescriptors({scene_path_, vocabulary_path}, output_, options);
  const DescriptorsFile file = ReadDescriptorsFile(output_);
  const Vocabulary vocabulary = ReadVocabulary(vocabulary_path);
  EXPECT_EQ(file.vocabulary_id, vocabulary.id);
  EXPECT_EQ(file.num_words, 20);
  EXPECT_GE(file.descriptors.size(), scene_.points.size());
  EXPECT_LE(file.descriptors.size(), scene_.tracks.num_observations());
}

TEST_F(AverageStageTest, PerWordModeWithoutVocabularyIsUsageError) {
  AverageDescriptorsOptions options;
  options.mode = "integer_mean_per_word";
  ExpectThrowWith<std::invalid_argument>(
      [&] {
        RunAverageDescriptors({scene_path_, ""}, output_, options);
      },
      {"--vocabulary"});
  ExpectNoOutput();
}

TEST_F(AverageStageTest, MissingDataset) {
  testing::DeleteObject(scene_path_, "tracks/descriptor");
  ExpectInputError({scene_path_, "missing dataset 'tracks/descriptor'"});
}

TEST_F(AverageStageTest, MissingGroup) {
  testing::DeleteObject(scene_path_, "tracks");
  ExpectInputError({scene_path_, "missing group 'tracks'"});
}

TEST_F(AverageStageTest, WrongDescriptorWidth) {
  const int64_t O = scene_.tracks.num_observations();
  testing::ReplaceDataset<uint8_t>(scene_path_, "tracks/descriptor", {O, 64},
                                   std::vector<uint8_t>(O * 64, 1));
  ExpectInputError({scene_path_, "tracks/descriptor", "[" + std::to_string(O) + ", 64]",
                    "expected [" + std::to_string(O) + ", 128]"});
}

TEST_F(AverageStageTest, WrongDescriptorDtype) {
  const int64_t O = scene_.tracks.num_observations();
  testing::ReplaceDataset<float>(scene_path_, "tracks/descriptor", {O, 128},
                                 std::vector<float>(O * 128, 1.f));
  ExpectInputError({scene_path_, "tracks/descriptor", "float32", "expected uint8"});
}

TEST_F(AverageStageTest, EmptyScene) {
  Scene empty = scene_;
  empty.points = ScenePoints();
  empty.tracks = SceneTracks();
  empty.tracks.offsets = {0};
  empty.tracks.keypoint.resize(0, 2);
  empty.tracks.descriptor.resize(0, kDescriptorDim);
  empty.points.xyz.resize(0, 3);
  empty.points.color.resize(0, 3);
  WriteScene(scene_path_, empty);
  ExpectInputError({scene_path_, "no points"});
}

TEST_F(AverageStageTest, TruncatedFile) {
  testing::TruncateFile(scene_path_, 0.5);
  ExpectInputError({scene_path_, "truncated"});
}

TEST_F(AverageStageTest, NotAnHdf5File) {
  testing::WriteText(scene_path_, "this is not HDF5\n");
  ExpectInputError({scene_path_, "not an HDF5 file"});
}

TEST_F(AverageStageTest, MissingFile) {
  std::filesystem::remove(scene_path_);
  ExpectInputError({scene_path_, "not found"});
}

TEST_F(AverageStageTest, WrongFormatVersion) {
  {
    h5::File f = h5::File::OpenReadWrite(scene_path_);
    f.WriteAttribute("format_version", int64_t{2});
    f.Close();
  }
  ExpectInputError({scene_path_, "format_version 2", "expected 1"});
}

// A trained 10-word vocabulary whose centres are all 1 except centre value
// `index` = `value`; returns its path.
std::string VocabularyWithCentreValue(const testing::TempDir& dir, const std::string& scene_path,
                                      int index, float value) {
  TrainVocabularyOptions vo;
  vo.size = 10;
  vo.iterations = 2;
  const std::string vocabulary_path = dir.File("vocabulary.h5");
  RunTrainVocabulary({{scene_path}}, vocabulary_path, vo);
  std::vector<float> centres(10 * 128, 1.f);
  centres[index] = value;
  testing::ReplaceDataset<float>(vocabulary_path, "words/centre", {10, 128}, centres);
  return vocabulary_path;
}

TEST_F(AverageStageTest, NonFiniteVocabulary) {
  const std::string vocabulary_path =
      VocabularyWithCentreValue(dir_, scene_path_, 5, std::numeric_limits<float>::quiet_NaN());
  // vocabulary.h5 format 2 stores uint8 centres: a float dataset (which could
  // hold NaN) is refused by its dtype.
  ExpectInputError({vocabulary_path, "words/centre", "float32", "uint8"}, vocabulary_path,
                   "integer_mean_per_word");
}

TEST_F(AverageStageTest, VocabularyOutsideTheSiftRange) {
  const std::string vocabulary_path =
      VocabularyWithCentreValue(dir_, scene_path_, 3 * 128 + 7, 300.f);
  ExpectInputError({vocabulary_path, "words/centre", "float32", "uint8"}, vocabulary_path,
                   "integer_mean_per_word");
}

TEST_F(AverageStageTest, InconsistentOffsets) {
  std::vector<int64_t> offsets = scene_.tracks.offsets;
  offsets.back() += 3;
  testing::ReplaceDataset<int64_t>(scene_path_, "tracks/offsets",
                                   {static_cast<int64_t>(offsets.size())}, offsets);
  ExpectInputError({scene_path_, "tracks/offsets"});
}

}  // namespace
}  // namespace hybridmap
