// File round trips through the stages (descriptors, vocabulary, words), plus
// the assign_words stage's error handling.
#include <gtest/gtest.h>

#include <filesystem>
#include <limits>

#include "hybridmap/io/hdf5.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/vocabulary_io.h"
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
  // NaN in the vocabulary.
  std::vector<float> centres(40 * 128, 3.f);
  centres[100] = std::numeric_limits<float>::infinity();
  const std::string bad = dir_.File("bad_vocabulary.h5");
  std::filesystem::copy_file(vocabulary_, bad);
  testing::ReplaceDataset<float>(bad, "words/centre", {40, 128}, centres);
  ExpectThrowWith<InputError>(
      [&] {
        RunAssignWords({descriptors_, bad}, words_, AssignWordsOptions());
      },
      {bad, "words/centre", "non-finite"});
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
  std::vector<float> centres(v.words.data(), v.words.data() + v.words.size());
  centres[0] += 1.f;
  testing::ReplaceDataset<float>(vocabulary_, "words/centre", {40, 128}, centres);
  ExpectThrowWith<InputError>([&] { ReadVocabulary(vocabulary_); }, {vocabulary_, "vocabulary_id"});
}

}  // namespace
}  // namespace hybridmap
