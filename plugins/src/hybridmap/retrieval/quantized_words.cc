#include "hybridmap/retrieval/quantized_words.h"

// The AVX2 / AVX-512 kernels exist on x86 only; elsewhere every kernel
// request but kPortable is unsupported.
#if defined(__x86_64__) || defined(__i386__)
#define HYBRIDMAP_X86_KERNELS 1
#include <immintrin.h>
#else
#define HYBRIDMAP_X86_KERNELS 0
#endif

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "hybridmap/retrieval/kd_forest.h"

namespace hybridmap {
namespace {

constexpr int kPairs = kDescriptorDim / 2;
// Score of the padding words of the last block: above any real score
// (|s| <= 2 * 128 * 255 * 16320 < 1.1e9).
constexpr int32_t kPaddingNorm = std::numeric_limits<int32_t>::max() / 2 + 1;

int32_t PairAt(const int16_t* x, int pair) {
  int32_t packed;
  std::memcpy(&packed, x + 2 * pair, sizeof(packed));
  return packed;
}

// ---------------------------------------------------------------- portable

int32_t DotPortable(const int16_t* x, const int16_t* c) {
  int32_t sum = 0;
  for (int k = 0; k < kDescriptorDim; ++k) sum += static_cast<int32_t>(x[k]) * c[k];
  return sum;
}

void ScoreWordsPortable(const int16_t* rows, const int32_t* norms, const ScoreQuery& query,
                        const int32_t* words, int count, int32_t* scores) {
  for (int i = 0; i < count; ++i) {
    const int32_t w = words[i];
    scores[i] =
        norms[w] - 2 * DotPortable(query.x, rows + static_cast<int64_t>(w) * kDescriptorDim);
  }
}

// Row by row: the dot product loop vectorizes with the baseline instruction
// set (SSE2 pmaddwd on x86-64).
void ScoreAllPortable(const int16_t* rows, const int32_t* norms, int64_t num_words, int64_t padded,
                      const ScoreQuery* queries, int num_queries, int32_t* scores) {
  for (int q = 0; q < num_queries; ++q) {
    int32_t* out = scores + q * padded;
    for (int64_t w = 0; w < num_words; ++w) {
      out[w] = norms[w] - 2 * DotPortable(queries[q].x, rows + w * kDescriptorDim);
    }
    for (int64_t w = num_words; w < padded; ++w) out[w] = norms[w];
  }
}

// Appends the indices i in [begin, n) with scores[i] <= threshold.
void AppendAtMost(const int32_t* scores, int64_t begin, int64_t n, int32_t threshold,
                  std::vector<int32_t>* out) {
  for (int64_t i = begin; i < n; ++i) {
    if (scores[i] <= threshold) out->push_back(static_cast<int32_t>(i));
  }
}

#if HYBRIDMAP_X86_KERNELS
// ---------------------------------------------------------------- AVX2

__attribute__((target("avx2"))) int32_t HorizontalSum256(__m256i v) {
  __m128i s = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
  s = _mm_add_epi32(s, _mm_shuffle_epi32(s, _MM_SHUFFLE(1, 0, 3, 2)));
  s = _mm_add_epi32(s, _mm_shuffle_epi32(s, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_cvtsi128_si32(s);
}

__attribute__((target("avx2"))) void ScoreWordsAvx2(const int16_t* rows, const int32_t* norms,
                                                    const ScoreQuery& query, const int32_t* words,
                                                    int count, int32_t* scores) {
  __m256i x[8];
  for (int k = 0; k < 8; ++k) {
    x[k] = _mm256_load_si256(reinterpret_cast<const __m256i*>(query.x + 16 * k));
  }
  for (int i = 0; i < count; ++i) {
    const int32_t w = words[i];
    const int16_t* c = rows + static_cast<int64_t>(w) * kDescriptorDim;
    __m256i acc0 = _mm256_setzero_si256(), acc1 = _mm256_setzero_si256();
    for (int k = 0; k < 8; k += 2) {
      acc0 = _mm256_add_epi32(
          acc0, _mm256_madd_epi16(
                    x[k], _mm256_loadu_si256(reinterpret_cast<const __m256i*>(c + 16 * k))));
      acc1 = _mm256_add_epi32(
          acc1,
          _mm256_madd_epi16(x[k + 1],
                            _mm256_loadu_si256(reinterpret_cast<const __m256i*>(c + 16 * k + 16))));
    }
    scores[i] = norms[w] - 2 * HorizontalSum256(_mm256_add_epi32(acc0, acc1));
  }
}

// G queries against every block: 2 accumulators (the two 8-word halves of a
// block) per query.
template <int G>
__attribute__((target("avx2"))) void ScoreAllAvx2Group(const int16_t* blocks, const int32_t* norms,
                                                       int64_t num_blocks,
                                                       const ScoreQuery* queries, int32_t* scores,
                                                       int64_t padded) {
  for (int64_t b = 0; b < num_blocks; ++b) {
    __m256i lo[G], hi[G];
    for (int g = 0; g < G; ++g) lo[g] = hi[g] = _mm256_setzero_si256();
    const int16_t* block = blocks + b * kPairs * QuantizedWords::kBlock * 2;
    for (int p = 0; p < kPairs; ++p) {
      const __m256i w_lo = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(block + p * 32));
      const __m256i w_hi =
          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(block + p * 32 + 16));
      for (int g = 0; g < G; ++g) {
        const __m256i xp = _mm256_set1_epi32(PairAt(queries[g].x, p));
        lo[g] = _mm256_add_epi32(lo[g], _mm256_madd_epi16(w_lo, xp));
        hi[g] = _mm256_add_epi32(hi[g], _mm256_madd_epi16(w_hi, xp));
      }
    }
    const __m256i n_lo = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(norms + b * 16));
    const __m256i n_hi = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(norms + b * 16 + 8));
    for (int g = 0; g < G; ++g) {
      int32_t* out = scores + g * padded + b * 16;
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out),
                          _mm256_sub_epi32(n_lo, _mm256_slli_epi32(lo[g], 1)));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + 8),
                          _mm256_sub_epi32(n_hi, _mm256_slli_epi32(hi[g], 1)));
    }
  }
}

void ScoreAllAvx2(const int16_t* blocks, const int32_t* norms, int64_t num_blocks,
                  const ScoreQuery* queries, int num_queries, int32_t* scores) {
  const int64_t padded = num_blocks * QuantizedWords::kBlock;
  int q = 0;
  for (; q + 4 <= num_queries; q += 4) {
    ScoreAllAvx2Group<4>(blocks, norms, num_blocks, queries + q, scores + q * padded, padded);
  }
  for (; q < num_queries; ++q) {
    ScoreAllAvx2Group<1>(blocks, norms, num_blocks, queries + q, scores + q * padded, padded);
  }
}

// ---------------------------------------------------------------- AVX-512 VNNI

// GCC 12 reports its own _mm*_undefined_*() placeholders inside the AVX-512
// intrinsics as (maybe-)uninitialized (a false positive).
#pragma GCC diagnostic push
#if !defined(__clang__)  // GCC only: clang has no -Wmaybe-uninitialized
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#pragma GCC diagnostic ignored "-Wuninitialized"

#define HYBRIDMAP_AVX512_VNNI __attribute__((target("avx512f,avx512bw,avx512vnni")))

HYBRIDMAP_AVX512_VNNI void ScoreWordsAvx512(const int16_t* rows, const int32_t* norms,
                                            const ScoreQuery& query, const int32_t* words,
                                            int count, int32_t* scores) {
  __m512i x[4];
  for (int k = 0; k < 4; ++k) x[k] = _mm512_load_si512(query.x + 32 * k);
  for (int i = 0; i < count; ++i) {
    const int32_t w = words[i];
    const int16_t* c = rows + static_cast<int64_t>(w) * kDescriptorDim;
    __m512i acc0 = _mm512_dpwssd_epi32(_mm512_setzero_si512(), x[0], _mm512_loadu_si512(c));
    __m512i acc1 = _mm512_dpwssd_epi32(_mm512_setzero_si512(), x[1], _mm512_loadu_si512(c + 32));
    acc0 = _mm512_dpwssd_epi32(acc0, x[2], _mm512_loadu_si512(c + 64));
    acc1 = _mm512_dpwssd_epi32(acc1, x[3], _mm512_loadu_si512(c + 96));
    scores[i] = norms[w] - 2 * _mm512_reduce_add_epi32(_mm512_add_epi32(acc0, acc1));
  }
}

// Q queries per pass: each loaded word vector serves Q queries (Q
// independent accumulator chains). Runs at about one vpdpwssd per cycle with
// Q = 8 (measured: tiles of 4 queries x 2 or 4 blocks are 5-20% slower, 2 x 2
// twice as slow).
template <int Q>
HYBRIDMAP_AVX512_VNNI void ScoreAllAvx512Group(const int16_t* blocks, const int32_t* norms,
                                               int64_t num_blocks, const ScoreQuery* queries,
                                               int32_t* scores, int64_t padded, int32_t* least) {
  constexpr int64_t kBlockInt16 = kPairs * QuantizedWords::kBlock * 2;
  __m512i least_lanes[Q];
  for (int q = 0; q < Q; ++q)
    least_lanes[q] = _mm512_set1_epi32(std::numeric_limits<int32_t>::max());
  for (int64_t b = 0; b < num_blocks; ++b) {
    __m512i acc[Q];
    for (int q = 0; q < Q; ++q) acc[q] = _mm512_setzero_si512();
    const int16_t* block = blocks + b * kBlockInt16;
    for (int p = 0; p < kPairs; ++p) {
      const __m512i w = _mm512_loadu_si512(block + p * 32);
      for (int q = 0; q < Q; ++q) {
        acc[q] = _mm512_dpwssd_epi32(acc[q], w, _mm512_set1_epi32(PairAt(queries[q].x, p)));
      }
    }
    const __m512i n = _mm512_loadu_si512(norms + b * QuantizedWords::kBlock);
    for (int q = 0; q < Q; ++q) {
      const __m512i s = _mm512_sub_epi32(n, _mm512_add_epi32(acc[q], acc[q]));
      _mm512_storeu_si512(scores + q * padded + b * QuantizedWords::kBlock, s);
      least_lanes[q] = _mm512_min_epi32(least_lanes[q], s);
    }
  }
  for (int q = 0; q < Q; ++q) least[q] = _mm512_reduce_min_epi32(least_lanes[q]);
}

void ScoreAllAvx512(const int16_t* blocks, const int32_t* norms, int64_t num_blocks,
                    const ScoreQuery* queries, int num_queries, int32_t* scores, int32_t* least) {
  const int64_t padded = num_blocks * QuantizedWords::kBlock;
  int q = 0;
  for (; q + 8 <= num_queries; q += 8) {
    ScoreAllAvx512Group<8>(blocks, norms, num_blocks, queries + q, scores + q * padded, padded,
                           least + q);
  }
  for (; q < num_queries; ++q) {
    ScoreAllAvx512Group<1>(blocks, norms, num_blocks, queries + q, scores + q * padded, padded,
                           least + q);
  }
}

// Indices i < n with scores[i] <= threshold, ascending.
HYBRIDMAP_AVX512_VNNI void CollectAtMostAvx512(const int32_t* scores, int64_t n, int32_t threshold,
                                               std::vector<int32_t>* out) {
  out->clear();
  const __m512i t = _mm512_set1_epi32(threshold);
  int64_t i = 0;
  for (; i + 16 <= n; i += 16) {
    __mmask16 mask = _mm512_cmple_epi32_mask(_mm512_loadu_si512(scores + i), t);
    while (mask != 0) {
      out->push_back(static_cast<int32_t>(i + __builtin_ctz(mask)));
      mask &= mask - 1;
    }
  }
  AppendAtMost(scores, i, n, threshold, out);
}

#pragma GCC diagnostic pop
#endif  // HYBRIDMAP_X86_KERNELS

ScoreKernel ResolveKernel(ScoreKernel kernel) {
  if (kernel != ScoreKernel::kAuto) return kernel;
  if (ScoreKernelSupported(ScoreKernel::kAvx512Vnni)) return ScoreKernel::kAvx512Vnni;
  if (ScoreKernelSupported(ScoreKernel::kAvx2)) return ScoreKernel::kAvx2;
  return ScoreKernel::kPortable;
}

// Float rounding of SquaredDistance: relative error below 16 * 2^-24 with its
// 8 partial sums of 16 terms; 4e-6 leaves a margin.
constexpr double kFloatRelativeError = 4e-6;

}  // namespace

float DistanceUpperBound(const ScoreQuery& query, int32_t least) {
  return static_cast<float>((static_cast<double>(least) + query.band + QuantizedWords::kScale) /
                                QuantizedWords::kScale +
                            query.norm2) *
         (1.f + 1e-5f);
}

int32_t CandidateThreshold(const ScoreQuery& query, int32_t least) {
  const double float_margin =
      QuantizedWords::kScale *
      (1.0 + kFloatRelativeError * std::max(DistanceUpperBound(query, least), 0.f));
  const int64_t threshold =
      static_cast<int64_t>(least) + query.band + static_cast<int64_t>(std::ceil(float_margin));
  return static_cast<int32_t>(std::min<int64_t>(threshold, std::numeric_limits<int32_t>::max()));
}

bool ScoreKernelSupported(ScoreKernel kernel) {
  switch (kernel) {
    case ScoreKernel::kAuto:
    case ScoreKernel::kPortable:
      return true;
#if HYBRIDMAP_X86_KERNELS
    case ScoreKernel::kAvx2:
      return __builtin_cpu_supports("avx2");
    case ScoreKernel::kAvx512Vnni:
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512vnni");
#else
    default:
      return false;
#endif
  }
  return false;
}

std::string ScoreKernelName(ScoreKernel kernel) {
  switch (ResolveKernel(kernel)) {
    case ScoreKernel::kAvx2:
      return "avx2";
    case ScoreKernel::kAvx512Vnni:
      return "avx512-vnni";
    default:
      return "portable";
  }
}

ScoreKernel ParseScoreKernel(const std::string& name) {
  if (name == "auto") return ScoreKernel::kAuto;
  if (name == "portable") return ScoreKernel::kPortable;
  if (name == "avx2") return ScoreKernel::kAvx2;
  if (name == "avx512-vnni") return ScoreKernel::kAvx512Vnni;
  throw std::invalid_argument("unknown score kernel '" + name +
                              "' (expected auto, portable, avx2 or avx512-vnni)");
}

void ScoreQuery::Set(const uint8_t* descriptor) {
  // Separate simple loops: each vectorizes with the baseline instruction set.
  for (int k = 0; k < kDescriptorDim; ++k) x[k] = descriptor[k];
  for (int k = 0; k < kDescriptorDim; ++k) xf[k] = descriptor[k];
  int32_t l1 = 0;
  for (int k = 0; k < kDescriptorDim; ++k) l1 += x[k];
  norm2 = DotPortable(x, x);
  band = 2 * l1 + 1;
}

QuantizedWords::QuantizedWords(const FloatDescriptorMatrix& words, ScoreKernel kernel)
    : centres_(words), kernel_(ResolveKernel(kernel)) {
  if (!ScoreKernelSupported(kernel_)) {
    throw std::invalid_argument("QuantizedWords: this CPU does not support the " +
                                ScoreKernelName(kernel_) + " kernel");
  }
  const int64_t K = words.rows();
  if (K < 1) throw std::invalid_argument("QuantizedWords: the vocabulary is empty");
  if (K > std::numeric_limits<int32_t>::max() / 2) {
    throw std::invalid_argument("QuantizedWords: too many words");
  }
  if (!words.allFinite()) {
    throw std::invalid_argument("QuantizedWords: the vocabulary has non-finite centres");
  }
  if (words.minCoeff() < 0.f || words.maxCoeff() > 255.f) {
    throw std::invalid_argument(
        "QuantizedWords: word centres must lie in [0, 255] (the range of uint8 SIFT), got [" +
        std::to_string(words.minCoeff()) + ", " + std::to_string(words.maxCoeff()) + "]");
  }
  const int64_t num_blocks = (K + kBlock - 1) / kBlock;
  rows_.resize(K * kDescriptorDim);
  blocks_.assign(num_blocks * kBlock * kDescriptorDim, 0);
  norms_.assign(num_blocks * kBlock, kPaddingNorm);
  for (int64_t w = 0; w < K; ++w) {
    double norm2 = 0;
    for (int k = 0; k < kDescriptorDim; ++k) {
      const double c = words(w, k);
      norm2 += c * c;
      const int16_t q = static_cast<int16_t>(std::lround(kScale * c));
      rows_[w * kDescriptorDim + k] = q;
      const int64_t b = w / kBlock, lane = w % kBlock, pair = k / 2;
      blocks_[((b * kPairs + pair) * kBlock + lane) * 2 + k % 2] = q;
    }
    norms_[w] = static_cast<int32_t>(std::llround(kScale * norm2));
  }
}

void QuantizedWords::ScoreWords(const ScoreQuery& query, const int32_t* words, int count,
                                int32_t* scores) const {
#if HYBRIDMAP_X86_KERNELS
  if (kernel_ == ScoreKernel::kAvx512Vnni) {
    return ScoreWordsAvx512(rows_.data(), norms_.data(), query, words, count, scores);
  }
  if (kernel_ == ScoreKernel::kAvx2) {
    return ScoreWordsAvx2(rows_.data(), norms_.data(), query, words, count, scores);
  }
#endif
  ScoreWordsPortable(rows_.data(), norms_.data(), query, words, count, scores);
}

void QuantizedWords::ScoreAll(const ScoreQuery* queries, int num_queries, int32_t* scores,
                              int32_t* least) const {
#if HYBRIDMAP_X86_KERNELS
  const int64_t num_blocks = padded_size() / kBlock;
  if (kernel_ == ScoreKernel::kAvx512Vnni) {
    return ScoreAllAvx512(blocks_.data(), norms_.data(), num_blocks, queries, num_queries, scores,
                          least);
  }
  if (kernel_ == ScoreKernel::kAvx2) {
    ScoreAllAvx2(blocks_.data(), norms_.data(), num_blocks, queries, num_queries, scores);
  } else
#endif
  {
    ScoreAllPortable(rows_.data(), norms_.data(), size(), padded_size(), queries, num_queries,
                     scores);
  }
  for (int q = 0; q < num_queries; ++q) {
    const int32_t* row = scores + q * padded_size();
    least[q] = *std::min_element(row, row + size());
  }
}

void QuantizedWords::CollectAtMost(const int32_t* scores, int64_t n, int32_t threshold,
                                   std::vector<int32_t>* words) const {
#if HYBRIDMAP_X86_KERNELS
  if (kernel_ == ScoreKernel::kAvx512Vnni) return CollectAtMostAvx512(scores, n, threshold, words);
#endif
  words->clear();
  AppendAtMost(scores, 0, n, threshold, words);
}

float QuantizedWords::Distance(const ScoreQuery& query, int32_t word) const {
  return SquaredDistance(query.xf, centre(word), kDescriptorDim);
}

int32_t NearestCandidate(const QuantizedWords& words, const ScoreQuery& query,
                         const int32_t* candidates, size_t count, float* dist2) {
  if (count < 1) throw std::invalid_argument("NearestCandidate: no candidates");
  if (count == 1 && dist2 == nullptr) return candidates[0];
  int32_t best = -1;
  float best_dist = std::numeric_limits<float>::infinity();
  for (size_t i = 0; i < count; ++i) {
    const int32_t w = candidates[i];
    const float d = words.Distance(query, w);
    if (best < 0 || d < best_dist || (d == best_dist && w < best)) {
      best_dist = d;
      best = w;
    }
  }
  if (dist2 != nullptr) *dist2 = best_dist;
  return best;
}

void NearestWordsExact(const QuantizedWords& words, const uint8_t* descriptors, int64_t n,
                       int32_t* nearest, float* dist2, std::vector<int32_t>* scores) {
  constexpr int kGroup = 8;  // queries scored together (reuse of each loaded block)
  const int64_t padded = words.padded_size();
  scores->resize(static_cast<size_t>(kGroup * padded));
  std::vector<ScoreQuery> queries(kGroup);
  int32_t least[kGroup];
  std::vector<int32_t> candidates;
  for (int64_t begin = 0; begin < n; begin += kGroup) {
    const int count = static_cast<int>(std::min<int64_t>(kGroup, n - begin));
    for (int q = 0; q < count; ++q) queries[q].Set(descriptors + (begin + q) * kDescriptorDim);
    words.ScoreAll(queries.data(), count, scores->data(), least);
    for (int q = 0; q < count; ++q) {
      words.CollectAtMost(scores->data() + q * padded, words.size(),
                          CandidateThreshold(queries[q], least[q]), &candidates);
      nearest[begin + q] = NearestCandidate(words, queries[q], candidates.data(), candidates.size(),
                                            dist2 != nullptr ? dist2 + begin + q : nullptr);
    }
  }
}

}  // namespace hybridmap
