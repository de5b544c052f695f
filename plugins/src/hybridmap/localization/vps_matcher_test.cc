// VPS matching on hand-made descriptors and words.
#include "hybridmap/localization/vps_matcher.h"

#include <gtest/gtest.h>

#include <algorithm>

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

TEST(VPSMatcher, EarlyTerminationAtNt) {
  const Fixture fx = MakeFixture();
  VPSMatcher matcher(fx.full, fx.full_word, fx.compressed_word, 4);
  DescriptorMatrix q(3, kDescriptorDim);
  SetDescriptor(q.row(0).data(), 235);  // word 2 -> point 5 (cost 3)
  SetDescriptor(q.row(1).data(), 60);   // word 1 -> point 2 (cost 1)
  SetDescriptor(q.row(2).data(), 95);   // word 0 -> point 0 (cost 2)
  const std::vector<int32_t> words = {2, 1, 0};
  VPSOptions options;
  options.accept_single_candidate = true;  // word 1 holds a single point
  options.max_num_matches = 2;
  VPSResult r = matcher.Match(q.data(), words, options);
  ASSERT_EQ(r.unique.size(), 2u);
  EXPECT_EQ(r.unique[0].feature, 1);
  EXPECT_EQ(r.unique[1].feature, 2);
  EXPECT_EQ(r.num_features_searched, 2);  // the expensive feature never searched
  for (int nt : {0, -1}) {
    options.max_num_matches = nt;  // infinity
    r = matcher.Match(q.data(), words, options);
    EXPECT_EQ(r.unique.size(), 3u);
  }
  options.max_num_matches = 1;
  r = matcher.Match(q.data(), words, options);
  EXPECT_EQ(r.unique.size(), 1u);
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
  // A map without full points matches nothing (the localizer rejects it).
  DescriptorMatrix none(0, kDescriptorDim);
  VPSMatcher empty(none, {}, {0}, 1);
  r = empty.Match(q.data(), {0, 0}, VPSOptions());
  EXPECT_TRUE(r.unique.empty());
  EXPECT_EQ(r.multi.size(), 2u);
}

}  // namespace
}  // namespace hybridmap
