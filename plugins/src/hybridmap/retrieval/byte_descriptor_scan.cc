// Exact nearest-two scan of uint8 descriptors; see
// hybridmap/retrieval/byte_descriptor_scan.h.
#include "hybridmap/retrieval/byte_descriptor_scan.h"

#if defined(__x86_64__) || defined(__i386__)
#define HYBRIDMAP_X86_KERNELS 1
#include <immintrin.h>
#else
#define HYBRIDMAP_X86_KERNELS 0
#endif

#include <algorithm>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

namespace hybridmap {
namespace {

constexpr int kQuads = kDescriptorDim / 4;
constexpr int64_t kNone = std::numeric_limits<int64_t>::max();
// Norm of the padding points of the last block: their scores stay above any
// real one (|p|^2 <= 128 * 255^2 < 8.4e6, |2 x . (p - 128)| < 8.4e6).
constexpr int32_t kPaddingNorm = 1 << 30;

// Keeps the two least (distance, index) of a stream in index order: a tie
// with the least keeps the earlier index.
struct TopTwo {
  int64_t d1 = kNone, d2 = kNone;
  int32_t best = -1;
  void Offer(int64_t d, int32_t index) {
    if (d < d1) {
      d2 = d1;
      d1 = d;
      best = index;
    } else if (d < d2) {
      d2 = d;
    }
  }
};

#if HYBRIDMAP_X86_KERNELS
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"

#define HYBRIDMAP_AVX512_VNNI __attribute__((target("avx512f,avx512bw,avx512vnni")))

int32_t QuadAt(const uint8_t* x, int quad) {
  int32_t packed;
  std::memcpy(&packed, x + 4 * quad, sizeof(packed));
  return packed;
}

// Scores |p|^2 - 2 x . (p - 128) of every point for Q queries; each loaded
// block serves the Q queries (Q independent accumulator chains).
template <int Q>
HYBRIDMAP_AVX512_VNNI void ScoreBlocksAvx512(const int8_t* blocks, const int32_t* norms,
                                             int64_t num_blocks, const uint8_t* const* queries,
                                             int32_t* scores, int64_t padded) {
  constexpr int64_t kBlockBytes = kQuads * ByteDescriptorScan::kBlock * 4;
  for (int64_t b = 0; b < num_blocks; ++b) {
    __m512i acc[Q];
    for (int q = 0; q < Q; ++q) acc[q] = _mm512_setzero_si512();
    const int8_t* block = blocks + b * kBlockBytes;
    for (int k = 0; k < kQuads; ++k) {
      const __m512i p = _mm512_loadu_si512(block + k * 64);
      for (int q = 0; q < Q; ++q)
        acc[q] = _mm512_dpbusd_epi32(acc[q], _mm512_set1_epi32(QuadAt(queries[q], k)), p);
    }
    const __m512i n = _mm512_loadu_si512(norms + b * ByteDescriptorScan::kBlock);
    for (int q = 0; q < Q; ++q) {
      _mm512_storeu_si512(scores + q * padded + b * ByteDescriptorScan::kBlock,
                          _mm512_sub_epi32(n, _mm512_add_epi32(acc[q], acc[q])));
    }
  }
}

// |p|^2 - 2 x . p of the points of blocks [first, last) for one query: four
// accumulator chains over the quads (vpdpbusd's latency), 128 |x|_1 added
// back to the shifted dot product.
HYBRIDMAP_AVX512_VNNI void ScoreGroupAvx512(const int8_t* blocks, const int32_t* norms,
                                            int64_t first, int64_t last, const uint8_t* x,
                                            int32_t l1, int32_t* scores) {
  constexpr int64_t kBlockBytes = kQuads * ByteDescriptorScan::kBlock * 4;
  const __m512i shift = _mm512_set1_epi32(256 * l1);
  for (int64_t b = first; b < last; ++b) {
    const int8_t* block = blocks + b * kBlockBytes;
    __m512i acc[4] = {_mm512_setzero_si512(), _mm512_setzero_si512(), _mm512_setzero_si512(),
                      _mm512_setzero_si512()};
    for (int k = 0; k < kQuads; k += 4) {
      for (int j = 0; j < 4; ++j)
        acc[j] = _mm512_dpbusd_epi32(acc[j], _mm512_set1_epi32(QuadAt(x, k + j)),
                                     _mm512_loadu_si512(block + (k + j) * 64));
    }
    const __m512i dot =
        _mm512_add_epi32(_mm512_add_epi32(acc[0], acc[1]), _mm512_add_epi32(acc[2], acc[3]));
    const __m512i n = _mm512_loadu_si512(norms + b * ByteDescriptorScan::kBlock);
    _mm512_storeu_si512(scores + (b - first) * ByteDescriptorScan::kBlock,
                        _mm512_sub_epi32(_mm512_sub_epi32(n, _mm512_add_epi32(dot, dot)), shift));
  }
}

// The k least of `num_blocks` blocks of scores (padding lanes are above any
// real score), ascending by (score, position): k passes of a vector minimum,
// each taking the first lane holding it.
HYBRIDMAP_AVX512_VNNI void LeastOfBlocksAvx512(int32_t* scores, int64_t num_blocks, int k,
                                               int32_t* positions, int32_t* least) {
  const __m512i kMax = _mm512_set1_epi32(std::numeric_limits<int32_t>::max());
  if (num_blocks == 1) {  // the common case: kept in a register
    __m512i v = _mm512_loadu_si512(scores);
    for (int t = 0; t < k; ++t) {
      const int32_t m = _mm512_reduce_min_epi32(v);
      const int lane = __builtin_ctz(_mm512_cmpeq_epi32_mask(v, _mm512_set1_epi32(m)));
      positions[t] = lane;
      least[t] = m;
      v = _mm512_mask_mov_epi32(v, static_cast<__mmask16>(1u << lane), kMax);
    }
    return;
  }
  for (int t = 0; t < k; ++t) {
    __m512i v = kMax;
    for (int64_t b = 0; b < num_blocks; ++b)
      v = _mm512_min_epi32(v, _mm512_loadu_si512(scores + b * ByteDescriptorScan::kBlock));
    const int32_t m = _mm512_reduce_min_epi32(v);
    const __m512i target = _mm512_set1_epi32(m);
    for (int64_t b = 0; b < num_blocks; ++b) {
      const __mmask16 hit = _mm512_cmpeq_epi32_mask(
          _mm512_loadu_si512(scores + b * ByteDescriptorScan::kBlock), target);
      if (hit != 0) {
        const int64_t position = b * ByteDescriptorScan::kBlock + __builtin_ctz(hit);
        positions[t] = static_cast<int32_t>(position);
        least[t] = m;
        scores[position] = std::numeric_limits<int32_t>::max();
        break;
      }
    }
  }
}

// The two least scores of one padded row and the lowest index of the least:
// per lane, then across lanes.
HYBRIDMAP_AVX512_VNNI void TopTwoAvx512(const int32_t* scores, int64_t num_blocks, int32_t* best,
                                        int32_t* s1, int32_t* s2) {
  const __m512i kMax = _mm512_set1_epi32(std::numeric_limits<int32_t>::max());
  __m512i m1 = kMax, m2 = kMax, i1 = _mm512_setzero_si512();
  __m512i index = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i step = _mm512_set1_epi32(ByteDescriptorScan::kBlock);
  for (int64_t b = 0; b < num_blocks; ++b) {
    const __m512i s = _mm512_loadu_si512(scores + b * ByteDescriptorScan::kBlock);
    const __mmask16 less = _mm512_cmplt_epi32_mask(s, m1);  // strict: earlier index kept
    m2 = _mm512_min_epi32(m2, _mm512_max_epi32(m1, s));
    m1 = _mm512_min_epi32(m1, s);
    i1 = _mm512_mask_mov_epi32(i1, less, index);
    index = _mm512_add_epi32(index, step);
  }
  const int32_t least = _mm512_reduce_min_epi32(m1);
  const __mmask16 at_least = _mm512_cmpeq_epi32_mask(m1, _mm512_set1_epi32(least));
  const int32_t b1 = _mm512_reduce_min_epi32(_mm512_mask_mov_epi32(kMax, at_least, i1));
  // The lane holding the winner contributes its second least, every other
  // lane its least.
  const __mmask16 winner = at_least & _mm512_cmpeq_epi32_mask(i1, _mm512_set1_epi32(b1));
  const int32_t second = std::min(_mm512_reduce_min_epi32(m2),
                                  _mm512_reduce_min_epi32(_mm512_mask_mov_epi32(m1, winner, kMax)));
  *best = b1;
  *s1 = least;
  *s2 = second;
}

#pragma GCC diagnostic pop
#endif  // HYBRIDMAP_X86_KERNELS

ScoreKernel ResolveKernel(ScoreKernel kernel) {
  if (kernel != ScoreKernel::kAuto) return kernel;
  if (ScoreKernelSupported(ScoreKernel::kAvx512Vnni)) return ScoreKernel::kAvx512Vnni;
  if (ScoreKernelSupported(ScoreKernel::kAvx2)) return ScoreKernel::kAvx2;
  return ScoreKernel::kPortable;
}

}  // namespace

ByteDescriptorScan::ByteDescriptorScan(const DescriptorMatrix& points, ScoreKernel kernel)
    : ByteDescriptorScan(points, std::vector<int64_t>{0, points.rows()}, kernel) {}

ByteDescriptorScan::ByteDescriptorScan(const DescriptorMatrix& points,
                                       const std::vector<int64_t>& group_offsets,
                                       ScoreKernel kernel)
    : num_points_(points.rows()), kernel_(ResolveKernel(kernel)), group_offsets_(group_offsets) {
  if (!ScoreKernelSupported(kernel_))
    throw std::invalid_argument("ByteDescriptorScan: this CPU does not support the " +
                                ScoreKernelName(kernel_) + " kernel");
  const int64_t n = num_points_;
  if (group_offsets_.size() < 2 || group_offsets_.front() != 0 || group_offsets_.back() != n ||
      !std::is_sorted(group_offsets_.begin(), group_offsets_.end()))
    throw std::invalid_argument(
        "ByteDescriptorScan: group offsets must ascend from 0 to the number of points (" +
        std::to_string(n) + ")");
  rows_.assign(points.data(), points.data() + n * kDescriptorDim);
  row_norms_.assign(n, 0);
  if (kernel_ != ScoreKernel::kAvx512Vnni && n > 0)
    int16_ = std::make_unique<QuantizedWords>(points.cast<float>(), kernel_);
  group_first_block_.assign(1, 0);
  for (size_t g = 0; g + 1 < group_offsets_.size(); ++g) {
    const int64_t count = group_offsets_[g + 1] - group_offsets_[g];
    const int64_t blocks = (count + kBlock - 1) / kBlock;
    group_first_block_.push_back(group_first_block_.back() + blocks);
    max_padded_group_ = std::max(max_padded_group_, blocks * kBlock);
  }
  const int64_t num_blocks = group_first_block_.back();
  blocks_.assign(num_blocks * kBlock * kDescriptorDim, 0);
  norms_.assign(num_blocks * kBlock, kPaddingNorm);
  for (size_t g = 0; g + 1 < group_offsets_.size(); ++g) {
    for (int64_t p = group_offsets_[g]; p < group_offsets_[g + 1]; ++p) {
      const int64_t slot = group_first_block_[g] * kBlock + (p - group_offsets_[g]);
      int32_t norm2 = 0;
      for (int k = 0; k < kDescriptorDim; ++k) {
        const int32_t v = points(p, k);
        norm2 += v * v;
        const int64_t b = slot / kBlock, lane = slot % kBlock, quad = k / 4;
        blocks_[((b * kQuads + quad) * kBlock + lane) * 4 + k % 4] = static_cast<int8_t>(v - 128);
      }
      row_norms_[p] = norm2;
      norms_[slot] = norm2;
    }
  }
}

void ByteDescriptorScan::Query::Set(const uint8_t* descriptor) {
  x = descriptor;
  l1 = 0;
  for (int k = 0; k < kDescriptorDim; ++k) l1 += descriptor[k];
}

void ByteDescriptorScan::ScoreGroup(const Query& query, int64_t group, int32_t* scores) const {
#if HYBRIDMAP_X86_KERNELS
  if (kernel_ == ScoreKernel::kAvx512Vnni) {
    return ScoreGroupAvx512(blocks_.data(), norms_.data(), group_first_block_[group],
                            group_first_block_[group + 1], query.x, query.l1, scores);
  }
#endif
  const int64_t begin = group_offsets_[group], end = group_offsets_[group + 1];
  for (int64_t p = begin; p < end; ++p) {
    const uint8_t* r = rows_.data() + p * kDescriptorDim;
    int32_t dot = 0;
    for (int k = 0; k < kDescriptorDim; ++k)
      dot += static_cast<int32_t>(query.x[k]) * static_cast<int32_t>(r[k]);
    scores[p - begin] = row_norms_[p] - 2 * dot;
  }
}

void ByteDescriptorScan::LeastInGroup(const Query& query, int64_t group, int k, int32_t* positions,
                                      int32_t* least, int32_t* scores) const {
  const int64_t count = group_size(group);
  if (k < 0 || k > count)
    throw std::invalid_argument("ByteDescriptorScan::LeastInGroup: k must be in [0, " +
                                std::to_string(count) + "], got " + std::to_string(k));
  ScoreGroup(query, group, scores);
#if HYBRIDMAP_X86_KERNELS
  if (kernel_ == ScoreKernel::kAvx512Vnni) {
    return LeastOfBlocksAvx512(scores, group_first_block_[group + 1] - group_first_block_[group], k,
                               positions, least);
  }
#endif
  // Stable insertion of the k least.
  int num = 0;
  for (int64_t i = 0; i < count; ++i) {
    const int32_t score = scores[i];
    if (num == k && (k == 0 || score >= least[k - 1])) continue;
    int pos = num < k ? num++ : k - 1;
    while (pos > 0 && least[pos - 1] > score) {
      least[pos] = least[pos - 1];
      positions[pos] = positions[pos - 1];
      --pos;
    }
    least[pos] = score;
    positions[pos] = static_cast<int32_t>(i);
  }
}

void ByteDescriptorScan::NearestTwo(const uint8_t* const* descriptors, int count, int32_t* best,
                                    int64_t* d1, int64_t* d2, std::vector<int32_t>* scores) const {
  if (count < 0 || count > kGroup)
    throw std::invalid_argument("ByteDescriptorScan::NearestTwo: count must be in [0, " +
                                std::to_string(kGroup) + "], got " + std::to_string(count));
  for (int i = 0; i < count; ++i) {
    best[i] = -1;
    d1[i] = d2[i] = kNone;
  }
  if (num_groups() != 1)
    throw std::logic_error("ByteDescriptorScan::NearestTwo: needs a single group, got " +
                           std::to_string(num_groups()));
  if (num_points_ == 0 || count == 0) return;
#if HYBRIDMAP_X86_KERNELS
  if (kernel_ == ScoreKernel::kAvx512Vnni) {
    const int64_t padded = static_cast<int64_t>(norms_.size()), num_blocks = padded / kBlock;
    scores->resize(static_cast<size_t>(kGroup * padded));
    // One pass over the blocks for all `count` queries (VPS's ratio-test
    // cells often hold fewer than kGroup of a chunk's features).
    using ScoreFn =
        void (*)(const int8_t*, const int32_t*, int64_t, const uint8_t* const*, int32_t*, int64_t);
    static constexpr ScoreFn kScore[kGroup] = {
        &ScoreBlocksAvx512<1>, &ScoreBlocksAvx512<2>, &ScoreBlocksAvx512<3>, &ScoreBlocksAvx512<4>,
        &ScoreBlocksAvx512<5>, &ScoreBlocksAvx512<6>, &ScoreBlocksAvx512<7>, &ScoreBlocksAvx512<8>};
    kScore[count - 1](blocks_.data(), norms_.data(), num_blocks, descriptors, scores->data(),
                      padded);
    for (int i = 0; i < count; ++i) {
      // Scores are distances less |x|^2 - 256 |x|_1 (see the header).
      // int32 sums in separate loops vectorize (|x|^2 <= 128 * 255^2 < 2^23).
      int32_t norm2 = 0, l1 = 0;
      for (int k = 0; k < kDescriptorDim; ++k)
        norm2 += static_cast<int32_t>(descriptors[i][k]) * descriptors[i][k];
      for (int k = 0; k < kDescriptorDim; ++k) l1 += descriptors[i][k];
      int32_t b = -1, s1 = 0, s2 = 0;
      TopTwoAvx512(scores->data() + i * padded, num_blocks, &b, &s1, &s2);
      best[i] = b;
      d1[i] = static_cast<int64_t>(s1) + norm2 - 256 * l1;
      if (num_points_ >= 2) d2[i] = static_cast<int64_t>(s2) + norm2 - 256 * l1;
    }
    return;
  }
#endif
  // Other kernels: QuantizedWords' int16 scores (exact for uint8 points:
  // |x - p|^2 = s / 64 + |x|^2) and a scalar pass for the least two, ties to
  // the lower index; faster there than the portable byte loop (13K queries x
  // 147 points, AVX2: 8.1 against 10.7 ms).
  ScoreQuery queries[kGroup];
  int32_t least[kGroup];
  for (int i = 0; i < count; ++i) queries[i].Set(descriptors[i]);
  const int64_t padded = int16_->padded_size();
  scores->resize(static_cast<size_t>(kGroup * padded));
  int16_->ScoreAll(queries, count, scores->data(), least);
  for (int i = 0; i < count; ++i) {
    TopTwo top;
    const int32_t* s = scores->data() + i * padded;
    for (int64_t p = 0; p < num_points_; ++p) top.Offer(s[p], static_cast<int32_t>(p));
    best[i] = top.best;
    d1[i] = top.d1 / QuantizedWords::kScale + queries[i].norm2;
    if (num_points_ >= 2) d2[i] = top.d2 / QuantizedWords::kScale + queries[i].norm2;
  }
}

}  // namespace hybridmap
