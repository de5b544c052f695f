#include "hybridmap/retrieval/vocabulary.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <random>

#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/stages/train_vocabulary.h"
#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

using testing::ExpectThrowWith;
using testing::TempDir;

// k well-separated clusters: centre entries in {20, 120, 220} patterns, members
// within +-3 of the centre.
struct Clusters {
  FloatDescriptorMatrix centres;
  DescriptorMatrix data;
};

Clusters MakeClusters(int k, int per_cluster, uint64_t seed) {
  std::mt19937_64 rng(seed);
  Clusters c;
  c.centres.resize(k, kDescriptorDim);
  for (int i = 0; i < k; ++i) {
    for (int d = 0; d < kDescriptorDim; ++d)
      c.centres(i, d) = static_cast<float>(20 + 100 * (rng() % 3));
  }
  c.data.resize(static_cast<int64_t>(k) * per_cluster, kDescriptorDim);
  for (int i = 0; i < k; ++i) {
    for (int j = 0; j < per_cluster; ++j) {
      for (int d = 0; d < kDescriptorDim; ++d) {
        c.data(i * per_cluster + j, d) =
            static_cast<uint8_t>(c.centres(i, d) + static_cast<int>(rng() % 7) - 3);
      }
    }
  }
  return c;
}

TrainVocabularyOptions SmallOptions(int size) {
  TrainVocabularyOptions o;
  o.size = size;
  o.iterations = 20;
  o.init = "kmeans++";
  o.tree_levels = 2;
  return o;
}

// FNV-1a 64 with the standard offset basis 14695981039346656037 over the
// uint8 centres (format_version 2).
TEST(VocabularyId, IsFnv1a64OfTheRoundedCentres) {
  EXPECT_EQ(VocabularyId(FloatDescriptorMatrix(0, kDescriptorDim)), "cbf29ce484222325");
  FloatDescriptorMatrix words(2, kDescriptorDim);
  words.row(0).setZero();
  words.row(1).setConstant(255.f);
  EXPECT_EQ(VocabularyId(words), "56f481fd97a504a5");  // computed independently
  // Unrounded centres get the id of their rounded (stored) values.
  FloatDescriptorMatrix near = words;
  near.row(0).setConstant(0.49f);
  near.row(1).setConstant(254.5f);
  EXPECT_EQ(VocabularyId(near), "56f481fd97a504a5");
  near(0, 0) = 0.5f;  // rounds up to 1
  EXPECT_NE(VocabularyId(near), "56f481fd97a504a5");
  EXPECT_EQ(RoundCentre(0.5f), 1);
  EXPECT_EQ(RoundCentre(254.49f), 254);
  EXPECT_EQ(RoundCentre(255.f), 255);
  EXPECT_EQ(RoundCentre(-1.f), 0);
}

TEST(KMeans, RecoversWellSeparatedCentres) {
  const Clusters c = MakeClusters(12, 40, 1);
  const KMeansResult r = KMeans(c.data, SmallOptions(12));
  // Every cluster is found: some centre equals the mean of its members
  // (and is close to the generating centre: noise +-3 per entry).
  for (int i = 0; i < 12; ++i) {
    const Eigen::RowVectorXf mean = c.data.middleRows(i * 40, 40).cast<float>().colwise().mean();
    float best = 1e30f;
    for (int j = 0; j < 12; ++j) best = std::min(best, (r.centres.row(j) - mean).norm());
    EXPECT_LT(best, 1e-3f) << "cluster " << i;
    EXPECT_LT((mean - c.centres.row(i)).norm(), 6.f);
  }
  for (int64_t n : r.counts) EXPECT_EQ(n, 40);
  EXPECT_LT(r.iterations_run, 20);  // converged
}

TEST(KMeans, RandomInitAlsoConvergesOnSeparatedData) {
  const Clusters c = MakeClusters(5, 50, 2);
  TrainVocabularyOptions o = SmallOptions(5);
  o.init = "random";
  const KMeansResult r = KMeans(c.data, o);
  EXPECT_GT(r.mean_squared_error, 0);
  int64_t total = 0;
  for (int64_t n : r.counts) total += n;
  EXPECT_EQ(total, 250);
}

TEST(KMeans, DeterministicForSeedAndThreadCount) {
  const Scene scene = GenerateSyntheticScene(testing::TinySceneOptions(1500, 20));
  TrainVocabularyOptions o;
  o.size = 50;
  o.iterations = 4;
  o.threads = 1;
  const Vocabulary a = TrainVocabulary(scene.tracks.descriptor, o);
  o.threads = 3;
  const Vocabulary b = TrainVocabulary(scene.tracks.descriptor, o);
  EXPECT_EQ(a.words, b.words);
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.tree.fine_to_coarse, b.tree.fine_to_coarse);
  o.seed = 99;
  const Vocabulary c = TrainVocabulary(scene.tracks.descriptor, o);
  EXPECT_NE(a.id, c.id);
}

TEST(KMeans, SizeLargerThanDataIsAnError) {
  const Clusters c = MakeClusters(3, 2, 3);  // 6 descriptors
  ExpectThrowWith<InputError>([&] { KMeans(c.data, SmallOptions(7)); },
                              {"vocabulary.size = 7", "6"});
}

TEST(TreeLevelNodes, PowersSaturateAboveTheLeafLimit) {
  EXPECT_EQ(TreeLevelNodes(10, 0), 1);
  EXPECT_EQ(TreeLevelNodes(16, 2), 256);
  EXPECT_EQ(TreeLevelNodes(10, 6), kMaxTreeLeaves);
  EXPECT_EQ(TreeLevelNodes(10, 7), kMaxTreeLeaves + 1);
  EXPECT_EQ(TreeLevelNodes(1000000, 1000), kMaxTreeLeaves + 1);  // no overflow
}

// The descent's blocks (8 lanes each) and the branching they choose, as
// documented in vocabulary.h: 16 where its full blocks save more than its
// later levels cost; of equal blocks the shallower tree, then 10.
TEST(AutoTreeBranching, FewerDescentBlocksThenFewerLevels) {
  // 352 words, one level: 2 + 3 x ceil(36 / 8) = 17 blocks at 10, 2 + 3 x 3 at 16.
  EXPECT_EQ(TreeDescentBlocks(352, 10, 1, 3), 17);
  EXPECT_EQ(TreeDescentBlocks(352, 16, 1, 3), 11);
  // 6,000 words: 10 with 3 levels and 16 with 2 both take 17; 16 has fewer levels.
  EXPECT_EQ(TreeDescentBlocks(6000, 10, 3, 3), 17);
  EXPECT_EQ(TreeDescentBlocks(6000, 16, 2, 3), 17);
  EXPECT_EQ(AutoTreeBranching(352, 0), 16);
  EXPECT_EQ(AutoTreeBranching(250, 0), 16);
  EXPECT_EQ(AutoTreeBranching(399, 0), 16);
  EXPECT_EQ(AutoTreeBranching(400, 0), 10);   // 10 gets its second level
  EXPECT_EQ(AutoTreeBranching(1002, 0), 10);  // 14 blocks against 26
  EXPECT_EQ(AutoTreeBranching(1024, 0), 16);
  EXPECT_EQ(AutoTreeBranching(4096, 0), 16);
  EXPECT_EQ(AutoTreeBranching(4097, 0), 16);  // 17 blocks either way, 2 levels against 3
  EXPECT_EQ(AutoTreeBranching(6000, 0), 16);
  EXPECT_EQ(AutoTreeBranching(30, 0), 10);  // 5 blocks and one level either way
  // Given levels count for both; 16^5 nodes exceed the 1e6 limit.
  EXPECT_EQ(AutoTreeBranching(300, 3), 10);
  EXPECT_EQ(AutoTreeBranching(6000, 5), 10);
  EXPECT_THROW(TreeDescentBlocks(0, 10, 1, 3), std::invalid_argument);
}

TEST(TrainVocabulary, AutomaticBranchingIsStoredInTheOptions) {
  const Scene scene = GenerateSyntheticScene(testing::TinySceneOptions(3000, 20));
  TrainVocabularyOptions o;
  o.size = 260;
  o.iterations = 2;
  const Vocabulary v = TrainVocabulary(scene.tracks.descriptor, o);
  EXPECT_EQ(v.tree.branching, 16);
  EXPECT_EQ(v.options.tree_branching, 16);
  EXPECT_EQ(v.tree.num_levels(), 1);
  o.tree_branching = 10;
  EXPECT_EQ(TrainVocabulary(scene.tracks.descriptor, o).tree.branching, 10);
  o.tree_branching = 1;
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

TEST(VocabularyTree, LookupIsAPathAndCountsAddUp) {
  const Scene scene = GenerateSyntheticScene(testing::TinySceneOptions(3000, 20));
  TrainVocabularyOptions o;
  o.size = 300;
  o.iterations = 3;
  o.tree_levels = 3;
  const Vocabulary v = TrainVocabulary(scene.tracks.descriptor, o);
  ASSERT_EQ(v.tree.num_levels(), 3);
  EXPECT_NO_THROW(v.Validate("test"));
  for (int l = 1; l <= 3; ++l) {
    int64_t total = 0;
    for (int32_t n : v.tree.num_words[l - 1]) total += n;
    EXPECT_EQ(total, 300);
  }
  // Level 1 has 10 non-empty nodes (300 words > 10).
  for (int32_t n : v.tree.num_words[0]) EXPECT_GT(n, 0);
  for (int w = 0; w < 300; ++w) {
    EXPECT_EQ(v.tree.Coarse(w, 2) / 10, v.tree.Coarse(w, 1));
    EXPECT_EQ(v.tree.Coarse(w, 3) / 10, v.tree.Coarse(w, 2));
  }
  // Words under a level-1 node are closer to its centre than to most others.
  int closest = 0;
  for (int w = 0; w < 300; ++w) {
    int best = 0;
    float best_d = 1e30f;
    for (int n = 0; n < 10; ++n) {
      const float d = (v.words.row(w) - v.tree.centres[0].row(n)).squaredNorm();
      if (d < best_d) {
        best_d = d;
        best = n;
      }
    }
    closest += best == v.tree.Coarse(w, 1);
  }
  EXPECT_GT(closest, 270);
}

// Children of each node hold at most ceil(words of the node / b) words, so
// level l holds at most ceil(...ceil(K / b)... / b) (l times) per node; every
// word is in exactly one node per level, on a path; node counts and centres
// match their words.
void ExpectBalancedTree(const VocabularyTree& tree, const FloatDescriptorMatrix& words) {
  const int64_t K = words.rows();
  const int b = tree.branching;
  ASSERT_EQ(tree.fine_to_coarse.rows(), K);
  int64_t parents = 1;
  std::vector<int64_t> parent_words(1, K);
  for (int l = 1; l <= tree.num_levels(); ++l) {
    const int64_t nodes = parents * b;
    ASSERT_EQ(static_cast<int64_t>(tree.num_words[l - 1].size()), nodes);
    std::vector<int64_t> count(nodes, 0);
    Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(nodes, kDescriptorDim);
    for (int64_t w = 0; w < K; ++w) {
      const int32_t node = tree.Coarse(static_cast<int32_t>(w), l);
      ASSERT_GE(node, 0);
      ASSERT_LT(node, nodes);
      if (l > 1) {
        ASSERT_EQ(node / b, tree.Coarse(static_cast<int32_t>(w), l - 1));
      }
      ++count[node];
      sums.row(node) += words.row(w).cast<double>();
    }
    for (int64_t n = 0; n < nodes; ++n) {
      EXPECT_EQ(tree.num_words[l - 1][n], count[n]) << "level " << l << " node " << n;
      const int64_t parent_count = parent_words[n / b];
      EXPECT_LE(count[n], (parent_count + b - 1) / b)
          << "level " << l << " node " << n << " of a parent with " << parent_count << " words";
      if (count[n] > 0) {
        EXPECT_LT((tree.centres[l - 1].row(n).cast<double>() - sums.row(n) / count[n]).norm(),
                  1e-2);
      }
    }
    parent_words = count;
    parents = nodes;
  }
}

TEST(VocabularyTree, BalancedOnSkewedClusteredWords) {
  // 6,000 words in 30 tight Zipf-sized clusters (the largest holds 1,512):
  // plain k-means keeps clusters together and breaks the bound at every level
  // (without the capacity-constrained steps this test fails on hundreds of
  // nodes, leaves of up to 63 words); the constrained steps bound every child.
  const testing::SkewedWords skewed = testing::MakeSkewedWords(6000, 30, 6, 2);
  const VocabularyTree tree = BuildVocabularyTree(skewed.words, 10, 3, 0);
  ASSERT_EQ(tree.num_levels(), 3);
  ExpectBalancedTree(tree, skewed.words);
  // The bound: 600 words per level-1 node, 60 per level-2 node, 6 per leaf.
  EXPECT_LE(*std::max_element(tree.num_words[0].begin(), tree.num_words[0].end()), 600);
  EXPECT_LE(*std::max_element(tree.num_words[2].begin(), tree.num_words[2].end()), 6);
  // Every leaf is used: 6,000 words in 1,000 leaves of at most 6.
  EXPECT_EQ(std::count(tree.num_words[2].begin(), tree.num_words[2].end(), 0), 0);
  // Balance does not scatter the clusters: a leaf's words are mostly of one
  // cluster (the clusters are far apart, a leaf is a few words).
  std::vector<std::vector<int>> leaf_clusters(1000);
  for (int w = 0; w < 6000; ++w) leaf_clusters[tree.Coarse(w, 3)].push_back(skewed.cluster_of[w]);
  int mixed = 0;
  for (const std::vector<int>& c : leaf_clusters)
    mixed += std::count(c.begin(), c.end(), c.front()) != static_cast<int>(c.size());
  EXPECT_LT(mixed, 60) << "leaves holding words of more than one cluster";
}

TEST(VocabularyTree, BalancedWithUnevenSizesAndDeterministic) {
  // 1,234 words (not a multiple of b at any level), branching 7, 3 levels.
  const testing::SkewedWords skewed = testing::MakeSkewedWords(1234, 12, 6, 5);
  const VocabularyTree a = BuildVocabularyTree(skewed.words, 7, 3, 42);
  ExpectBalancedTree(a, skewed.words);
  const VocabularyTree b = BuildVocabularyTree(skewed.words, 7, 3, 42);
  EXPECT_EQ(a.fine_to_coarse, b.fine_to_coarse);
  for (int l = 0; l < 3; ++l) {
    EXPECT_EQ(a.centres[l], b.centres[l]);
    EXPECT_EQ(a.num_words[l], b.num_words[l]);
  }
  // Fewer words than children: one word per child.
  const FloatDescriptorMatrix few = skewed.words.topRows(5);
  const VocabularyTree small = BuildVocabularyTree(few, 7, 2, 0);
  ExpectBalancedTree(small, few);
  for (int w = 0; w < 5; ++w) EXPECT_EQ(small.num_words[1][small.Coarse(w, 2)], 1);
}

TEST(TrainVocabularyOptions, CheckNamesField) {
  // size 0 (the stage's size rule) is resolved before training: Check needs a size.
  const auto sized = [] {
    TrainVocabularyOptions o;
    o.size = 6000;
    return o;
  };
  TrainVocabularyOptions o = sized();
  EXPECT_NO_THROW(o.Check());
  o.init = "kmeans--";
  ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"vocabulary.init"});
  o = TrainVocabularyOptions();
  ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"vocabulary.size"});
  o = sized();
  o.tree_branching = 1;
  ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"vocabulary.tree_branching"});
  o = sized();
  o.max_training_descriptors = 10;
  ExpectThrowWith<std::invalid_argument>([&] { o.Check(); },
                                         {"vocabulary.max_training_descriptors"});
  o = sized();
  o.tree_levels = -1;
  ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"vocabulary.tree_levels"});
}

TEST(AutoTreeLevels, LeavesHoldAtLeastFourWords) {
  EXPECT_EQ(AutoTreeLevels(6000, 10), 3);
  EXPECT_EQ(AutoTreeLevels(3999, 10), 2);
  EXPECT_EQ(AutoTreeLevels(1172, 10), 2);
  EXPECT_EQ(AutoTreeLevels(400, 10), 2);
  EXPECT_EQ(AutoTreeLevels(399, 10), 1);
  EXPECT_EQ(AutoTreeLevels(250, 10), 1);
  EXPECT_EQ(AutoTreeLevels(5, 10), 1);
  EXPECT_EQ(AutoTreeLevels(100000, 10), 4);
  EXPECT_EQ(AutoTreeLevels(64, 2), 4);  // 2^4 = 16 <= 64 / 4
}

class TrainStageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_a_ = dir_.File("a.h5");
    scene_b_ = dir_.File("b.h5");
    SyntheticSceneOptions so = testing::TinySceneOptions(400, 10);
    WriteScene(scene_a_, GenerateSyntheticScene(so));
    so.seed = 8;
    so.name = "other";
    WriteScene(scene_b_, GenerateSyntheticScene(so));
    output_ = dir_.File("vocabulary.h5");
  }
  void ExpectNoOutput() {
    EXPECT_FALSE(std::filesystem::exists(output_));
    EXPECT_EQ(dir_.NumEntries(), 2) << "temp file left behind";
  }
  TempDir dir_;
  std::string scene_a_, scene_b_, output_;
};

TEST_F(TrainStageTest, SeveralScenesAndSamplingCap) {
  TrainVocabularyOptions o;
  o.size = 30;
  o.iterations = 3;
  o.max_training_descriptors = 1000;
  RunTrainVocabulary({{scene_a_, scene_b_}}, output_, o);
  const Vocabulary v = ReadVocabulary(output_);
  EXPECT_EQ(v.size(), 30);
  ASSERT_EQ(v.source_scenes.size(), 2u);
  EXPECT_EQ(v.source_scenes[1], "other");
  EXPECT_EQ(v.source_num_descriptors[0] + v.source_num_descriptors[1], 1000);
  EXPECT_GT(v.source_num_descriptors[0], 300);  // both scenes contribute
  EXPECT_GT(v.source_num_descriptors[1], 300);
  EXPECT_EQ(v.options.training_checks, o.training_checks);
  EXPECT_EQ(v.tree.num_levels(), 1);  // tree_levels 0: 30 words, 10 nodes
  EXPECT_EQ(v.options.tree_levels, 1);
  // The stored tree is the balanced one (3 words a node) and the tree
  // rebuilt from the stored (rounded) words with the stored seed is balanced too.
  for (const int32_t n : v.tree.num_words[0]) EXPECT_EQ(n, 3);
  const VocabularyTree rebuilt = BuildVocabularyTree(v.words, 10, 1, v.options.seed);
  ExpectBalancedTree(rebuilt, v.words);
}

TEST_F(TrainStageTest, VocabularyLargerThanTrainingSetIsClearError) {
  TrainVocabularyOptions o;
  o.size = 100000;
  o.max_training_descriptors = 200000;
  ExpectThrowWith<InputError>([&] { RunTrainVocabulary({{scene_a_}}, output_, o); },
                              {"vocabulary.size = 100000", "training descriptors", scene_a_});
  ExpectNoOutput();
}

TEST_F(TrainStageTest, BadInputLeavesNoOutput) {
  testing::TruncateFile(scene_b_, 0.3);
  TrainVocabularyOptions o;
  o.size = 10;
  ExpectThrowWith<InputError>(
      [&] {
        RunTrainVocabulary({{scene_a_, scene_b_}}, output_, o);
      },
      {scene_b_});
  ExpectNoOutput();
  testing::DeleteObject(scene_a_, "tracks/descriptor");
  ExpectThrowWith<InputError>([&] { RunTrainVocabulary({{scene_a_}}, output_, o); },
                              {scene_a_, "tracks/descriptor"});
  ExpectNoOutput();
}

TEST_F(TrainStageTest, EmptySceneIsClearError) {
  Scene empty = GenerateSyntheticScene(testing::TinySceneOptions(0, 10));
  WriteScene(scene_a_, empty);
  TrainVocabularyOptions o;
  o.size = 10;
  ExpectThrowWith<InputError>([&] { RunTrainVocabulary({{scene_a_}}, output_, o); },
                              {scene_a_, "empty"});
  ExpectNoOutput();
}

}  // namespace
}  // namespace hybridmap
