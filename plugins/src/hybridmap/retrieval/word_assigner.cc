#include "hybridmap/retrieval/word_assigner.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "hybridmap/retrieval/quantized_words.h"
#include "hybridmap/util/threading.h"

namespace hybridmap {

int ScanWordsPerCheck(ScoreKernel kernel) {
  switch (kernel) {
    case ScoreKernel::kAvx512Vnni:
      return 48;
    case ScoreKernel::kAvx2:
      return 24;
    default:
      return 12;
  }
}

void WordAssignerOptions::Check() const {
  if (trees < 1) {
    throw std::invalid_argument("vocabulary.trees must be >= 1, got " + std::to_string(trees));
  }
  if (checks < 1) {
    throw std::invalid_argument("vocabulary.checks must be >= 1, got " + std::to_string(checks));
  }
}

WordAssigner::WordAssigner(const FloatDescriptorMatrix& words, const WordAssignerOptions& options)
    : options_(options) {
  options.Check();
  quantized_ = std::make_unique<QuantizedWords>(words, options.kernel);  // checks the words
  if (!exhaustive()) {
    KdForestOptions forest_options;
    forest_options.trees = options.trees;
    forest_options.seed = options.seed;
    forest_options.leaf_size = options.leaf_size;
    forest_ =
        std::make_unique<KdForest>(words.data(), words.rows(), kDescriptorDim, forest_options);
  }
}

int64_t WordAssigner::num_words() const { return quantized_->size(); }

bool WordAssigner::exhaustive() const {
  switch (options_.search) {
    case SearchMethod::kExact:
      return true;
    case SearchMethod::kForest:
      return false;
    default:
      return num_words() <= static_cast<int64_t>(options_.checks + options_.trees) *
                                ScanWordsPerCheck(quantized_->kernel());
  }
}

std::string WordAssigner::kernel_name() const { return ScoreKernelName(quantized_->kernel()); }

int32_t WordAssigner::NearestByForest(const ScoreQuery& query, ForestScratch* scratch,
                                      float* dist2) const {
  scratch->candidates.clear();
  scratch->scores.clear();
  int32_t least = std::numeric_limits<int32_t>::max();
  forest_->Search(query.xf, options_.checks, &scratch->forest,
                  [&](const int32_t* words, int count) {
                    const size_t offset = scratch->scores.size();
                    scratch->candidates.insert(scratch->candidates.end(), words, words + count);
                    scratch->scores.resize(offset + count);
                    quantized_->ScoreWords(query, words, count, scratch->scores.data() + offset);
                    for (int i = 0; i < count; ++i)
                      least = std::min(least, scratch->scores[offset + i]);
                    return DistanceUpperBound(query, least);
                  });
  // Keep only the compared words that may be the nearest of them.
  const int32_t threshold = CandidateThreshold(query, least);
  size_t kept = 0;
  for (size_t i = 0; i < scratch->candidates.size(); ++i) {
    if (scratch->scores[i] <= threshold) scratch->candidates[kept++] = scratch->candidates[i];
  }
  return NearestCandidate(*quantized_, query, scratch->candidates.data(), kept, dist2);
}

std::vector<int32_t> WordAssigner::Assign(const uint8_t* descriptors, int64_t n,
                                          std::vector<float>* dist2) const {
  std::vector<int32_t> words(static_cast<size_t>(n));
  if (dist2 != nullptr) dist2->assign(static_cast<size_t>(n), 0.f);
  ParallelFor(0, n, options_.threads, [&](int64_t begin, int64_t end, int) {
    if (exhaustive()) {
      std::vector<int32_t> scores;
      NearestWordsExact(*quantized_, descriptors + begin * kDescriptorDim, end - begin,
                        words.data() + begin, dist2 != nullptr ? dist2->data() + begin : nullptr,
                        &scores);
      return;
    }
    ForestScratch scratch;
    ScoreQuery query;
    for (int64_t i = begin; i < end; ++i) {
      query.Set(descriptors + i * kDescriptorDim);
      words[i] = NearestByForest(query, &scratch, dist2 != nullptr ? dist2->data() + i : nullptr);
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
