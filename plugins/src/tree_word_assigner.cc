// Vocabulary-tree descent for query words; see hybridmap/tree_word_assigner.h.
#include "hybridmap/tree_word_assigner.h"

#include <algorithm>

#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

namespace hybridmap {
namespace {

// CSR of `count` items grouped by key(i) in [0, num_keys); items ascending.
template <typename Key>
void Group(int64_t count, int64_t num_keys, Key key, std::vector<int64_t>* offsets,
           std::vector<int32_t>* items) {
  offsets->assign(num_keys + 1, 0);
  for (int64_t i = 0; i < count; ++i) ++(*offsets)[key(i) + 1];
  for (int64_t k = 0; k < num_keys; ++k) (*offsets)[k + 1] += (*offsets)[k];
  items->assign(count, 0);
  std::vector<int64_t> fill(offsets->begin(), offsets->end() - 1);
  for (int64_t i = 0; i < count; ++i) (*items)[fill[key(i)]++] = static_cast<int32_t>(i);
}

}  // namespace

void TreeWordAssignerOptions::Check() const {
  if (beam < 1) throw std::invalid_argument("localization.query_tree_beam must be >= 1, got " + std::to_string(beam));
}

TreeWordAssigner::TreeWordAssigner(const FloatDescriptorMatrix& words, const VocabularyTree& tree,
                                   const TreeWordAssignerOptions& options)
    : options_(options) {
  options.Check();
  words_ = std::make_unique<QuantizedWords>(words, options.kernel);
  const int64_t K = words.rows();
  const int L = tree.num_levels();
  if (L > 0 && (tree.fine_to_coarse.rows() != K || tree.fine_to_coarse.cols() != L ||
                static_cast<int>(tree.num_words.size()) != L))
    throw std::invalid_argument("TreeWordAssigner: the vocabulary tree (" + std::to_string(tree.fine_to_coarse.rows()) +
                                " words, " + std::to_string(L) + " levels) does not cover the " + std::to_string(K) +
                                " words");
  const int64_t b = tree.branching;
  int64_t parents = 1;
  for (int l = 1; l <= L; ++l) {
    const int64_t nodes = tree.centres[l - 1].rows();
    if (nodes != parents * b || static_cast<int64_t>(tree.num_words[l - 1].size()) != nodes)
      throw std::invalid_argument("TreeWordAssigner: tree level " + std::to_string(l) + " has " +
                                  std::to_string(nodes) + " nodes, expected " + std::to_string(parents * b));
    levels_.push_back(std::make_unique<QuantizedWords>(tree.centres[l - 1], options.kernel));
    std::vector<int32_t> nonempty;
    for (int64_t n = 0; n < nodes; ++n)
      if (tree.num_words[l - 1][n] > 0) nonempty.push_back(static_cast<int32_t>(n));
    std::vector<int64_t> offsets;
    std::vector<int32_t> index;
    Group(static_cast<int64_t>(nonempty.size()), parents, [&](int64_t i) { return nonempty[i] / b; }, &offsets,
          &index);
    for (int32_t& i : index) i = nonempty[i];
    child_offsets_.push_back(std::move(offsets));
    children_.push_back(std::move(index));
    parents = nodes;
  }
  for (int64_t w = 0; w < K; ++w) {
    const int64_t leaf = L > 0 ? tree.fine_to_coarse(w, L - 1) : 0;
    if (leaf < 0 || leaf >= parents)
      throw std::invalid_argument("TreeWordAssigner: word " + std::to_string(w) + " has leaf node " +
                                  std::to_string(leaf) + " outside [0, " + std::to_string(parents) + ")");
  }
  Group(K, parents, [&](int64_t w) { return L > 0 ? tree.fine_to_coarse(w, L - 1) : 0; }, &leaf_offsets_,
        &leaf_words_);
}

std::vector<int32_t> TreeWordAssigner::Assign(const uint8_t* descriptors, int64_t n) const {
  std::vector<int32_t> out(static_cast<size_t>(n));
  const size_t beam = static_cast<size_t>(options_.beam);
  ScoreQuery query;
  std::vector<int32_t> kept, next, candidates, scores;
  std::vector<int32_t> kept_scores;
  // Keeps the `beam` least (score, node) pairs of a level in kept / kept_scores
  // (ascending; ties to the lower node id, as candidates come in id order).
  auto offer = [&](int32_t score, int32_t node) {
    if (next.size() == beam && score >= kept_scores.back()) return;
    size_t pos = next.size() < beam ? next.size() : beam - 1;
    if (next.size() < beam) {
      next.push_back(node);
      kept_scores.push_back(score);
    }
    while (pos > 0 && kept_scores[pos - 1] > score) {
      next[pos] = next[pos - 1];
      kept_scores[pos] = kept_scores[pos - 1];
      --pos;
    }
    next[pos] = node;
    kept_scores[pos] = score;
  };
  for (int64_t i = 0; i < n; ++i) {
    query.Set(descriptors + i * kDescriptorDim);
    kept.assign(1, 0);
    for (size_t l = 0; l < levels_.size(); ++l) {
      next.clear();
      kept_scores.clear();
      for (const int32_t parent : kept) {
        const int64_t begin = child_offsets_[l][parent], count = child_offsets_[l][parent + 1] - begin;
        scores.resize(static_cast<size_t>(count));
        levels_[l]->ScoreWords(query, children_[l].data() + begin, static_cast<int>(count), scores.data());
        for (int64_t k = 0; k < count; ++k) offer(scores[k], children_[l][begin + k]);
      }
      std::swap(kept, next);
    }
    candidates.clear();
    for (const int32_t leaf : kept)
      candidates.insert(candidates.end(), leaf_words_.begin() + leaf_offsets_[leaf],
                        leaf_words_.begin() + leaf_offsets_[leaf + 1]);
    scores.resize(candidates.size());
    words_->ScoreWords(query, candidates.data(), static_cast<int>(candidates.size()), scores.data());
    const int32_t least = *std::min_element(scores.begin(), scores.end());
    const int32_t threshold = CandidateThreshold(query, least);
    size_t count = 0;
    for (size_t k = 0; k < candidates.size(); ++k)
      if (scores[k] <= threshold) candidates[count++] = candidates[k];
    out[i] = NearestCandidate(*words_, query, candidates.data(), count, nullptr);
  }
  return out;
}

}  // namespace hybridmap
