// VPS matching on hand-made descriptors and words.
#include "hybridmap/localization/vps_matcher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "hybridmap/retrieval/word_assigner.h"

namespace hybridmap {
namespace {

// Descriptor with value `a` in dimension 0 and `b` in dimension 1.
void SetDescriptor(uint8_t* row, int a, int b = 0) {
  std::fill(row, row + kDescriptorDim, 0);
  row[0] = static_cast<uint8_t>(a);
  row[1] = static_cast<uint8_t>(b);
}

struct Fixture {
  DescriptorMatrix full;
  std::vector<int32_t> full_word;
  std::vector<int32_t> compressed_word;
};

// Word 0: points 0 (a=100), 1 (a=200)             cost 2
// Word 1: point 2 (a=50)                          cost 1 (single candidate)
// Word 2: points 3 (a=10), 4 (a=20), 5 (a=240)    cost 3
// Word 3: no full points; compressed points 0, 1, 2
// Word 2: compressed point 3
Fixture MakeFixture() {
  Fixture f;
  f.full.resize(6, kDescriptorDim);
  const int a[6] = {100, 200, 50, 10, 20, 240};
  for (int i = 0; i < 6; ++i) SetDescriptor(f.full.row(i).data(), a[i]);
  f.full_word = {0, 0, 1, 2, 2, 2};
  f.compressed_word = {3, 3, 3, 2};
  return f;
}

TEST(VPSMatcher, RatioTestAndOrder) {
  const Fixture fx = MakeFixture();
  VPSMatcher matcher(fx.full, fx.full_word, fx.compressed_word, 4);
  EXPECT_EQ(matcher.NumFullPointsInWord(2), 3);
  EXPECT_EQ(matcher.NumCompressedPointsInWord(3), 3);
  // Features: 0 -> word 2 near point 5 (d1 = 5, d2 = 220: passes)
  //           1 -> word 0 between points (a = 150: d1 = d2 = 50: fails)
  //           2 -> word 0 near point 1 (a = 190: d1 = 10, d2 = 90: passes)
  //           3 -> word 1 single candidate
  //           4 -> word 3 (no full points)
  //           5 -> word 2, a = 15: d1 = 5, d2 = 5 -> fails
  DescriptorMatrix q(6, kDescriptorDim);
  const int qa[6] = {235, 150, 190, 60, 0, 15};
  for (int i = 0; i < 6; ++i) SetDescriptor(q.row(i).data(), qa[i]);
  const std::vector<int32_t> words = {2, 0, 0, 1, 3, 2};
  VPSOptions options;
  EXPECT_EQ(options.ratio_test_scope, "global");
  options.ratio_test_scope = "word";              // VPS's in-word test
  EXPECT_FALSE(options.accept_single_candidate);  // the paper's two-neighbour test
  options.accept_single_candidate = true;
  const VPSResult r = matcher.Match(q.data(), words, options);
  // Searched in order of cost: feature 3 (cost 1), 1, 2 (cost 2), 0, 5 (cost 3).
  EXPECT_EQ(r.num_features_searched, 5);
  EXPECT_EQ(r.num_distance_computations, 1 + 2 + 2 + 3 + 3);
  ASSERT_EQ(r.unique.size(), 3u);
  EXPECT_EQ(r.unique[0].feature, 3);  // cheapest first
  EXPECT_EQ(r.unique[0].point, 2);
  EXPECT_FLOAT_EQ(r.unique[0].distance, 10.f);
  EXPECT_EQ(r.unique[1].feature, 2);
  EXPECT_EQ(r.unique[1].point, 1);
  EXPECT_EQ(r.unique[2].feature, 0);
  EXPECT_EQ(r.unique[2].point, 5);
  // Multi-matches: every feature to every compressed point in its word.
  // Features 0 and 5 (word 2) -> compressed 3; feature 4 (word 3) -> 0, 1, 2.
  ASSERT_EQ(r.multi.size(), 5u);
  EXPECT_EQ(r.multi[0].feature, 0);
  EXPECT_EQ(r.multi[0].point, 3);
  EXPECT_EQ(r.multi[1].feature, 4);
  EXPECT_EQ(r.multi[3].point, 2);
  EXPECT_EQ(r.multi[4].feature, 5);

  // Single-candidate words rejected on request.
  options.accept_single_candidate = false;
  const VPSResult r2 = matcher.Match(q.data(), words, options);
  ASSERT_EQ(r2.unique.size(), 2u);
  EXPECT_EQ(r2.unique[0].feature, 2);

  // Stricter ratio threshold: feature 2's ratio 10 / 90 = 0.11 fails at 0.1.
  options.ratio_test = 0.1;
  const VPSResult r3 = matcher.Match(q.data(), words, options);
  for (const auto& m : r3.unique) EXPECT_NE(m.feature, 2);  // 10 / 90 = 0.11 > 0.1
}

TEST(VPSMatcher, PriorityOrderIsAStableSortByCost) {
  // Costs of one and two bytes, ties, left-out features and "search last".
  constexpr int64_t kLast = std::numeric_limits<int64_t>::max();
  std::mt19937_64 rng(5);
  std::vector<int64_t> costs(3000);
  for (int64_t& c : costs) {
    const int kind = static_cast<int>(rng() % 10);
    c = kind == 0   ? -1
        : kind == 1 ? kLast
        : kind == 2 ? 0xffffffffLL
                    : static_cast<int64_t>(rng() % 700);
  }
  std::vector<int32_t> expected;
  for (size_t i = 0; i < costs.size(); ++i)
    if (costs[i] >= 0) expected.push_back(static_cast<int32_t>(i));
  const auto key = [&](int32_t i) { return std::min<int64_t>(costs[i], 0xffffffffLL); };
  std::stable_sort(expected.begin(), expected.end(),
                   [&](int32_t a, int32_t b) { return key(a) < key(b); });
  EXPECT_EQ(PriorityOrder(costs), expected);
  EXPECT_TRUE(PriorityOrder({}).empty());
  EXPECT_EQ(PriorityOrder({-1, 0, kLast, 0}), (std::vector<int32_t>{1, 3, 2}));
}

TEST(VPSMatcher, EarlyTerminationAtNt) {
  const Fixture fx = MakeFixture();
  VPSMatcher matcher(fx.full, fx.full_word, fx.compressed_word, 4);
  DescriptorMatrix q(3, kDescriptorDim);
  SetDescriptor(q.row(0).data(), 235);  // word 2 -> point 5 (cost 3)
  SetDescriptor(q.row(1).data(), 60);   // word 1 -> point 2 (cost 1)
  SetDescriptor(q.row(2).data(), 95);   // word 0 -> point 0 (cost 2)
  const std::vector<int32_t> words = {2, 1, 0};
  VPSOptions options;
  options.ratio_test_scope = "word";
  options.accept_single_candidate = true;  // word 1 holds a single point
  options.max_num_matches = 2;
  VPSResult r = matcher.Match(q.data(), words, options);
  ASSERT_EQ(r.unique.size(), 2u);
  EXPECT_EQ(r.unique[0].feature, 1);
  EXPECT_EQ(r.unique[1].feature, 2);
  EXPECT_EQ(r.num_features_searched, 2);  // the expensive feature never searched
  EXPECT_TRUE(r.stopped_at_limit);
  for (int nt : {0, -1}) {
    options.max_num_matches = nt;  // infinity
    r = matcher.Match(q.data(), words, options);
    EXPECT_EQ(r.unique.size(), 3u);
    EXPECT_FALSE(r.stopped_at_limit);
  }
  options.max_num_matches = 1;
  r = matcher.Match(q.data(), words, options);
  EXPECT_EQ(r.unique.size(), 1u);
  EXPECT_TRUE(r.stopped_at_limit);
  // N_t reached by the last feature: nothing was left to search.
  options.max_num_matches = 3;
  r = matcher.Match(q.data(), words, options);
  EXPECT_EQ(r.unique.size(), 3u);
  EXPECT_FALSE(r.stopped_at_limit);
}

TEST(VPSMatcher, PointKeepsOnlyItsBestFeature) {
  const Fixture fx = MakeFixture();
  VPSMatcher matcher(fx.full, fx.full_word, fx.compressed_word, 4);
  // Three features in word 0 all nearest to point 1 (a = 200): distances 30,
  // 5, 20. Feature order is cost then index, so the best one comes second.
  DescriptorMatrix q(3, kDescriptorDim);
  SetDescriptor(q.row(0).data(), 170);
  SetDescriptor(q.row(1).data(), 205);
  SetDescriptor(q.row(2).data(), 180);
  VPSOptions options;
  options.ratio_test_scope = "word";
  options.multi_matches = false;
  const VPSResult r = matcher.Match(q.data(), {0, 0, 0}, options);
  ASSERT_EQ(r.unique.size(), 1u);
  EXPECT_EQ(r.unique[0].point, 1);
  EXPECT_EQ(r.unique[0].feature, 1);
  EXPECT_FLOAT_EQ(r.unique[0].distance, 5.f);
  EXPECT_TRUE(r.multi.empty());
  // Replacements do not count towards N_t: with N_t = 1 the first feature
  // matched stops the search.
  options.max_num_matches = 1;
  const VPSResult r1 = matcher.Match(q.data(), {0, 0, 0}, options);
  ASSERT_EQ(r1.unique.size(), 1u);
  EXPECT_EQ(r1.unique[0].feature, 0);
}

TEST(VPSMatcher, MultiMatchCapAndErrors) {
  const Fixture fx = MakeFixture();
  VPSMatcher matcher(fx.full, fx.full_word, fx.compressed_word, 4);
  DescriptorMatrix q(2, kDescriptorDim);
  SetDescriptor(q.row(0).data(), 1);
  SetDescriptor(q.row(1).data(), 2);
  VPSOptions options;
  options.ratio_test_scope = "word";
  options.max_multi_matches_per_feature = 2;  // word 3 has 3 compressed points
  VPSResult r = matcher.Match(q.data(), {3, 2}, options);
  ASSERT_EQ(r.multi.size(), 1u);
  EXPECT_EQ(r.multi[0].feature, 1);
  options.max_multi_matches_per_feature = 3;
  r = matcher.Match(q.data(), {3, 2}, options);
  EXPECT_EQ(r.multi.size(), 4u);
  // Empty query.
  r = matcher.Match(nullptr, {}, options);
  EXPECT_TRUE(r.unique.empty());
  EXPECT_TRUE(r.multi.empty());
  // Out-of-range words are programmer errors.
  EXPECT_THROW(matcher.Match(q.data(), {4, 0}, options), std::invalid_argument);
  EXPECT_THROW(VPSMatcher(fx.full, {0, 0, 1, 2, 2, 9}, fx.compressed_word, 4),
               std::invalid_argument);
  EXPECT_THROW(VPSMatcher(fx.full, {0, 0}, fx.compressed_word, 4), std::invalid_argument);
  options.ratio_test = 0.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options.ratio_test = 0.7;
  // A map without full points matches nothing (the localizer rejects it).
  DescriptorMatrix none(0, kDescriptorDim);
  VPSMatcher empty(none, {}, {0}, 1);
  r = empty.Match(q.data(), {0, 0}, options);
  EXPECT_TRUE(r.unique.empty());
  EXPECT_EQ(r.multi.size(), 2u);
  // Scope global needs the index; then an empty map matches nothing either.
  EXPECT_THROW(empty.Match(q.data(), {0, 0}, VPSOptions()), std::logic_error);
  empty.BuildGlobalIndex();
  r = empty.Match(q.data(), {0, 0}, VPSOptions());
  EXPECT_TRUE(r.unique.empty());
  EXPECT_EQ(r.multi.size(), 2u);
  options.ratio_test_scope = "kd-tree";
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

// ---------------------------------------------------------------- operating point

uint8_t Clamp255(double v) {
  return static_cast<uint8_t>(std::max(0.0, std::min(255.0, std::round(v))));
}

// A compressed map at a small budget: K words, F full points each alone in
// its word (the occupancy penalty spreads them), most words empty. SIFT-like
// magnitudes: word centres uniform in [0, 100] (unrelated descriptors ~460
// apart), a point = its centre + N(0, 10), a query feature of a point = the
// point + N(0, sigma) per dimension (sigma 18: ~200 apart, ratio ~0.45 to an
// unrelated point, like real SIFT matches), not +-2. Outlier features are
// descriptors of words without full points. Query words: exact nearest word.
struct SparseWorld {
  FloatDescriptorMatrix words;
  DescriptorMatrix full;
  std::vector<int32_t> full_word;
  DescriptorMatrix query;
  std::vector<int32_t> query_words;
  std::vector<int32_t> truth;  // full point of each query feature, -1 outlier
};

SparseWorld MakeSparseWorld(int num_words, int num_full, int num_seen, int num_outliers,
                            double sigma, uint64_t seed) {
  SparseWorld w;
  std::mt19937 rng(static_cast<uint32_t>(seed));
  std::uniform_real_distribution<double> centre(0.0, 100.0);
  std::normal_distribution<double> point_noise(0.0, 10.0), query_noise(0.0, sigma);
  w.words.resize(num_words, kDescriptorDim);
  for (int k = 0; k < num_words; ++k)
    for (int d = 0; d < kDescriptorDim; ++d) w.words(k, d) = static_cast<float>(centre(rng));
  w.full.resize(num_full, kDescriptorDim);
  for (int i = 0; i < num_full; ++i) {
    const int word = (i * 7919) % num_words;  // distinct words (num_words prime to 7919)
    w.full_word.push_back(word);
    for (int d = 0; d < kDescriptorDim; ++d)
      w.full(i, d) = Clamp255(w.words(word, d) + point_noise(rng));
  }
  w.query.resize(num_seen + num_outliers, kDescriptorDim);
  std::uniform_int_distribution<int> any_word(0, num_words - 1);
  for (int i = 0; i < num_seen + num_outliers; ++i) {
    const bool inlier = i < num_seen;
    int word = any_word(rng);
    while (std::find(w.full_word.begin(), w.full_word.end(), word) != w.full_word.end())
      word = any_word(rng);
    for (int d = 0; d < kDescriptorDim; ++d)
      w.query(i, d) = inlier ? Clamp255(w.full(i, d) + query_noise(rng))
                             : Clamp255(w.words(word, d) + point_noise(rng));
    w.truth.push_back(inlier ? i : -1);
  }
  w.query_words = AssignWordsExact(w.words, w.query.data(), w.query.rows());
  return w;
}

// The two nearest rows of `points` among those `keep` accepts, by brute
// force (ties to the lower row): the reference for the scans.
struct BruteForceTwo {
  int32_t best = -1;
  int64_t d1 = INT64_MAX, d2 = INT64_MAX;
};
template <typename Keep>
BruteForceTwo NearestTwoByBruteForce(const uint8_t* descriptor, const DescriptorMatrix& points,
                                     Keep keep) {
  BruteForceTwo e;
  for (int p = 0; p < points.rows(); ++p) {
    if (!keep(p)) continue;
    const int64_t d = DescriptorDistanceSquared(descriptor, points.row(p).data());
    if (d < e.d1) {
      e.d2 = e.d1;
      e.d1 = d;
      e.best = p;
    } else if (d < e.d2) {
      e.d2 = d;
    }
  }
  return e;
}

TEST(VPSMatcher, GlobalRatioTestMatchesWhenWordsHoldAtMostOneFullPoint) {
  // 1.5% of a 2 MB map with 6K words: ~32 full points, none sharing a word.
  const SparseWorld w = MakeSparseWorld(1000, 40, 30, 300, 18.0, 1);
  VPSMatcher matcher(w.full, w.full_word, {}, 1000);
  for (int word = 0; word < 1000; ++word) ASSERT_LE(matcher.NumFullPointsInWord(word), 1);
  matcher.BuildGlobalIndex();
  VPSOptions options;  // defaults: global scope, tau 0.7, N_t 100
  const VPSResult r = matcher.Match(w.query.data(), w.query_words, options);
  int correct = 0, wrong = 0;
  for (const UniqueMatch& m : r.unique) (w.truth[m.feature] == m.point ? correct : wrong)++;
  std::printf("global: %zu unique matches (%d correct, %d wrong), %ld features searched\n",
              r.unique.size(), correct, wrong, static_cast<long>(r.num_features_searched));
  EXPECT_GE(correct, 27);  // of 30 seen points
  EXPECT_LE(wrong, 1);
  // Only the features VPS searches (words holding a full point).
  options.search_empty_words = false;
  const VPSResult vps_only = matcher.Match(w.query.data(), w.query_words, options);
  int64_t in_full_words = 0;
  for (int32_t word : w.query_words) in_full_words += matcher.NumFullPointsInWord(word) > 0 ? 1 : 0;
  EXPECT_EQ(vps_only.num_features_searched, in_full_words);
  EXPECT_LE(vps_only.unique.size(), r.unique.size());
  options.search_empty_words = true;
  // The in-word test (the code before the global scope) finds nothing here:
  // no word has a second full point.
  options.ratio_test_scope = "word";
  EXPECT_TRUE(matcher.Match(w.query.data(), w.query_words, options).unique.empty());
}

TEST(VPSMatcher, GlobalScanIsExactAndKeepsPrioritisationAndEarlyStop) {
  const SparseWorld w = MakeSparseWorld(500, 120, 100, 100, 18.0, 2);
  VPSMatcher matcher(w.full, w.full_word, {}, 500);
  matcher.BuildGlobalIndex();
  // Exact two nearest by brute force, including ties to the lower index.
  std::vector<int32_t> scores;
  for (int64_t f = 0; f < w.query.rows(); f += 8) {
    const int count = static_cast<int>(std::min<int64_t>(8, w.query.rows() - f));
    const uint8_t* group[8];
    for (int i = 0; i < count; ++i) group[i] = w.query.row(f + i).data();
    int32_t best[8];
    int64_t d1[8], d2[8];
    matcher.NearestTwoGlobal(group, count, best, d1, d2, &scores);
    for (int i = 0; i < count; ++i) {
      const BruteForceTwo e = NearestTwoByBruteForce(group[i], w.full, [](int) { return true; });
      ASSERT_EQ(best[i], e.best);
      ASSERT_EQ(d1[i], e.d1);
      ASSERT_EQ(d2[i], e.d2);
    }
  }
  // Prioritisation: features of words holding full points first (all hold
  // one here), in feature order; N_t stops exactly.
  VPSOptions options;
  options.max_num_matches = 10;
  const VPSResult r = matcher.Match(w.query.data(), w.query_words, options);
  ASSERT_EQ(r.unique.size(), 10u);
  EXPECT_TRUE(r.stopped_at_limit);
  for (size_t k = 1; k < r.unique.size(); ++k)
    EXPECT_LT(r.unique[k - 1].feature, r.unique[k].feature);
  for (const UniqueMatch& m : r.unique)
    EXPECT_GT(matcher.NumFullPointsInWord(w.query_words[m.feature]), 0);
  EXPECT_EQ(r.num_distance_computations, r.num_features_searched * w.full.rows());
  // A map with one full point: no second neighbour, decided by
  // accept_single_candidate as in the word scope.
  DescriptorMatrix one = w.full.topRows(1);
  VPSMatcher single(one, {w.full_word[0]}, {}, 500);
  single.BuildGlobalIndex();
  EXPECT_TRUE(single.Match(w.query.data(), w.query_words, VPSOptions()).unique.empty());
}

// Ratio-test cells (large maps): the two nearest are exact within the query
// word's cell, the rule picks the deepest level keeping the average, and
// one cell is the global scan.
TEST(VPSMatcher, RatioTestCellsAreExactWithinTheCell) {
  EXPECT_EQ(RatioTestCellLevel(6307, 10, 3, 500), 1);  // 1.9M-point map: 631 a cell
  EXPECT_EQ(RatioTestCellLevel(3748, 10, 3, 500), 0);  // 1M points: the whole map
  EXPECT_EQ(RatioTestCellLevel(6307, 10, 3, 50), 2);
  EXPECT_EQ(RatioTestCellLevel(1000000, 10, 3, 50), 3);  // never below the leaves
  EXPECT_EQ(RatioTestCellLevel(6307, 10, 3, 0), 0);      // 0: always the whole map
  // The default: cells from 2,500 full points on (10-branch tree).
  const int default_points = VPSOptions().ratio_test_cell_points;
  EXPECT_EQ(RatioTestCellLevel(2499, 10, 3, default_points), 0);
  EXPECT_EQ(RatioTestCellLevel(2500, 10, 3, default_points), 1);
  EXPECT_EQ(RatioTestCellLevel(3748, 10, 3, default_points), 1);

  const int num_words = 500;
  const SparseWorld w = MakeSparseWorld(num_words, 120, 100, 100, 18.0, 4);
  // Cells: 7 groups of words (as a coarse tree level would give), one empty.
  std::vector<int32_t> word_cell(num_words);
  for (int word = 0; word < num_words; ++word) word_cell[word] = word % 7 == 3 ? 6 : word % 6;
  VPSMatcher matcher(w.full, w.full_word, {}, num_words);
  matcher.BuildGlobalIndex(word_cell);
  EXPECT_EQ(matcher.num_cells(), 7);
  std::vector<int32_t> scores;
  for (int64_t f = 0; f < w.query.rows(); ++f) {
    const int32_t cell = word_cell[w.query_words[f]];
    const uint8_t* d = w.query.row(f).data();
    int32_t best = -2;
    int64_t d1 = 0, d2 = 0;
    matcher.NearestTwoGlobal(&d, 1, &best, &d1, &d2, &scores, cell);
    const BruteForceTwo e =
        NearestTwoByBruteForce(d, w.full, [&](int p) { return word_cell[w.full_word[p]] == cell; });
    ASSERT_EQ(best, e.best);
    ASSERT_EQ(d1, e.d1);
    ASSERT_EQ(d2, e.d2);
  }
  // Matching through the cells decides each feature on its cell's two
  // nearest, in the same priority order, and stops at N_t exactly.
  VPSOptions options;
  options.max_num_matches = 10;
  const VPSResult r = matcher.Match(w.query.data(), w.query_words, options);
  ASSERT_LE(r.unique.size(), 10u);
  for (const UniqueMatch& m : r.unique) {
    EXPECT_EQ(word_cell[w.full_word[m.point]], word_cell[w.query_words[m.feature]]);
    EXPECT_GT(m.ratio, 0.f);
    EXPECT_LT(m.ratio, 0.7f);
  }
  // One cell holding every word is the global scan.
  VPSMatcher global(w.full, w.full_word, {}, num_words),
      one_cell(w.full, w.full_word, {}, num_words);
  global.BuildGlobalIndex();
  one_cell.BuildGlobalIndex(std::vector<int32_t>(num_words, 0));
  const VPSResult a = global.Match(w.query.data(), w.query_words, VPSOptions());
  const VPSResult b = one_cell.Match(w.query.data(), w.query_words, VPSOptions());
  ASSERT_EQ(a.unique.size(), b.unique.size());
  for (size_t k = 0; k < a.unique.size(); ++k) {
    EXPECT_EQ(a.unique[k].feature, b.unique[k].feature);
    EXPECT_EQ(a.unique[k].point, b.unique[k].point);
    EXPECT_EQ(a.unique[k].ratio, b.unique[k].ratio);
  }
  EXPECT_THROW(matcher.BuildGlobalIndex(std::vector<int32_t>(num_words - 1, 0)),
               std::invalid_argument);
  EXPECT_THROW(matcher.BuildGlobalIndex(std::vector<int32_t>(num_words, -1)),
               std::invalid_argument);
  options.ratio_test_cell_points = -1;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace hybridmap
