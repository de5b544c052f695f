// Vocabulary-tree descent for query words: exact with a beam covering the
// tree, its agreement with the exact scan and its speed at the defaults on a
// 6K-word vocabulary, bad trees.
#include "hybridmap/retrieval/tree_word_assigner.h"

#include <gtest/gtest.h>
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <random>
#include <utility>
#include <vector>

#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/testing/test_util.h"

namespace hybridmap {
namespace {

// Words = integer means of synthetic points (smooth, like k-means centres);
// queries = raw observation descriptors of other points (as query features).
struct Problem {
  FloatDescriptorMatrix words;
  DescriptorMatrix queries;
};

Problem MakeProblem(int num_words, int num_queries, uint64_t seed) {
  SyntheticSceneOptions o = SyntheticSceneOptions::Small(num_words + num_queries, 40);
  o.num_appearance_clusters = num_words / 2;
  o.seed = seed;
  o.threads = 2;
  const Scene scene = GenerateSyntheticScene(o);
  const PointDescriptors means = ComputeIntegerMeans(scene.tracks.offsets, scene.tracks.descriptor);
  Problem p;
  p.words = means.descriptor.topRows(num_words).cast<float>();
  p.queries.resize(num_queries, kDescriptorDim);
  for (int q = 0; q < num_queries; ++q)
    p.queries.row(q) = scene.tracks.descriptor.row(scene.tracks.offsets[num_words + q]);
  return p;
}

// CPU time of this thread, microseconds (the machine may be shared).
double ThreadMicros() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

double Agreement(const std::vector<int32_t>& a, const std::vector<int32_t>& b) {
  int64_t same = 0;
  for (size_t i = 0; i < a.size(); ++i) same += a[i] == b[i];
  return static_cast<double>(same) / static_cast<double>(a.size());
}

TEST(TreeWordAssigner, BeamCoveringTheTreeIsExact) {
  const Problem p = MakeProblem(300, 500, 3);
  const VocabularyTree tree = BuildVocabularyTree(p.words, 10, 2, 0);
  const std::vector<int32_t> exact = AssignWordsExact(p.words, p.queries.data(), p.queries.rows());
  TreeWordAssignerOptions options;
  options.beam = 100;  // every node of both levels
  EXPECT_EQ(TreeWordAssigner(p.words, tree, options).Assign(p.queries.data(), p.queries.rows()),
            exact);
  // A tree without levels: every word is a candidate.
  EXPECT_EQ(TreeWordAssigner(p.words, VocabularyTree(), options)
                .Assign(p.queries.data(), p.queries.rows()),
            exact);
  // Every kernel gives the same words.
  TreeWordAssignerOptions portable;
  portable.kernel = ScoreKernel::kPortable;
  EXPECT_EQ(TreeWordAssigner(p.words, tree, portable).Assign(p.queries.data(), p.queries.rows()),
            TreeWordAssigner(p.words, tree, TreeWordAssignerOptions())
                .Assign(p.queries.data(), p.queries.rows()));
}

TEST(TreeWordAssigner, DefaultBeamOn6KWordsAgreesMostlyAndIsFast) {
  const Problem p = MakeProblem(6000, 4000, 11);
  // The vocabulary defaults, node centres as stored in vocabulary.h5.
  const VocabularyTree tree = RoundedTree(BuildVocabularyTree(p.words, 10, 3, 0));
  const int64_t n = p.queries.rows();
  WordAssignerOptions exact_options;
  exact_options.search = SearchMethod::kExact;
  const WordAssigner exact(p.words, exact_options);
  double t0 = ThreadMicros();
  const std::vector<int32_t> reference = exact.Assign(p.queries.data(), n);
  const double exact_us = (ThreadMicros() - t0) / n;
  for (int beam : {1, 2, 3}) {
    TreeWordAssignerOptions options;
    options.beam = beam;
    const TreeWordAssigner assigner(p.words, tree, options);
    t0 = ThreadMicros();
    const std::vector<int32_t> words = assigner.Assign(p.queries.data(), n);
    const double us = (ThreadMicros() - t0) / n;
    options.byte_kernels = false;
    const TreeWordAssigner int16(p.words, tree, options);
    t0 = ThreadMicros();
    EXPECT_EQ(int16.Assign(p.queries.data(), n), words);
    const double int16_us = (ThreadMicros() - t0) / n;
    const double agreement = Agreement(words, reference);
    std::printf(
        "6000 words, beam %d: %.1f%% exact, %.2f us CPU per descriptor (int16 kernels %.2f us, "
        "exact scan %.2f us)\n",
        beam, 100.0 * agreement, us, int16_us, exact_us);
    if (beam == TreeWordAssignerOptions().beam) {
      EXPECT_GT(agreement, 0.6);
      EXPECT_LT(us, exact_us);
    }
  }
}

TEST(TreeWordAssigner, BalancedTreeOnSkewedWordsBoundsTheScanAndFindsTheExactWord) {
  // The skew that made plain k-means trees unbalanced (6,000 words in 30
  // Zipf-sized tight clusters); queries: a random word plus uniform noise of
  // +-12 per entry (twice the clusters' spread). Measured, beam 1 / 2 / 3 / 4:
  // 36 / 53 / 64 / 73% exact (the plain k-means tree: 41 / 60 / 69 / 75%,
  // leaves of up to 63 words, at about the same cost at these sizes).
  const testing::SkewedWords skewed = testing::MakeSkewedWords(6000, 30, 6, 2);
  const FloatDescriptorMatrix& words = skewed.words;
  const VocabularyTree tree = RoundedTree(BuildVocabularyTree(words, 10, 3, 0));
  std::mt19937_64 rng(9);
  const int64_t n = 3000;
  DescriptorMatrix queries(n, kDescriptorDim);
  for (int64_t q = 0; q < n; ++q) {
    const int64_t w = static_cast<int64_t>(rng() % 6000);
    for (int d = 0; d < kDescriptorDim; ++d) {
      const int v = static_cast<int>(words(w, d)) + static_cast<int>(rng() % 25) - 12;
      queries(q, d) = static_cast<uint8_t>(std::clamp(v, 0, 255));
    }
  }
  const std::vector<int32_t> reference = AssignWordsExact(words, queries.data(), n);
  // A leaf holds at most 6 words (vocabulary_test), so beam x 6 candidates.
  EXPECT_LE(*std::max_element(tree.num_words[2].begin(), tree.num_words[2].end()), 6);
  for (int beam : {1, 2, 3, 4}) {
    TreeWordAssignerOptions options;
    options.beam = beam;
    const TreeWordAssigner assigner(words, tree, options);
    const double t0 = ThreadMicros();
    const double agreement = Agreement(assigner.Assign(queries.data(), n), reference);
    const double us = (ThreadMicros() - t0) / n;
    std::printf("skewed 6000 words, beam %d: %.1f%% exact, %.2f us CPU per descriptor\n", beam,
                100.0 * agreement, us);
    if (beam == TreeWordAssignerOptions().beam) {
      EXPECT_GT(agreement, 0.6);
    }
  }
}

TEST(TreeWordAssigner, ByteKernelsGiveTheInt16KernelsWords) {
  const Problem p = MakeProblem(600, 2000, 7);
  const int64_t n = p.queries.rows();
  // The byte path runs with AVX2 or AVX-512 VNNI (ByteDescriptorScan's own
  // tests cover its portable kernel). Trees whose groups span 1-2 blocks
  // (10 x 10 nodes, 6 words a leaf), 11 blocks (7 leaves of ~86 words: an odd
  // count, the AVX2 kernel's three-block tail) and 5 blocks (16 leaves).
  const bool simd = ScoreKernelName(ScoreKernel::kAuto) != "portable";
  std::vector<ScoreKernel> kernels = {ScoreKernel::kAuto};
  for (ScoreKernel k : {ScoreKernel::kAvx2, ScoreKernel::kAvx512Vnni})
    if (ScoreKernelSupported(k)) kernels.push_back(k);
  for (const auto& [branching, levels] :
       std::vector<std::pair<int, int>>{{10, 2}, {7, 1}, {16, 1}}) {
    const VocabularyTree tree = RoundedTree(BuildVocabularyTree(p.words, branching, levels, 0));
    for (int beam : {1, 2, 3, 100}) {
      TreeWordAssignerOptions int16;
      int16.beam = beam;
      int16.byte_kernels = false;
      const TreeWordAssigner b(p.words, tree, int16);
      EXPECT_FALSE(b.uses_byte_kernels());
      const std::vector<int32_t> expected = b.Assign(p.queries.data(), n);
      for (ScoreKernel kernel : kernels) {
        TreeWordAssignerOptions bytes;
        bytes.beam = beam;
        bytes.kernel = kernel;
        const TreeWordAssigner a(p.words, tree, bytes);
        EXPECT_EQ(a.uses_byte_kernels(), simd);
        EXPECT_EQ(a.Assign(p.queries.data(), n), expected)
            << ScoreKernelName(kernel) << " branching " << branching << " beam " << beam;
      }
      // The portable kernel keeps the int16 path (faster there).
      TreeWordAssignerOptions portable;
      portable.beam = beam;
      portable.kernel = ScoreKernel::kPortable;
      EXPECT_FALSE(TreeWordAssigner(p.words, tree, portable).uses_byte_kernels());
    }
  }
  const VocabularyTree tree = RoundedTree(BuildVocabularyTree(p.words, 10, 2, 0));
  // Covering beam and no levels: the exact scan's words.
  const std::vector<int32_t> exact = AssignWordsExact(p.words, p.queries.data(), n);
  TreeWordAssignerOptions all;
  all.beam = 100;
  EXPECT_EQ(TreeWordAssigner(p.words, tree, all).Assign(p.queries.data(), n), exact);
  const TreeWordAssigner flat(p.words, VocabularyTree(), all);
  EXPECT_EQ(flat.uses_byte_kernels(), simd);
  EXPECT_EQ(flat.Assign(p.queries.data(), n), exact);
  // A fractional centre anywhere: the int16 kernels.
  FloatDescriptorMatrix fractional = p.words;
  fractional(5, 3) += 0.5f;
  EXPECT_FALSE(TreeWordAssigner(fractional, tree, all).uses_byte_kernels());
}

TEST(TreeWordAssigner, RejectsTreesThatDoNotCoverTheWords) {
  const Problem p = MakeProblem(100, 10, 5);
  VocabularyTree tree = BuildVocabularyTree(p.words, 10, 2, 0);
  const FloatDescriptorMatrix fewer = p.words.topRows(90);
  EXPECT_THROW(TreeWordAssigner(fewer, tree, TreeWordAssignerOptions()), std::invalid_argument);
  tree.centres[1] = tree.centres[1].topRows(50).eval();  // a copy: no aliasing
  EXPECT_THROW(TreeWordAssigner(p.words, tree, TreeWordAssignerOptions()), std::invalid_argument);
  TreeWordAssignerOptions bad;
  bad.beam = 0;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace hybridmap
