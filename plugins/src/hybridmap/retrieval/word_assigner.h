// Assignment of SIFT descriptors to visual words (nearest word centre in L2).
//
// Built once from a vocabulary, then used for the scene's point descriptors
// (stage assign_words), for observation descriptors (per-word means), in
// k-means training and for query descriptors. Two searches, both scoring
// words with the int16 kernels of quantized_words.h:
//   * the exact scan: every word, the true nearest (100% agreement with
//     AssignWordsExact);
//   * a randomized kd-forest (kd_forest.h, FLANN's algorithm and parameters)
//     comparing about `checks` words over `trees` trees.
// The forest's search is latency-bound (a check costs ~90 ns here, the scan
// ~1.5 ns per word with AVX-512 VNNI), so SearchMethod::kAuto scans all words
// whenever that costs no more than the forest at `checks`: K <= (checks +
// trees) * ScanWordsPerCheck(kernel). Measured on this project's machine
// (bench_descriptors, 6K words): scan 8.9 us per descriptor; forest 9.1 us
// at 64 checks (41% exact), 96 us at 1024 checks (82% exact). So at 6K words
// the default checks scan, and the forest serves large vocabularies (Active
// Search's 100K words) and small query_checks.
// Assign() splits the descriptors over `threads` std::threads. Results are
// deterministic for a seed and do not depend on the thread count or the CPU.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hybridmap/retrieval/kd_forest.h"
#include "hybridmap/retrieval/quantized_words.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

enum class SearchMethod {
  kAuto,    // the exact scan when it costs no more than the forest (above)
  kExact,   // always the exact scan
  kForest,  // always the kd-forest (tests, benchmarks)
};

// Words the exact scan compares in the time of one kd-forest check, per score
// kernel (measured, rounded down: AVX-512 VNNI ~60, AVX2 ~28, portable ~17).
int ScanWordsPerCheck(ScoreKernel kernel);

struct WordAssignerOptions {
  // Randomized kd-trees over the word centres (config vocabulary.trees).
  int trees = 16;
  // Word centres the kd-forest compares per descriptor (config
  // vocabulary.checks). With 16 trees and 6K words, 1024 checks find the
  // exact nearest word for ~96% of SIFT-like synthetic descriptors when the
  // words are point means (word_assigner_test; 768: ~95%, 256: ~90%), ~82%
  // with a k-means vocabulary (bench_descriptors). Active Search visits 10
  // leaves of a 100K vocabulary and accepts quantization errors: the same
  // quantizer is used for points and queries. See SearchMethod for when the
  // exact scan replaces the forest.
  int checks = 1024;
  // Seed of the kd-tree randomization (config vocabulary.seed).
  uint64_t seed = 0;
  // Points per kd-tree leaf (KdForestOptions::leaf_size); not a config key.
  int leaf_size = 4;
  // Worker threads for Assign(); <= 0 means all hardware threads.
  int threads = 1;
  // Integer score kernel (quantized_words.h); kAuto: the best this CPU runs.
  // Every kernel gives the same words.
  ScoreKernel kernel = ScoreKernel::kAuto;
  SearchMethod search = SearchMethod::kAuto;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

class WordAssigner {
 public:
  // `words`: one centre per row (at least one row, finite values).
  WordAssigner(const FloatDescriptorMatrix& words, const WordAssignerOptions& options);

  // Word id of each of the n descriptors (exact linear scan when checks >=
  // number of words) (row-major n x 128 uint8);
  // `dist2` (optional) receives the squared distances to the chosen words.
  std::vector<int32_t> Assign(const uint8_t* descriptors, int64_t n,
                              std::vector<float>* dist2 = nullptr) const;
  std::vector<int32_t> Assign(const DescriptorMatrix& descriptors,
                              std::vector<float>* dist2 = nullptr) const {
    return Assign(descriptors.data(), descriptors.rows(), dist2);
  }

  int64_t num_words() const;
  const WordAssignerOptions& options() const { return options_; }
  // True when Assign() scans all words (see SearchMethod).
  bool exhaustive() const;
  // The score kernel in use, e.g. "avx512-vnni".
  std::string kernel_name() const;

 private:
  struct ForestScratch {
    KdForest::Scratch forest;
    std::vector<int32_t> candidates;  // words compared so far
    std::vector<int32_t> scores;      // and their scores
  };
  int32_t NearestByForest(const ScoreQuery& query, ForestScratch* scratch, float* dist2) const;

  WordAssignerOptions options_;
  std::unique_ptr<QuantizedWords> quantized_;
  std::unique_ptr<KdForest> forest_;  // null when exhaustive()
};

// Exact nearest word by brute force (tests, small vocabularies).
std::vector<int32_t> AssignWordsExact(const FloatDescriptorMatrix& words,
                                      const uint8_t* descriptors, int64_t n, int threads = 1,
                                      std::vector<float>* dist2 = nullptr);

}  // namespace hybridmap
