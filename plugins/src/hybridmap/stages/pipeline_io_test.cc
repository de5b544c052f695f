// File round trips through the stages (descriptors, vocabulary, words), plus
// the assign_words stage's error handling.
#include <gtest/gtest.h>

#include <filesystem>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "hybridmap/io/hdf5.h"
#include "hybridmap/io/hdf5_small.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/retrieval/words.h"
#include "hybridmap/retrieval/words_io.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/descriptors_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/stages/assign_words.h"
#include "hybridmap/stages/average_descriptors.h"
#include "hybridmap/stages/train_vocabulary.h"
#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

TEST(VocabularySizeForPoints, RuleClampedToSizesAndDescriptors) {
  TrainVocabularyOptions o;  // size 0: 100 points a word, clamped to [250, 6000]
  EXPECT_EQ(VocabularySizeForPoints(35156, 166000, o), 352);  // the four shared scenes
  EXPECT_EQ(VocabularySizeForPoints(100000, 600000, o), 1000);
  EXPECT_EQ(VocabularySizeForPoints(1668, 8614, o), 250);  // the tiny test scene
  EXPECT_EQ(VocabularySizeForPoints(1900000, 9000000, o), 6000);
  EXPECT_EQ(VocabularySizeForPoints(5000, 100, o), 100);  // never above the descriptors
  o.points_per_word = 10;
  EXPECT_EQ(VocabularySizeForPoints(5000, 30000, o), 500);
  o.min_size = 7000;
  testing::ExpectThrowWith<std::invalid_argument>([&] { VocabularySizeForPoints(1, 1, o); },
                                                  {"vocabulary.max_size"});
  o = TrainVocabularyOptions();
  o.points_per_word = 0;
  testing::ExpectThrowWith<std::invalid_argument>([&] { VocabularySizeForPoints(1, 1, o); },
                                                  {"vocabulary.points_per_word"});
}

using testing::ExpectThrowWith;
using testing::TempDir;

class PipelineIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_ = dir_.File("scene.h5");
    WriteScene(scene_, GenerateSyntheticScene(testing::TinySceneOptions(500, 10)));
    vocabulary_ = dir_.File("vocabulary.h5");
    TrainVocabularyOptions vo;
    vo.size = 40;
    vo.iterations = 3;
    vo.tree_levels = 3;  // the tests read all three levels
    RunTrainVocabulary({{scene_}}, vocabulary_, vo);
    descriptors_ = dir_.File("descriptors.h5");
    RunAverageDescriptors({scene_, ""}, descriptors_, AverageDescriptorsOptions());
    words_ = dir_.File("words.h5");
  }
  void ExpectNoWords() {
    EXPECT_FALSE(std::filesystem::exists(words_));
    EXPECT_EQ(dir_.NumEntries(), 3);
  }
  TempDir dir_;
  std::string scene_, vocabulary_, descriptors_, words_;
};

TEST_F(PipelineIoTest, VocabularyRoundTrip) {
  const Vocabulary v = ReadVocabulary(vocabulary_);
  const std::string copy = dir_.File("copy.h5");
  WriteVocabulary(copy, v);
  const Vocabulary w = ReadVocabulary(copy);
  EXPECT_EQ(w.words, v.words);
  EXPECT_EQ(w.id, v.id);
  EXPECT_EQ(w.training_count, v.training_count);
  EXPECT_EQ(w.tree.fine_to_coarse, v.tree.fine_to_coarse);
  EXPECT_EQ(w.tree.num_words, v.tree.num_words);
  EXPECT_EQ(w.source_scenes, v.source_scenes);
  EXPECT_EQ(w.options.seed, v.options.seed);
  EXPECT_EQ(w.options.init, v.options.init);
}

TEST_F(PipelineIoTest, DescriptorsRoundTrip) {
  const DescriptorsFile d = ReadDescriptorsFile(descriptors_);
  const std::string copy = dir_.File("copy.h5");
  WriteDescriptorsFile(copy, d);
  const DescriptorsFile e = ReadDescriptorsFile(copy);
  EXPECT_EQ(e.descriptors.descriptor, d.descriptors.descriptor);
  EXPECT_EQ(e.descriptors.offsets, d.descriptors.offsets);
  EXPECT_EQ(e.descriptors.word, d.descriptors.word);
  EXPECT_EQ(e.scene, d.scene);
}

TEST_F(PipelineIoTest, AssignWordsMatchesAssignerAndRoundTrips) {
  RunAssignWords({descriptors_, vocabulary_}, words_, AssignWordsOptions());
  const WordAssignment a = ReadWords(words_);
  const Vocabulary v = ReadVocabulary(vocabulary_);
  const DescriptorsFile d = ReadDescriptorsFile(descriptors_);
  EXPECT_EQ(a.word, WordAssigner(v.words, WordAssignerOptions()).Assign(d.descriptors.descriptor));
  EXPECT_EQ(a.source, "nearest");
  EXPECT_EQ(a.vocabulary_id, v.id);
  for (int64_t r = 0; r < a.size(); ++r) {
    EXPECT_EQ(a.coarse(r, 0), v.tree.Coarse(a.word[r], 1));
    EXPECT_EQ(a.coarse(r, 2), v.tree.Coarse(a.word[r], 3));
  }
  const std::string copy = dir_.File("copy.h5");
  WriteWords(copy, a);
  const WordAssignment b = ReadWords(copy);
  EXPECT_EQ(b.word, a.word);
  EXPECT_EQ(b.inverted_offsets, a.inverted_offsets);
  EXPECT_EQ(b.inverted_descriptor_index, a.inverted_descriptor_index);
}

TEST_F(PipelineIoTest, PerWordDescriptorsKeepTheirWordAndNeedTheirVocabulary) {
  AverageDescriptorsOptions o;
  o.mode = "integer_mean_per_word";
  const std::string per_word = dir_.File("per_word.h5");
  RunAverageDescriptors({scene_, vocabulary_}, per_word, o);
  RunAssignWords({per_word, vocabulary_}, words_, AssignWordsOptions());
  const WordAssignment a = ReadWords(words_);
  EXPECT_EQ(a.source, "activating");
  EXPECT_EQ(a.word, ReadDescriptorsFile(per_word).descriptors.word);
  std::filesystem::remove(words_);
  // Another vocabulary: refused.
  TrainVocabularyOptions vo;
  vo.size = 40;
  vo.iterations = 3;
  vo.tree_levels = 3;
  vo.seed = 5;
  const std::string other = dir_.File("other.h5");
  RunTrainVocabulary({{scene_}}, other, vo);
  ExpectThrowWith<InputError>(
      [&] {
        RunAssignWords({per_word, other}, words_, AssignWordsOptions());
      },
      {per_word, other, "same vocabulary"});
  EXPECT_FALSE(std::filesystem::exists(words_));
}

TEST_F(PipelineIoTest, AssignWordsBadInputsLeaveNoOutput) {
  // Float centres (format_version 1 layout) in a version 2 file: the dtype
  // is named (uint8 centres cannot be NaN or inf).
  std::vector<float> centres(40 * 128, 3.f);
  centres[100] = std::numeric_limits<float>::infinity();
  const std::string bad = dir_.File("bad_vocabulary.h5");
  std::filesystem::copy_file(vocabulary_, bad);
  testing::ReplaceDataset<float>(bad, "words/centre", {40, 128}, centres);
  ExpectThrowWith<InputError>(
      [&] {
        RunAssignWords({descriptors_, bad}, words_, AssignWordsOptions());
      },
      {bad, "words/centre", "float32", "uint8"});
  std::filesystem::remove(bad);
  ExpectNoWords();
  // Truncated descriptors.
  testing::TruncateFile(descriptors_, 0.5);
  ExpectThrowWith<InputError>(
      [&] {
        RunAssignWords({descriptors_, vocabulary_}, words_, AssignWordsOptions());
      },
      {descriptors_});
  ExpectNoWords();
  // Not HDF5.
  testing::WriteText(descriptors_, "garbage");
  ExpectThrowWith<InputError>(
      [&] {
        RunAssignWords({descriptors_, vocabulary_}, words_, AssignWordsOptions());
      },
      {descriptors_, "not an HDF5 file"});
  ExpectNoWords();
  // A scene.h5 given as descriptors: missing group.
  ExpectThrowWith<InputError>(
      [&] {
        RunAssignWords({scene_, vocabulary_}, words_, AssignWordsOptions());
      },
      {scene_});
  ExpectNoWords();
}

TEST_F(PipelineIoTest, ModifiedVocabularyIsDetected) {
  const Vocabulary v = ReadVocabulary(vocabulary_);
  std::vector<uint8_t> centres(v.words.size());
  for (size_t i = 0; i < centres.size(); ++i) centres[i] = RoundCentre(v.words.data()[i]);
  centres[0] = static_cast<uint8_t>(centres[0] ^ 1);
  testing::ReplaceDataset<uint8_t>(vocabulary_, "words/centre", {40, 128}, centres);
  ExpectThrowWith<InputError>([&] { ReadVocabulary(vocabulary_); }, {vocabulary_, "vocabulary_id"});
}

// uint8 centres (128 B a word), small integer types, and every reader gets
// the same rounded centres the trained vocabulary's id stands for.
TEST_F(PipelineIoTest, VocabularyIsStoredAsRoundedUint8) {
  const Scene scene = ReadScene(scene_);
  TrainVocabularyOptions vo;
  vo.size = 40;
  vo.iterations = 3;
  vo.tree_levels = 3;  // 1000 nodes on level 3
  const Vocabulary trained = TrainVocabulary(scene.tracks.descriptor, vo);
  const std::string path = dir_.File("rounded.h5");
  WriteVocabulary(path, trained);
  const h5::File file = h5::File::Open(path);
  file.RequireShape<uint8_t>("words/centre", {40, kDescriptorDim});
  file.RequireShape<uint8_t>("tree/level_1/centre", {10, kDescriptorDim});
  int width = 0;
  h5::ReadUnsigned<int32_t>(file, "tree/fine_to_coarse", {40, 3}, {1, 2, 4}, nullptr, &width);
  EXPECT_EQ(width, 2);  // 1000 nodes on level 3: uint16
  h5::ReadUnsigned<int32_t>(file, "tree/level_3/num_words", {1000}, {1, 2, 4}, nullptr, &width);
  EXPECT_EQ(width, 1);  // at most 40 words below a node
  const Vocabulary back = ReadVocabulary(path);
  EXPECT_EQ(back.id, trained.id);
  for (int64_t i = 0; i < back.words.size(); ++i) {
    ASSERT_EQ(back.words.data()[i], RoundCentre(trained.words.data()[i])) << i;
  }
  EXPECT_EQ(VocabularyId(back.words), back.id);
  EXPECT_EQ(back.tree.fine_to_coarse, trained.tree.fine_to_coarse);
  EXPECT_EQ(back.tree.num_words, trained.tree.num_words);
  EXPECT_EQ(back.training_count, trained.training_count);
  // Word assignment of the map (assign_words) uses the file's centres.
  RunAssignWords({descriptors_, path}, words_, AssignWordsOptions());
  const WordAssignment a = ReadWords(words_);
  const DescriptorsFile d = ReadDescriptorsFile(descriptors_);
  EXPECT_EQ(a.vocabulary_id, trained.id);
  EXPECT_EQ(a.word,
            WordAssigner(back.words, WordAssignerOptions()).Assign(d.descriptors.descriptor));
}

TEST_F(PipelineIoTest, OldVocabularyFormatIsNamed) {
  {
    h5::File f = h5::File::OpenReadWrite(vocabulary_);
    f.WriteAttribute("format_version", int64_t{1});
    f.Close();
  }
  ExpectThrowWith<InputError>([&] { ReadVocabulary(vocabulary_); },
                              {vocabulary_, "format_version 1", "format_version 2"});
}

// Tree sizes that would wrap an int, or overflow branching^levels, are named
// as invalid rather than read.
TEST_F(PipelineIoTest, OutOfRangeTreeSizesAreNamed) {
  for (const auto& [name, value] :
       std::vector<std::pair<const char*, int64_t>>{{"tree_levels", (int64_t{1} << 32) + 1},
                                                    {"tree_branching", (int64_t{1} << 32) + 10},
                                                    {"tree_levels", 40}}) {
    const std::string copy = dir_.File("out_of_range.h5");
    std::filesystem::copy_file(vocabulary_, copy,
                               std::filesystem::copy_options::overwrite_existing);
    {
      h5::File f = h5::File::OpenReadWrite(copy);
      f.WriteAttribute(name, value);
      f.Close();
    }
    ExpectThrowWith<InputError>([&] { ReadVocabulary(copy); },
                                {copy, "invalid tree_branching / tree_levels"});
  }
}

}  // namespace
}  // namespace hybridmap
