#include "hybridmap/word_assigner.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "hybridmap/util/threading.h"

namespace hybridmap {
namespace {

// With checks >= number of words the priority search would visit the whole
// forest; an exact linear scan is then faster (measured: a kd-forest check
// costs ~3 exact word comparisons at 6K words, far more near exhaustion).
constexpr int64_t kExhaustiveFactor = 1;
// Checks of the kd-forest search that seeds the exact scan's bound.
constexpr int kSeedChecks = 16;

}  // namespace

void WordAssignerOptions::Check() const {
  if (trees < 1) {
    throw std::invalid_argument("vocabulary.trees must be >= 1, got " + std::to_string(trees));
  }
  if (checks < 1) {
    throw std::invalid_argument("vocabulary.checks must be >= 1, got " +
                                std::to_string(checks));
  }
}

WordAssigner::WordAssigner(const FloatDescriptorMatrix& words,
                           const WordAssignerOptions& options)
    : options_(options) {
  options.Check();
  if (words.rows() < 1) throw std::invalid_argument("WordAssigner: the vocabulary is empty");
  if (!words.allFinite()) {
    throw std::invalid_argument("WordAssigner: the vocabulary has non-finite centres");
  }
  KdForestOptions forest_options;
  forest_options.trees = options.trees;
  forest_options.seed = options.seed;
  forest_options.leaf_size = options.leaf_size;
  forest_ = std::make_unique<KdForest>(words.data(), words.rows(), kDescriptorDim,
                                       forest_options);
}

std::vector<int32_t> WordAssigner::Assign(const uint8_t* descriptors, int64_t n,
                                          std::vector<float>* dist2) const {
  std::vector<int32_t> words(static_cast<size_t>(n));
  if (dist2 != nullptr) dist2->assign(static_cast<size_t>(n), 0.f);
  const int64_t num_words = forest_->size();
  const bool exhaustive =
      static_cast<int64_t>(options_.checks) * kExhaustiveFactor >= num_words;
  ParallelFor(0, n, options_.threads, [&](int64_t begin, int64_t end, int) {
    KdForest::Scratch scratch;
    float query[kDescriptorDim];
    for (int64_t i = begin; i < end; ++i) {
      const uint8_t* d = descriptors + i * kDescriptorDim;
      for (int k = 0; k < kDescriptorDim; ++k) query[k] = d[k];
      float dist = 0;
      if (exhaustive) {
        // Exact: a short kd-forest search gives a good first bound, then
        // every word is compared with early abandoning.
        int32_t best = forest_->Nearest(query, kSeedChecks, &scratch, &dist);
        for (int64_t w = 0; w < num_words; ++w) {
          const float d2 = SquaredDistanceBounded(query, forest_->point(w), kDescriptorDim, dist);
          if (d2 < dist || (d2 == dist && w < best)) {
            dist = d2;
            best = static_cast<int32_t>(w);
          }
        }
        words[i] = best;
      } else {
        words[i] = forest_->Nearest(query, options_.checks, &scratch, &dist);
      }
      if (dist2 != nullptr) (*dist2)[i] = dist;
    }
  });
  return words;
}

std::vector<int32_t> AssignWordsExact(const FloatDescriptorMatrix& words,
                                      const uint8_t* descriptors, int64_t n, int threads,
                                      std::vector<float>* dist2) {
  if (words.rows() < 1) throw std::invalid_argument("AssignWordsExact: empty vocabulary");
  std::vector<int32_t> out(static_cast<size_t>(n));
  if (dist2 != nullptr) dist2->assign(static_cast<size_t>(n), 0.f);
  ParallelFor(0, n, threads, [&](int64_t begin, int64_t end, int) {
    float query[kDescriptorDim];
    for (int64_t i = begin; i < end; ++i) {
      const uint8_t* d = descriptors + i * kDescriptorDim;
      for (int k = 0; k < kDescriptorDim; ++k) query[k] = d[k];
      float best = std::numeric_limits<float>::infinity();
      int32_t best_word = 0;
      for (int64_t w = 0; w < words.rows(); ++w) {
        const float dist = SquaredDistance(query, words.row(w).data(), kDescriptorDim);
        if (dist < best) {
          best = dist;
          best_word = static_cast<int32_t>(w);
        }
      }
      out[i] = best_word;
      if (dist2 != nullptr) (*dist2)[i] = best;
    }
  });
  return out;
}

}  // namespace hybridmap
