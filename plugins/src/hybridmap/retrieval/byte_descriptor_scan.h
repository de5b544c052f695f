// Exact integer distances of uint8 SIFT descriptors to a set of uint8
// descriptors by full scans: the nearest two of the whole set (the full
// points of a compressed map, VPS's global ratio test) or the distances to one
// group of the set (the children of a vocabulary-tree node, the words of a
// leaf: TreeWordAssigner's descent over integer centres), for one descriptor
// or a batch of descriptors sharing each loaded block.
//
// Distances are exact integers: |x - p|^2 = |x|^2 + |p|^2 - 2 x . p. Points
// are stored in interleaved blocks (one vector holds a few dimensions of
// `lanes()` points; each group starts a block):
//   * AVX-512 VNNI: x . p with vpdpbusd (unsigned x byte times signed byte,
//     64 products per instruction) on the points shifted to signed bytes,
//     p - 128, with 128 |x|_1 added back; blocks of 16 points.
//   * AVX2: vpmaddwd on int16 copies (16 products per instruction), blocks
//     of 8 points (one 256-bit vector of int32 scores), tiles of 4
//     descriptors x 2 blocks (8 accumulators) so that each loaded vector and
//     each broadcast dimension pair serves several products.
//   * portable: a byte loop over the rows.
// NearestTwo keeps the two least distances of each descriptor per lane and
// reduces them once per descriptor (no branch per point). All kernels give
// the same integers, so results never depend on the machine. Ties go to the
// lower point index.
//
// Measured on DTU scan37 at 1.5% (147 full points, 13K features a query,
// VPS "global" ratio test, one thread, load average 8-11 on 2 cores):
// VPS matching 10.9 -> 3.7 ms median per query (wall clock; median over
// queries of the least of 4 runs: 18.7 -> 6.1 ms) with AVX-512 VNNI against
// the int16 QuantizedWords scan with a scalar top-two pass it replaces. With
// AVX2 (AMD EPYC, Zen 2; 161 full points, 12.5K features), against the same
// scan: 28 -> 38 G products/s (56 -> 78% of vpmaddwd's peak,
// bench_score_kernels), matching 11.1 -> 6.8-7.6 ms a query.
#pragma once

#include <cstdint>
#include <vector>

#include "hybridmap/retrieval/quantized_words.h"  // ScoreKernel
#include "hybridmap/util/types.h"

namespace hybridmap {

class ByteDescriptorScan {
 public:
  // Queries searched together (the most NearestTwo accepts per call).
  static constexpr int kGroup = 8;

  // Copies `points` (any number of rows, also 0) as one group. kAuto picks
  // the fastest supported kernel; an unsupported explicit kernel throws
  // std::invalid_argument.
  explicit ByteDescriptorScan(const DescriptorMatrix& points,
                              ScoreKernel kernel = ScoreKernel::kAuto);
  // Groups of consecutive rows: group g is rows [offsets[g], offsets[g + 1])
  // (CSR, offsets[0] = 0, last = rows; empty groups allowed). Throws
  // std::invalid_argument on malformed offsets.
  ByteDescriptorScan(const DescriptorMatrix& points, const std::vector<int64_t>& group_offsets,
                     ScoreKernel kernel = ScoreKernel::kAuto);

  int64_t size() const { return num_points_; }
  int64_t num_groups() const { return static_cast<int64_t>(group_offsets_.size()) - 1; }
  int64_t group_size(int64_t group) const {
    return group_offsets_[group + 1] - group_offsets_[group];
  }
  // Points per interleaved block: 16 (AVX-512 VNNI) or 8 (other kernels).
  int lanes() const { return lanes_; }
  // Entries ScoreGroup may write: the largest group rounded up to a block.
  int64_t max_padded_group_size() const { return max_padded_group_; }
  ScoreKernel kernel() const { return kernel_; }

  // A descriptor prepared for ScoreGroup.
  struct Query {
    const uint8_t* x = nullptr;
    alignas(32) int16_t x16[kDescriptorDim];  // x as int16 (the AVX2 kernel's operand)
    int32_t l1 = 0;                           // |x|_1
    int32_t norm2 = 0;                        // |x|^2
    void Set(const uint8_t* descriptor);
  };
  // scores[i] = |p|^2 - 2 x . p (the squared distance less |x|^2, exact) of
  // the i-th point of `group`; writes up to max_padded_group_size() entries
  // (those past group_size are larger than any real score). Thread-safe
  // (const).
  void ScoreGroup(const Query& query, int64_t group, int32_t* scores) const;
  // ScoreGroup of `count` descriptors against one group: rows[i] receives
  // queries[i]'s scores. The AVX2 kernel scores 4 descriptors per pass over
  // the group's blocks.
  void ScoreGroupBatch(const Query* const* queries, int count, int64_t group,
                       int32_t* const* rows) const;
  // The k <= group_size(group) least of a row of ScoreGroup's scores and
  // their positions in the group, ascending by (score, position), as a stable
  // sort would give them. May overwrite `scores`. The SIMD kernels select in
  // vector lanes (no branch per point).
  void SelectLeast(int64_t group, int k, int32_t* scores, int32_t* positions, int32_t* least) const;

  // The two nearest points of each of `count` <= kGroup descriptors (128
  // uint8 each): best[i] (-1 without points), d1[i] / d2[i] squared
  // distances (INT64_MAX when absent; d2 == d1 when two points tie). Ties go
  // to the lower point index. `scores` is scratch space, reused between
  // calls. Thread-safe (const). Over all points (needs a single group).
  void NearestTwo(const uint8_t* const* descriptors, int count, int32_t* best, int64_t* d1,
                  int64_t* d2, std::vector<int32_t>* scores) const;

 private:
  int64_t num_points_ = 0;
  ScoreKernel kernel_ = ScoreKernel::kPortable;
  int lanes_ = 8;
  std::vector<int64_t> group_offsets_;      // rows per group (CSR)
  std::vector<int64_t> group_first_block_;  // blocks per group (CSR)
  int64_t max_padded_group_ = 0;
  std::vector<uint8_t> rows_;         // portable kernel: [N, 128] as given
  std::vector<int8_t> byte_blocks_;   // AVX-512: [blocks, 32 quads, 16 points, 4] p - 128
  std::vector<int16_t> pair_blocks_;  // AVX2: [blocks, 64 pairs, 8 points, 2] p
  std::vector<int32_t> norms_;        // [blocks * lanes] |p|^2, padding huge
};

}  // namespace hybridmap
