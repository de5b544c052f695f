#include "hybridmap/retrieval/byte_descriptor_scan.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>

namespace hybridmap {
namespace {

std::vector<ScoreKernel> SupportedKernels() {
  std::vector<ScoreKernel> kernels;
  for (ScoreKernel k : {ScoreKernel::kPortable, ScoreKernel::kAvx2, ScoreKernel::kAvx512Vnni})
    if (ScoreKernelSupported(k)) kernels.push_back(k);
  return kernels;
}

DescriptorMatrix RandomDescriptors(int n, uint64_t seed, int max_value = 255) {
  std::mt19937_64 rng(seed);
  DescriptorMatrix d(n, kDescriptorDim);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < kDescriptorDim; ++k)
      d(i, k) = static_cast<uint8_t>(rng() % (max_value + 1));
  return d;
}

// Brute force in index order: the reference of every kernel.
void Reference(const DescriptorMatrix& points, const uint8_t* x, int32_t* best, int64_t* d1,
               int64_t* d2) {
  *best = -1;
  *d1 = *d2 = std::numeric_limits<int64_t>::max();
  for (int64_t p = 0; p < points.rows(); ++p) {
    const int64_t d = DescriptorDistanceSquared(x, points.row(p).data());
    if (d < *d1) {
      *d2 = *d1;
      *d1 = d;
      *best = static_cast<int32_t>(p);
    } else if (d < *d2) {
      *d2 = d;
    }
  }
}

void ExpectMatchesReference(const DescriptorMatrix& points, const DescriptorMatrix& queries,
                            ScoreKernel kernel) {
  const ByteDescriptorScan scan(points, kernel);
  std::vector<int32_t> scratch;
  for (int64_t begin = 0; begin < queries.rows(); begin += ByteDescriptorScan::kGroup) {
    const int count =
        static_cast<int>(std::min<int64_t>(ByteDescriptorScan::kGroup, queries.rows() - begin));
    const uint8_t* group[ByteDescriptorScan::kGroup];
    for (int i = 0; i < count; ++i) group[i] = queries.row(begin + i).data();
    int32_t best[ByteDescriptorScan::kGroup];
    int64_t d1[ByteDescriptorScan::kGroup], d2[ByteDescriptorScan::kGroup];
    scan.NearestTwo(group, count, best, d1, d2, &scratch);
    for (int i = 0; i < count; ++i) {
      int32_t rb;
      int64_t r1, r2;
      Reference(points, group[i], &rb, &r1, &r2);
      EXPECT_EQ(best[i], rb) << ScoreKernelName(kernel) << " query " << begin + i;
      EXPECT_EQ(d1[i], r1) << ScoreKernelName(kernel) << " query " << begin + i;
      EXPECT_EQ(d2[i], r2) << ScoreKernelName(kernel) << " query " << begin + i;
    }
  }
}

TEST(ByteDescriptorScan, EveryKernelGivesTheExactNearestTwo) {
  // 147 points: nine full blocks and a partial one; 21 queries: two groups
  // of 8 and a partial group.
  const DescriptorMatrix points = RandomDescriptors(147, 1);
  const DescriptorMatrix queries = RandomDescriptors(21, 2);
  for (ScoreKernel kernel : SupportedKernels()) ExpectMatchesReference(points, queries, kernel);
}

TEST(ByteDescriptorScan, ExtremeValuesDoNotOverflow) {
  // All-255 and all-0 descriptors give the largest dot products and norms.
  DescriptorMatrix points(3, kDescriptorDim);
  points.row(0).setConstant(255);
  points.row(1).setConstant(0);
  points.row(2).setConstant(128);
  DescriptorMatrix queries(2, kDescriptorDim);
  queries.row(0).setConstant(255);
  queries.row(1).setConstant(0);
  for (ScoreKernel kernel : SupportedKernels()) ExpectMatchesReference(points, queries, kernel);
}

TEST(ByteDescriptorScan, TiesGoToTheLowerIndexAndSecondEqualsFirst) {
  // Point 20 duplicates point 3 (another lane, another block): the query equal
  // to them has d1 = d2 = 0 and best 3.
  DescriptorMatrix points = RandomDescriptors(40, 3, 120);
  points.row(20) = points.row(3);
  for (ScoreKernel kernel : SupportedKernels()) {
    const ByteDescriptorScan scan(points, kernel);
    const uint8_t* q = points.row(3).data();
    int32_t best;
    int64_t d1, d2;
    std::vector<int32_t> scratch;
    scan.NearestTwo(&q, 1, &best, &d1, &d2, &scratch);
    EXPECT_EQ(best, 3) << ScoreKernelName(kernel);
    EXPECT_EQ(d1, 0) << ScoreKernelName(kernel);
    EXPECT_EQ(d2, 0) << ScoreKernelName(kernel);
  }
}

TEST(ByteDescriptorScan, FewPointsLeaveNeighboursAbsent) {
  const DescriptorMatrix queries = RandomDescriptors(2, 4);
  const uint8_t* q[2] = {queries.row(0).data(), queries.row(1).data()};
  for (ScoreKernel kernel : SupportedKernels()) {
    std::vector<int32_t> scratch;
    int32_t best[2];
    int64_t d1[2], d2[2];
    const ByteDescriptorScan empty(DescriptorMatrix(0, kDescriptorDim), kernel);
    empty.NearestTwo(q, 2, best, d1, d2, &scratch);
    EXPECT_EQ(best[0], -1);
    EXPECT_EQ(d1[0], std::numeric_limits<int64_t>::max());
    const ByteDescriptorScan one(RandomDescriptors(1, 5), kernel);
    one.NearestTwo(q, 2, best, d1, d2, &scratch);
    EXPECT_EQ(best[1], 0);
    EXPECT_LT(d1[1], std::numeric_limits<int64_t>::max());
    EXPECT_EQ(d2[1], std::numeric_limits<int64_t>::max());
  }
}

TEST(ByteDescriptorScan, GroupScoresAreExactDistancesLessTheQueryNorm) {
  // Groups of 0, 1, 10, 16, 17 and 40 points: empty, partial, full and
  // multi-block groups (of either block size), each starting its own block.
  const std::vector<int64_t> offsets = {0, 0, 1, 11, 27, 44, 84};
  const DescriptorMatrix points = RandomDescriptors(84, 7);
  const DescriptorMatrix queries = RandomDescriptors(5, 8);
  for (ScoreKernel kernel : SupportedKernels()) {
    const ByteDescriptorScan scan(points, offsets, kernel);
    ASSERT_EQ(scan.num_groups(), 6);
    // The largest group (40 points) rounded up to whole blocks.
    ASSERT_EQ(scan.lanes(), kernel == ScoreKernel::kAvx512Vnni ? 16 : 8);
    ASSERT_EQ(scan.max_padded_group_size(), (40 + scan.lanes() - 1) / scan.lanes() * scan.lanes());
    std::vector<int32_t> scores(scan.max_padded_group_size());
    for (int64_t q = 0; q < queries.rows(); ++q) {
      ByteDescriptorScan::Query query;
      query.Set(queries.row(q).data());
      int32_t norm2 = 0;
      for (int k = 0; k < kDescriptorDim; ++k) norm2 += queries(q, k) * queries(q, k);
      for (int64_t g = 0; g < scan.num_groups(); ++g) {
        ASSERT_EQ(scan.group_size(g), offsets[g + 1] - offsets[g]);
        scan.ScoreGroup(query, g, scores.data());
        for (int64_t i = 0; i < scan.group_size(g); ++i)
          EXPECT_EQ(scores[i] + norm2, DescriptorDistanceSquared(queries.row(q).data(),
                                                                 points.row(offsets[g] + i).data()))
              << ScoreKernelName(kernel) << " group " << g << " point " << i;
      }
    }
  }
}

TEST(ByteDescriptorScan, QueryHoldsTheDescriptorItsNormsAndInt16Copy) {
  const DescriptorMatrix d = RandomDescriptors(20, 12);
  DescriptorMatrix extremes(2, kDescriptorDim);
  extremes.row(0).setConstant(255);
  extremes.row(1).setConstant(0);
  for (const DescriptorMatrix* m : std::vector<const DescriptorMatrix*>{&d, &extremes}) {
    for (int64_t r = 0; r < m->rows(); ++r) {
      ByteDescriptorScan::Query query;
      query.Set(m->row(r).data());
      int32_t l1 = 0, norm2 = 0;
      for (int k = 0; k < kDescriptorDim; ++k) {
        const int32_t v = (*m)(r, k);
        l1 += v;
        norm2 += v * v;
        EXPECT_EQ(query.x16[k], v);
      }
      EXPECT_EQ(query.x, m->row(r).data());
      EXPECT_EQ(query.l1, l1);
      EXPECT_EQ(query.norm2, norm2);
    }
  }
}

TEST(ByteDescriptorScan, BatchScoresAreEachQuerysGroupScores) {
  // Groups of 1-40 points (1-5 blocks of either size: the AVX2 kernel's
  // single-block, paired and three-block tiles) and batches of 1-13
  // descriptors (its tiles of 8, 4, 2 and 1).
  const std::vector<int64_t> offsets = {0, 3, 11, 27, 44, 84};
  const DescriptorMatrix points = RandomDescriptors(84, 13);
  const DescriptorMatrix queries = RandomDescriptors(13, 14);
  for (ScoreKernel kernel : SupportedKernels()) {
    const ByteDescriptorScan scan(points, offsets, kernel);
    std::vector<ByteDescriptorScan::Query> prepared(queries.rows());
    for (int64_t q = 0; q < queries.rows(); ++q) prepared[q].Set(queries.row(q).data());
    const int64_t stride = scan.max_padded_group_size();
    std::vector<int32_t> single(stride), batch(queries.rows() * stride);
    for (int count = 1; count <= queries.rows(); ++count) {
      std::vector<const ByteDescriptorScan::Query*> batch_queries;
      std::vector<int32_t*> rows;
      for (int i = 0; i < count; ++i) {
        batch_queries.push_back(&prepared[i]);
        rows.push_back(batch.data() + i * stride);
      }
      for (int64_t g = 0; g < scan.num_groups(); ++g) {
        scan.ScoreGroupBatch(batch_queries.data(), count, g, rows.data());
        for (int i = 0; i < count; ++i) {
          scan.ScoreGroup(prepared[i], g, single.data());
          for (int64_t p = 0; p < scan.group_size(g); ++p)
            ASSERT_EQ(rows[i][p], single[p]) << ScoreKernelName(kernel) << " batch of " << count
                                             << " group " << g << " descriptor " << i;
        }
      }
    }
  }
}

TEST(ByteDescriptorScan, SelectLeastIsAStableSelection) {
  // Groups of 1, 10, 16 and 40 points with duplicated rows (tied scores):
  // the k least must come as a stable sort of (score, position) gives them.
  const std::vector<int64_t> offsets = {0, 1, 11, 27, 67};
  DescriptorMatrix points = RandomDescriptors(67, 10, 60);
  points.row(5) = points.row(3);
  points.row(9) = points.row(3);
  points.row(50) = points.row(20);
  points.row(30) = points.row(60);
  const DescriptorMatrix queries = RandomDescriptors(6, 11, 60);
  for (ScoreKernel kernel : SupportedKernels()) {
    const ByteDescriptorScan scan(points, offsets, kernel);
    std::vector<int32_t> scratch(scan.max_padded_group_size()), scores(scratch.size());
    for (int64_t q = 0; q < queries.rows() + 3; ++q) {
      // The last three queries equal tied points.
      const uint8_t* x = q < queries.rows() ? queries.row(q).data()
                                            : points.row(std::vector<int>{3, 20, 60}[q - 6]).data();
      ByteDescriptorScan::Query query;
      query.Set(x);
      for (int64_t g = 0; g < scan.num_groups(); ++g) {
        const int count = static_cast<int>(scan.group_size(g));
        scan.ScoreGroup(query, g, scores.data());
        std::vector<int32_t> order(count);
        for (int i = 0; i < count; ++i) order[i] = i;
        std::stable_sort(order.begin(), order.end(),
                         [&](int32_t a, int32_t b) { return scores[a] < scores[b]; });
        for (int k : {1, 2, 3, count}) {
          if (k > count) continue;
          std::vector<int32_t> positions(k), least(k);
          scan.ScoreGroup(query, g, scratch.data());
          scan.SelectLeast(g, k, scratch.data(), positions.data(), least.data());
          for (int t = 0; t < k; ++t) {
            EXPECT_EQ(positions[t], order[t])
                << ScoreKernelName(kernel) << " group " << g << " k " << k << " rank " << t;
            EXPECT_EQ(least[t], scores[order[t]]);
          }
        }
      }
    }
  }
}

TEST(ByteDescriptorScan, RejectsMalformedGroupsAndNearestTwoOverGroups) {
  const DescriptorMatrix points = RandomDescriptors(10, 9);
  EXPECT_THROW(ByteDescriptorScan(points, std::vector<int64_t>{0, 5}), std::invalid_argument);
  EXPECT_THROW(ByteDescriptorScan(points, std::vector<int64_t>{0, 6, 4, 10}),
               std::invalid_argument);
  EXPECT_THROW(ByteDescriptorScan(points, std::vector<int64_t>{10}), std::invalid_argument);
  const ByteDescriptorScan grouped(points, std::vector<int64_t>{0, 4, 10});
  const uint8_t* q = points.row(0).data();
  int32_t best;
  int64_t d1, d2;
  std::vector<int32_t> scratch;
  EXPECT_THROW(grouped.NearestTwo(&q, 1, &best, &d1, &d2, &scratch), std::logic_error);
}

TEST(ByteDescriptorScan, RejectsOversizedGroups) {
  const ByteDescriptorScan scan(RandomDescriptors(4, 6));
  std::vector<int32_t> scratch;
  EXPECT_THROW(
      scan.NearestTwo(nullptr, ByteDescriptorScan::kGroup + 1, nullptr, nullptr, nullptr, &scratch),
      std::invalid_argument);
}

}  // namespace
}  // namespace hybridmap
