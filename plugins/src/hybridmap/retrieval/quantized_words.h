// Word centres quantized to int16 for fast nearest-word search of uint8 SIFT
// descriptors, with the same answer as a float brute-force scan.
//
// A centre c (128 floats in [0, 255]) is stored as c_q = round(64 c) (int16)
// with n_q = round(64 |c|^2). For a descriptor x (uint8) the integer score
//
//   s(x, c) = n_q - 2 x . c_q
//
// differs from 64 (|x - c|^2 - |x|^2) by at most |x|_1 + 1/2 (the rounding of
// c_q and n_q), so the word of least float distance has a score within
// Band(x) = 2 |x|_1 + 1 of the least score. Scores select the few words in
// that band; only those are compared in float (SquaredDistance, kd_forest.h),
// and the first word of least distance wins, exactly as AssignWordsExact.
//
// Scores are integer dot products: AVX-512 VNNI (vpdpwssd, 16 words per
// instruction), AVX2 (vpmaddwd) or portable C++, picked at run time from what
// the CPU supports. All kernels give the same integers, so results never
// depend on the machine. Memory: 2 copies of the centres as int16 (row-major
// for single scores, 16-word interleaved blocks for full scans) plus the float
// centres: 1 KB per word.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/util/types.h"

namespace hybridmap {

enum class ScoreKernel { kAuto, kPortable, kAvx2, kAvx512Vnni };

// Whether this CPU runs `kernel` (kAuto and kPortable: always).
bool ScoreKernelSupported(ScoreKernel kernel);
// "portable", "avx2", "avx512-vnni" (kAuto resolves to the best supported).
std::string ScoreKernelName(ScoreKernel kernel);

// Inverse of ScoreKernelName, plus "auto"; throws std::invalid_argument.
ScoreKernel ParseScoreKernel(const std::string& name);

// A uint8 descriptor prepared for scoring: int16 copy, float copy (for the
// exact comparison) and its band.
struct ScoreQuery {
  alignas(64) int16_t x[kDescriptorDim];
  alignas(64) float xf[kDescriptorDim];
  int32_t band = 0;   // 2 |x|_1 + 1
  int32_t norm2 = 0;  // |x|^2

  void Set(const uint8_t* descriptor);
};

class QuantizedWords {
 public:
  // Quantization scale of the centres (see above).
  static constexpr int kScale = 64;
  // Words per interleaved block.
  static constexpr int kBlock = 16;

  // `words`: at least one centre, finite, every value in [0, 255] (throws
  // std::invalid_argument otherwise). kAuto picks the fastest supported
  // kernel; an unsupported explicit kernel throws.
  explicit QuantizedWords(const FloatDescriptorMatrix& words,
                          ScoreKernel kernel = ScoreKernel::kAuto);

  int64_t size() const { return centres_.rows(); }
  ScoreKernel kernel() const { return kernel_; }
  const float* centre(int64_t word) const { return centres_.row(word).data(); }

  // Scores of `count` words (ids in `words`) for one query.
  void ScoreWords(const ScoreQuery& query, const int32_t* words, int count, int32_t* scores) const;

  // Scores of every word for `num_queries` queries: scores[q * padded_size() + w]
  // (entries past size() are larger than any real score); least[q] receives
  // the least score of query q.
  void ScoreAll(const ScoreQuery* queries, int num_queries, int32_t* scores, int32_t* least) const;
  // Indices i < n with scores[i] <= threshold, ascending.
  void CollectAtMost(const int32_t* scores, int64_t n, int32_t threshold,
                     std::vector<int32_t>* words) const;
  int64_t padded_size() const { return static_cast<int64_t>(norms_.size()); }

  // Float squared L2 distance of the query to a word (the exact comparison).
  float Distance(const ScoreQuery& query, int32_t word) const;

 private:
  FloatDescriptorMatrix centres_;
  ScoreKernel kernel_ = ScoreKernel::kPortable;
  std::vector<int16_t> rows_;    // [K, 128] round(64 c)
  std::vector<int16_t> blocks_;  // [ceil(K/16), 64 pairs, 16 words, 2]
  std::vector<int32_t> norms_;   // [ceil(K/16) * 16] round(64 |c|^2), padding huge
};

// Upper bound of the float squared distance of the query's nearest word when
// the least score found is `least` (band and float rounding included).
float DistanceUpperBound(const ScoreQuery& query, int32_t least);
// Scores above this may be dropped when `least` is the least score: the word
// of least float distance scores at most this (see above).
int32_t CandidateThreshold(const ScoreQuery& query, int32_t least);
// The word of least float distance among `count` >= 1 candidate words; ties go
// to the lowest id. `dist2` (optional) receives its distance; without it a
// single candidate is returned without computing one.
int32_t NearestCandidate(const QuantizedWords& words, const ScoreQuery& query,
                         const int32_t* candidates, size_t count, float* dist2);

// Exact nearest word of each descriptor by full integer scans with float
// tie-breaking (see above); words[i] and (optional) dist2[i] for i < n.
// `scores` is scratch space, reused between calls.
void NearestWordsExact(const QuantizedWords& words, const uint8_t* descriptors, int64_t n,
                       int32_t* nearest, float* dist2, std::vector<int32_t>* scores);

}  // namespace hybridmap
