// Assignment of SIFT descriptors to visual words (nearest word centre in L2).
//
// Built once from a vocabulary, then used for the scene's point descriptors
// (stage assign_words), for observation descriptors (per-word means) and later
// for query descriptors. Approximate search with a randomized kd-forest
// (kd_forest.h) visiting `checks` leaves over `trees` trees; Assign() splits
// the descriptors over `threads` std::threads. Results are deterministic for
// a seed and do not depend on the thread count.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "hybridmap/kd_forest.h"
#include "hybridmap/types.h"

namespace hybridmap {

struct WordAssignerOptions {
  // Randomized kd-trees over the word centres (config vocabulary.trees).
  int trees = 16;
  // Word centres compared per descriptor (config vocabulary.checks); a value
  // >= the number of words selects an exact linear scan. With 16 trees and
  // 6K words, 1024 checks find the exact nearest word for ~96% of SIFT-like
  // synthetic descriptors when the words are point means
  // (word_assigner_test; 768: ~95%, 256: ~90%), but only ~79% (768 checks)
  // with a k-means vocabulary (bench_descriptors; 128 checks: ~48% at 1/5
  // of the time). Active Search
  // visits 10 leaves of a 100K vocabulary and accepts quantization errors:
  // the same quantizer is used for points and queries.
  int checks = 1024;
  // Seed of the kd-tree randomization (config vocabulary.seed).
  uint64_t seed = 0;
  // Points per kd-tree leaf (KdForestOptions::leaf_size); not a config key.
  int leaf_size = 4;
  // Worker threads for Assign(); <= 0 means all hardware threads.
  int threads = 1;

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

  int64_t num_words() const { return forest_->size(); }
  const WordAssignerOptions& options() const { return options_; }

 private:
  WordAssignerOptions options_;
  std::unique_ptr<KdForest> forest_;
};

// Exact nearest word by brute force (tests, small vocabularies).
std::vector<int32_t> AssignWordsExact(const FloatDescriptorMatrix& words,
                                      const uint8_t* descriptors, int64_t n, int threads = 1,
                                      std::vector<float>* dist2 = nullptr);

}  // namespace hybridmap
