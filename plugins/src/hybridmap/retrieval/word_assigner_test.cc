#include "hybridmap/retrieval/word_assigner.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "hybridmap/retrieval/kd_forest.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/testing/test_util.h"

namespace hybridmap {
namespace {

// 6000 words = integer means of synthetic points (smooth, like k-means
// centres); queries = raw observation descriptors of other points.
struct AssignmentProblem {
  FloatDescriptorMatrix words;
  DescriptorMatrix queries;
};

AssignmentProblem MakeProblem(int num_words, int num_queries, uint64_t seed,
                              bool raw_queries = true) {
  SyntheticSceneOptions o = SyntheticSceneOptions::Small(num_words + num_queries, 40);
  o.num_appearance_clusters = num_words / 2;
  o.seed = seed;
  o.threads = 2;
  const Scene scene = GenerateSyntheticScene(o);
  const PointDescriptors means = ComputeIntegerMeans(scene.tracks.offsets, scene.tracks.descriptor);
  AssignmentProblem problem;
  problem.words = means.descriptor.topRows(num_words).cast<float>();
  problem.queries.resize(num_queries, kDescriptorDim);
  for (int q = 0; q < num_queries; ++q) {
    problem.queries.row(q) = raw_queries
                                 ? scene.tracks.descriptor.row(scene.tracks.offsets[num_words + q])
                                 : means.descriptor.row(num_words + q);
  }
  return problem;
}

double Agreement(const std::vector<int32_t>& a, const std::vector<int32_t>& b) {
  int64_t same = 0;
  for (size_t i = 0; i < a.size(); ++i) same += a[i] == b[i];
  return static_cast<double>(same) / a.size();
}

// The acceptance test of the default trees/checks: with the kd-forest, >= 95%
// of descriptors get the exact nearest of 6000 words, both for point means
// (assign_words) and for raw observation descriptors (query features). With
// the default search at 6K words the assigner scans all words: 100%.
TEST(WordAssigner, DefaultChecksAgreeWithBruteForceOn6KWords) {
  for (const bool raw : {false, true}) {
    const AssignmentProblem problem = MakeProblem(6000, 2000, 11, raw);
    const std::vector<int32_t> exact =
        AssignWordsExact(problem.words, problem.queries.data(), problem.queries.rows(), 2);
    WordAssignerOptions options;  // default trees and checks
    options.threads = 2;
    options.search = SearchMethod::kForest;
    const WordAssigner forest(problem.words, options);
    ASSERT_FALSE(forest.exhaustive());
    const double agreement = Agreement(forest.Assign(problem.queries), exact);
    std::printf("%s queries: kd-forest agreement at default trees=%d checks=%d: %.4f\n",
                raw ? "observation" : "point-mean", options.trees, options.checks, agreement);
    EXPECT_GE(agreement, 0.95) << (raw ? "observation" : "point-mean") << " queries";

    options.search = SearchMethod::kAuto;
    const WordAssigner by_default(problem.words, options);
    EXPECT_TRUE(by_default.exhaustive()) << by_default.kernel_name();
    EXPECT_EQ(by_default.Assign(problem.queries), exact);
  }
}

TEST(WordAssigner, AutoSearchFollowsTheCostModel) {
  const AssignmentProblem problem = MakeProblem(2000, 1, 4);
  WordAssignerOptions options;
  options.kernel = ScoreKernel::kPortable;  // 12 words per check
  options.trees = 4;
  options.checks = 2000 / 12 - 4;  // (checks + trees) * 12 < 2000
  EXPECT_FALSE(WordAssigner(problem.words, options).exhaustive());
  options.checks += 1;
  EXPECT_TRUE(WordAssigner(problem.words, options).exhaustive());
  options.search = SearchMethod::kForest;
  EXPECT_FALSE(WordAssigner(problem.words, options).exhaustive());
  options.search = SearchMethod::kExact;
  options.checks = 1;
  EXPECT_TRUE(WordAssigner(problem.words, options).exhaustive());
}

// Words and distances of `options` equal the float brute force.
void ExpectSameAsBruteForce(const AssignmentProblem& problem, const WordAssignerOptions& options) {
  std::vector<float> d_assigned, d_exact;
  const std::vector<int32_t> assigned =
      WordAssigner(problem.words, options).Assign(problem.queries, &d_assigned);
  const std::vector<int32_t> exact =
      AssignWordsExact(problem.words, problem.queries.data(), problem.queries.rows(), 1, &d_exact);
  EXPECT_EQ(assigned, exact);
  EXPECT_EQ(d_assigned, d_exact);
}

TEST(WordAssigner, ExactScanEqualsBruteForceWithDistances) {
  WordAssignerOptions options;
  options.search = SearchMethod::kExact;
  options.threads = 2;
  ExpectSameAsBruteForce(MakeProblem(300, 500, 3), options);
}

TEST(WordAssigner, ForestReturnsTheBestOfTheWordsItCompared) {
  // With checks >= words the forest compares every word: exact as well.
  WordAssignerOptions options;
  options.search = SearchMethod::kForest;
  options.checks = 300;
  ExpectSameAsBruteForce(MakeProblem(300, 500, 8), options);
}

TEST(WordAssigner, DeterministicAndThreadIndependent) {
  const AssignmentProblem problem = MakeProblem(1000, 2000, 5);
  WordAssignerOptions options;
  options.checks = 8;  // approximate: results depend on the trees
  options.search = SearchMethod::kForest;
  options.threads = 1;
  const std::vector<int32_t> a = WordAssigner(problem.words, options).Assign(problem.queries);
  options.threads = 3;
  const std::vector<int32_t> b = WordAssigner(problem.words, options).Assign(problem.queries);
  EXPECT_EQ(a, b);
  options.seed = 1;
  const std::vector<int32_t> c = WordAssigner(problem.words, options).Assign(problem.queries);
  EXPECT_NE(a, c);  // another forest gives other approximate answers
}

TEST(WordAssigner, WordCentresMapToThemselves) {
  const AssignmentProblem problem = MakeProblem(500, 1, 9);
  const DescriptorMatrix words_u8 = problem.words.cast<uint8_t>();
  WordAssignerOptions options;
  options.checks = 1;
  options.search = SearchMethod::kForest;
  const std::vector<int32_t> w = WordAssigner(problem.words, options).Assign(words_u8);
  for (int i = 0; i < 500; ++i) {
    // A centre equal to a query is found at the first leaf of its own path.
    EXPECT_EQ(problem.words.row(w[i]), problem.words.row(i)) << i;
  }
}

TEST(WordAssigner, OptionsCheck) {
  WordAssignerOptions o;
  o.trees = 0;
  testing::ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"vocabulary.trees"});
  o.trees = 4;
  o.checks = -1;
  testing::ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"vocabulary.checks"});
  FloatDescriptorMatrix empty(0, kDescriptorDim);
  EXPECT_THROW(WordAssigner(empty, WordAssignerOptions()), std::invalid_argument);
}

TEST(KdForest, HandlesDuplicatesAndSinglePoint) {
  std::vector<float> points(50 * 4, 1.f);  // all identical
  KdForestOptions options;
  options.trees = 3;
  KdForest forest(points.data(), 50, 4, options);
  KdForest::Scratch scratch;
  const float q[4] = {1, 1, 1, 2};
  float d = -1;
  const int32_t i = forest.Nearest(q, 10, &scratch, &d);
  EXPECT_GE(i, 0);
  EXPECT_FLOAT_EQ(d, 1.f);
  KdForest single(points.data(), 1, 4, options);
  EXPECT_EQ(single.Nearest(q, 5, &scratch), 0);
}

}  // namespace
}  // namespace hybridmap
