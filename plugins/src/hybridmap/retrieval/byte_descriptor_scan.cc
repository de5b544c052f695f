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
constexpr int kPairs = kDescriptorDim / 2;
// Points per block of the AVX-512 VNNI kernel (one 512-bit vector of int32)
// and of the others (one 256-bit vector).
constexpr int kVnniLanes = 16;
constexpr int kLanes = 8;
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
#if !defined(__clang__)  // GCC only: clang has no -Wmaybe-uninitialized
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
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
  constexpr int64_t kBlockBytes = kQuads * kVnniLanes * 4;
  for (int64_t b = 0; b < num_blocks; ++b) {
    __m512i acc[Q];
    for (int q = 0; q < Q; ++q) acc[q] = _mm512_setzero_si512();
    const int8_t* block = blocks + b * kBlockBytes;
    for (int k = 0; k < kQuads; ++k) {
      const __m512i p = _mm512_loadu_si512(block + k * 64);
      for (int q = 0; q < Q; ++q)
        acc[q] = _mm512_dpbusd_epi32(acc[q], _mm512_set1_epi32(QuadAt(queries[q], k)), p);
    }
    const __m512i n = _mm512_loadu_si512(norms + b * kVnniLanes);
    for (int q = 0; q < Q; ++q) {
      _mm512_storeu_si512(scores + q * padded + b * kVnniLanes,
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
  constexpr int64_t kBlockBytes = kQuads * kVnniLanes * 4;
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
    const __m512i n = _mm512_loadu_si512(norms + b * kVnniLanes);
    _mm512_storeu_si512(scores + (b - first) * kVnniLanes,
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
      v = _mm512_min_epi32(v, _mm512_loadu_si512(scores + b * kVnniLanes));
    const int32_t m = _mm512_reduce_min_epi32(v);
    const __m512i target = _mm512_set1_epi32(m);
    for (int64_t b = 0; b < num_blocks; ++b) {
      const __mmask16 hit =
          _mm512_cmpeq_epi32_mask(_mm512_loadu_si512(scores + b * kVnniLanes), target);
      if (hit != 0) {
        const int64_t position = b * kVnniLanes + __builtin_ctz(hit);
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
  const __m512i step = _mm512_set1_epi32(kVnniLanes);
  for (int64_t b = 0; b < num_blocks; ++b) {
    const __m512i s = _mm512_loadu_si512(scores + b * kVnniLanes);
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

// ---------------------------------------------------------------- AVX2

#define HYBRIDMAP_AVX2 __attribute__((target("avx2")))

constexpr int64_t kPairBlockInt16 = kPairs * kLanes * 2;

int32_t PairAt(const int16_t* x, int pair) {
  int32_t packed;
  std::memcpy(&packed, x + 2 * pair, sizeof(packed));
  return packed;
}

// |p|^2 - 2 x . p of the V blocks from `block` on for G descriptors: G x V
// accumulators; each loaded block vector serves G descriptors and each
// broadcast dimension pair V blocks. rows[g] + offset receives the V x 8
// scores of descriptor g.
template <int G, int V>
HYBRIDMAP_AVX2 void ScoreTileAvx2(const int16_t* blocks, const int32_t* norms, int64_t block,
                                  int64_t offset, const int16_t* const* x, int32_t* const* rows) {
  const int16_t* tile = blocks + block * kPairBlockInt16;
  __m256i acc[G][V];
  for (int g = 0; g < G; ++g)
    for (int v = 0; v < V; ++v) acc[g][v] = _mm256_setzero_si256();
  for (int p = 0; p < kPairs; ++p) {
    __m256i w[V];
    for (int v = 0; v < V; ++v)
      w[v] = _mm256_loadu_si256(
          reinterpret_cast<const __m256i*>(tile + v * kPairBlockInt16 + p * 2 * kLanes));
    for (int g = 0; g < G; ++g) {
      const __m256i pair = _mm256_set1_epi32(PairAt(x[g], p));
      for (int v = 0; v < V; ++v)
        acc[g][v] = _mm256_add_epi32(acc[g][v], _mm256_madd_epi16(w[v], pair));
    }
  }
  for (int v = 0; v < V; ++v) {
    const __m256i n =
        _mm256_loadu_si256(reinterpret_cast<const __m256i*>(norms + (block + v) * kLanes));
    for (int g = 0; g < G; ++g)
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(rows[g] + offset + v * kLanes),
                          _mm256_sub_epi32(n, _mm256_slli_epi32(acc[g][v], 1)));
  }
}

// Blocks [first, first + num) for G <= 4 descriptors: two blocks per tile,
// and an odd count's last three blocks in tiles of 2 descriptors x 3 blocks.
// Tiles of fewer than 8 accumulators wait on vpmaddwd's latency: measured on
// a Zen 2 EPYC, 4 x 2 and 2 x 3 run at 47-48 G products/s (the instruction's
// peak), 4 x 1 at 20, 8 x 1 at 30 and 4 x 3 at 40.
template <int G>
HYBRIDMAP_AVX2 void ScoreBlocksAvx2(const int16_t* blocks, const int32_t* norms, int64_t first,
                                    int64_t num, const int16_t* const* x, int32_t* const* rows) {
  if (num == 1) return ScoreTileAvx2<G, 1>(blocks, norms, first, 0, x, rows);
  const int64_t pairs_end = num % 2 == 0 ? num : num - 3;
  for (int64_t b = 0; b < pairs_end; b += 2)
    ScoreTileAvx2<G, 2>(blocks, norms, first + b, b * kLanes, x, rows);
  if (pairs_end == num) return;
  const int64_t tail = first + pairs_end, offset = pairs_end * kLanes;
  if constexpr (G == 4) {
    ScoreTileAvx2<2, 3>(blocks, norms, tail, offset, x, rows);
    ScoreTileAvx2<2, 3>(blocks, norms, tail, offset, x + 2, rows + 2);
  } else {
    ScoreTileAvx2<G, 3>(blocks, norms, tail, offset, x, rows);
  }
}

// `count` descriptors, four per pass over the blocks (eight per tile when
// the group is one block).
void ScoreBlocksAvx2(const int16_t* blocks, const int32_t* norms, int64_t first, int64_t num,
                     const int16_t* const* x, int count, int32_t* const* rows) {
  int i = 0;
  if (num == 1) {
    for (; i + 8 <= count; i += 8) ScoreTileAvx2<8, 1>(blocks, norms, first, 0, x + i, rows + i);
  }
  for (; i + 4 <= count; i += 4) ScoreBlocksAvx2<4>(blocks, norms, first, num, x + i, rows + i);
  if (count - i >= 2) {
    ScoreBlocksAvx2<2>(blocks, norms, first, num, x + i, rows + i);
    i += 2;
  }
  if (count - i == 1) ScoreBlocksAvx2<1>(blocks, norms, first, num, x + i, rows + i);
}

HYBRIDMAP_AVX2 int32_t MinLane256(__m256i v) {
  __m128i m = _mm_min_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
  m = _mm_min_epi32(m, _mm_shuffle_epi32(m, _MM_SHUFFLE(1, 0, 3, 2)));
  m = _mm_min_epi32(m, _mm_shuffle_epi32(m, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_cvtsi128_si32(m);
}

// LeastOfBlocksAvx512's selection on rows of 8-lane blocks, for the two
// cases of the descent: the least of a leaf (k = 1, any number of blocks) and
// the k least of a node's children (at most 2 blocks); SelectLeast's stable
// insertion serves the others (branching above 16).
HYBRIDMAP_AVX2 void LeastOfBlocksAvx2(int32_t* scores, int64_t num_blocks, int k,
                                      int32_t* positions, int32_t* least) {
  const __m256i kMax = _mm256_set1_epi32(std::numeric_limits<int32_t>::max());
  if (k == 1) {  // the leaves' case: one pass keeping each lane's first least
    __m256i m = kMax, at = _mm256_setzero_si256();
    __m256i index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i step = _mm256_set1_epi32(kLanes);
    for (int64_t b = 0; b < num_blocks; ++b) {
      const __m256i s = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(scores + b * kLanes));
      at = _mm256_blendv_epi8(at, index, _mm256_cmpgt_epi32(m, s));
      m = _mm256_min_epi32(m, s);
      index = _mm256_add_epi32(index, step);
    }
    least[0] = MinLane256(m);
    positions[0] = MinLane256(
        _mm256_blendv_epi8(kMax, at, _mm256_cmpeq_epi32(m, _mm256_set1_epi32(least[0]))));
    return;
  }
  // A node's children (branching <= 16), in registers: each score packed
  // with its position, (score << 4) + position (real scores lie in
  // (-2^25, 2^25), |2 x . p| <= 2 * 128 * 255^2; the padding's 2^30 is
  // clamped to 2^25 - 1, above them), so that one minimum gives both and
  // ties go to the lower position; the minimum found is taken out by
  // equality (keys are distinct).
  const __m256i clamp = _mm256_set1_epi32((1 << 25) - 1);
  const auto keys = [&](int64_t b, __m256i index) HYBRIDMAP_AVX2 {
    if (b >= num_blocks) return kMax;
    const __m256i s = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(scores + b * kLanes));
    return _mm256_add_epi32(_mm256_slli_epi32(_mm256_min_epi32(s, clamp), 4), index);
  };
  __m256i k0 = keys(0, _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  __m256i k1 = keys(1, _mm256_setr_epi32(8, 9, 10, 11, 12, 13, 14, 15));
  for (int t = 0; t < k; ++t) {
    const int32_t m = MinLane256(_mm256_min_epi32(k0, k1));
    positions[t] = m & 15;
    least[t] = m >> 4;  // arithmetic shift: the score's sign kept
    const __m256i taken = _mm256_set1_epi32(m);
    k0 = _mm256_blendv_epi8(k0, kMax, _mm256_cmpeq_epi32(k0, taken));
    k1 = _mm256_blendv_epi8(k1, kMax, _mm256_cmpeq_epi32(k1, taken));
  }
}

// As TopTwoAvx512 on rows of 8-lane blocks.
HYBRIDMAP_AVX2 void TopTwoAvx2(const int32_t* scores, int64_t num_blocks, int32_t* best,
                               int32_t* s1, int32_t* s2) {
  const __m256i kMax = _mm256_set1_epi32(std::numeric_limits<int32_t>::max());
  __m256i m1 = kMax, m2 = kMax, i1 = _mm256_setzero_si256();
  __m256i index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i step = _mm256_set1_epi32(kLanes);
  for (int64_t b = 0; b < num_blocks; ++b) {
    const __m256i s = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(scores + b * kLanes));
    const __m256i less = _mm256_cmpgt_epi32(m1, s);  // strict: earlier index kept
    m2 = _mm256_min_epi32(m2, _mm256_max_epi32(m1, s));
    m1 = _mm256_min_epi32(m1, s);
    i1 = _mm256_blendv_epi8(i1, index, less);
    index = _mm256_add_epi32(index, step);
  }
  const int32_t least = MinLane256(m1);
  const __m256i at_least = _mm256_cmpeq_epi32(m1, _mm256_set1_epi32(least));
  const int32_t b1 = MinLane256(_mm256_blendv_epi8(kMax, i1, at_least));
  // The lane holding the winner contributes its second least, every other
  // lane its least.
  const __m256i winner = _mm256_and_si256(at_least, _mm256_cmpeq_epi32(i1, _mm256_set1_epi32(b1)));
  *best = b1;
  *s1 = least;
  *s2 = std::min(MinLane256(m2), MinLane256(_mm256_blendv_epi8(m1, kMax, winner)));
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
  lanes_ = kernel_ == ScoreKernel::kAvx512Vnni ? kVnniLanes : kLanes;
  if (kernel_ == ScoreKernel::kPortable)
    rows_.assign(points.data(), points.data() + n * kDescriptorDim);
  group_first_block_.assign(1, 0);
  for (size_t g = 0; g + 1 < group_offsets_.size(); ++g) {
    const int64_t count = group_offsets_[g + 1] - group_offsets_[g];
    const int64_t blocks = (count + lanes_ - 1) / lanes_;
    group_first_block_.push_back(group_first_block_.back() + blocks);
    max_padded_group_ = std::max(max_padded_group_, blocks * lanes_);
  }
  const int64_t num_blocks = group_first_block_.back();
  if (kernel_ == ScoreKernel::kAvx512Vnni)
    byte_blocks_.assign(num_blocks * lanes_ * kDescriptorDim, 0);
  if (kernel_ == ScoreKernel::kAvx2) pair_blocks_.assign(num_blocks * lanes_ * kDescriptorDim, 0);
  norms_.assign(num_blocks * lanes_, kPaddingNorm);
  for (size_t g = 0; g + 1 < group_offsets_.size(); ++g) {
    for (int64_t p = group_offsets_[g]; p < group_offsets_[g + 1]; ++p) {
      const int64_t slot = group_first_block_[g] * lanes_ + (p - group_offsets_[g]);
      const int64_t b = slot / lanes_, lane = slot % lanes_;
      int32_t norm2 = 0;
      for (int k = 0; k < kDescriptorDim; ++k) {
        const int32_t v = points(p, k);
        norm2 += v * v;
        if (!byte_blocks_.empty())
          byte_blocks_[((b * kQuads + k / 4) * lanes_ + lane) * 4 + k % 4] =
              static_cast<int8_t>(v - 128);
        if (!pair_blocks_.empty())
          pair_blocks_[((b * kPairs + k / 2) * lanes_ + lane) * 2 + k % 2] =
              static_cast<int16_t>(v);
      }
      norms_[slot] = norm2;
    }
  }
}

#if HYBRIDMAP_X86_KERNELS
// Query::Set with AVX2: widening, |x|_1 by vpsadbw and |x|^2 by vpmaddwd.
HYBRIDMAP_AVX2 void SetQueryAvx2(const uint8_t* descriptor, int16_t* x16, int32_t* l1,
                                 int32_t* norm2) {
  __m256i sad = _mm256_setzero_si256(), squares = _mm256_setzero_si256();
  for (int k = 0; k < kDescriptorDim; k += 32) {
    const __m256i bytes = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(descriptor + k));
    sad = _mm256_add_epi64(sad, _mm256_sad_epu8(bytes, _mm256_setzero_si256()));
    const __m256i lo = _mm256_cvtepu8_epi16(_mm256_castsi256_si128(bytes));
    const __m256i hi = _mm256_cvtepu8_epi16(_mm256_extracti128_si256(bytes, 1));
    _mm256_store_si256(reinterpret_cast<__m256i*>(x16 + k), lo);
    _mm256_store_si256(reinterpret_cast<__m256i*>(x16 + k + 16), hi);
    squares = _mm256_add_epi32(
        squares, _mm256_add_epi32(_mm256_madd_epi16(lo, lo), _mm256_madd_epi16(hi, hi)));
  }
  __m128i s = _mm_add_epi64(_mm256_castsi256_si128(sad), _mm256_extracti128_si256(sad, 1));
  *l1 = static_cast<int32_t>(_mm_cvtsi128_si64(s) + _mm_extract_epi64(s, 1));
  __m128i q = _mm_add_epi32(_mm256_castsi256_si128(squares), _mm256_extracti128_si256(squares, 1));
  q = _mm_add_epi32(q, _mm_shuffle_epi32(q, _MM_SHUFFLE(1, 0, 3, 2)));
  q = _mm_add_epi32(q, _mm_shuffle_epi32(q, _MM_SHUFFLE(2, 3, 0, 1)));
  *norm2 = _mm_cvtsi128_si32(q);
}
#endif

void ByteDescriptorScan::Query::Set(const uint8_t* descriptor) {
  x = descriptor;
#if HYBRIDMAP_X86_KERNELS
  static const bool avx2 = ScoreKernelSupported(ScoreKernel::kAvx2);
  if (avx2) return SetQueryAvx2(descriptor, x16, &l1, &norm2);
#endif
  // Separate simple loops: each vectorizes with the baseline instruction set.
  for (int k = 0; k < kDescriptorDim; ++k) x16[k] = descriptor[k];
  l1 = 0;
  for (int k = 0; k < kDescriptorDim; ++k) l1 += x16[k];
  norm2 = 0;
  for (int k = 0; k < kDescriptorDim; ++k) norm2 += static_cast<int32_t>(x16[k]) * x16[k];
}

void ByteDescriptorScan::ScoreGroup(const Query& query, int64_t group, int32_t* scores) const {
  const Query* queries[1] = {&query};
  ScoreGroupBatch(queries, 1, group, &scores);
}

void ByteDescriptorScan::ScoreGroupBatch(const Query* const* queries, int count, int64_t group,
                                         int32_t* const* rows) const {
  const int64_t first = group_first_block_[group], last = group_first_block_[group + 1];
#if HYBRIDMAP_X86_KERNELS
  if (kernel_ == ScoreKernel::kAvx512Vnni) {
    for (int i = 0; i < count; ++i)
      ScoreGroupAvx512(byte_blocks_.data(), norms_.data(), first, last, queries[i]->x,
                       queries[i]->l1, rows[i]);
    return;
  }
  if (kernel_ == ScoreKernel::kAvx2) {
    constexpr int kBatch = 64;  // descriptors per call (pointer arrays on the stack)
    const int16_t* x[kBatch];
    for (int begin = 0; begin < count; begin += kBatch) {
      const int n = std::min(kBatch, count - begin);
      for (int i = 0; i < n; ++i) x[i] = queries[begin + i]->x16;
      ScoreBlocksAvx2(pair_blocks_.data(), norms_.data(), first, last - first, x, n, rows + begin);
    }
    return;
  }
#endif
  const int64_t begin = group_offsets_[group], end = group_offsets_[group + 1];
  for (int i = 0; i < count; ++i) {
    const uint8_t* x = queries[i]->x;
    for (int64_t p = begin; p < end; ++p) {
      const uint8_t* r = rows_.data() + p * kDescriptorDim;
      int32_t dot = 0;
      for (int k = 0; k < kDescriptorDim; ++k)
        dot += static_cast<int32_t>(x[k]) * static_cast<int32_t>(r[k]);
      rows[i][p - begin] = norms_[first * lanes_ + (p - begin)] - 2 * dot;
    }
    for (int64_t p = end - begin; p < (last - first) * lanes_; ++p) rows[i][p] = kPaddingNorm;
  }
}

void ByteDescriptorScan::SelectLeast(int64_t group, int k, int32_t* scores, int32_t* positions,
                                     int32_t* least) const {
  const int64_t count = group_size(group);
  if (k < 0 || k > count)
    throw std::invalid_argument("ByteDescriptorScan::SelectLeast: k must be in [0, " +
                                std::to_string(count) + "], got " + std::to_string(k));
#if HYBRIDMAP_X86_KERNELS
  if (kernel_ == ScoreKernel::kAvx512Vnni) {
    return LeastOfBlocksAvx512(scores, group_first_block_[group + 1] - group_first_block_[group], k,
                               positions, least);
  }
  const int64_t num_blocks = group_first_block_[group + 1] - group_first_block_[group];
  if (kernel_ == ScoreKernel::kAvx2 && (k == 1 || num_blocks <= 2))
    return LeastOfBlocksAvx2(scores, num_blocks, k, positions, least);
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
  const int64_t padded = static_cast<int64_t>(norms_.size()), num_blocks = padded / lanes_;
  scores->resize(static_cast<size_t>(kGroup * padded));
#if HYBRIDMAP_X86_KERNELS
  if (kernel_ == ScoreKernel::kAvx512Vnni) {
    // One pass over the blocks for all `count` queries (VPS's ratio-test
    // cells often hold fewer than kGroup of a chunk's features).
    using ScoreFn =
        void (*)(const int8_t*, const int32_t*, int64_t, const uint8_t* const*, int32_t*, int64_t);
    static constexpr ScoreFn kScore[kGroup] = {
        &ScoreBlocksAvx512<1>, &ScoreBlocksAvx512<2>, &ScoreBlocksAvx512<3>, &ScoreBlocksAvx512<4>,
        &ScoreBlocksAvx512<5>, &ScoreBlocksAvx512<6>, &ScoreBlocksAvx512<7>, &ScoreBlocksAvx512<8>};
    kScore[count - 1](byte_blocks_.data(), norms_.data(), num_blocks, descriptors, scores->data(),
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
  Query queries[kGroup];
  const Query* batch[kGroup];
  int32_t* rows[kGroup];
  for (int i = 0; i < count; ++i) {
    queries[i].Set(descriptors[i]);
    batch[i] = &queries[i];
    rows[i] = scores->data() + i * padded;
  }
  ScoreGroupBatch(batch, count, 0, rows);
  for (int i = 0; i < count; ++i) {
#if HYBRIDMAP_X86_KERNELS
    if (kernel_ == ScoreKernel::kAvx2) {
      int32_t s1 = 0, s2 = 0;
      TopTwoAvx2(rows[i], num_blocks, &best[i], &s1, &s2);
      d1[i] = static_cast<int64_t>(s1) + queries[i].norm2;
      if (num_points_ >= 2) d2[i] = static_cast<int64_t>(s2) + queries[i].norm2;
      continue;
    }
#endif
    TopTwo top;
    for (int64_t p = 0; p < num_points_; ++p) top.Offer(rows[i][p], static_cast<int32_t>(p));
    best[i] = top.best;
    d1[i] = top.d1 + queries[i].norm2;
    if (num_points_ >= 2) d2[i] = top.d2 + queries[i].norm2;
  }
}

}  // namespace hybridmap
