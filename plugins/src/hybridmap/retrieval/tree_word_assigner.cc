// Vocabulary-tree descent for query words; see hybridmap/tree_word_assigner.h.
#include "hybridmap/retrieval/tree_word_assigner.h"

#include <algorithm>
#include <cmath>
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

// The rows `ids` of `centres` as uint8 if every value is an integer in
// [0, 255]; false otherwise.
bool IntegerRows(const FloatDescriptorMatrix& centres, const std::vector<int32_t>& ids,
                 DescriptorMatrix* out) {
  out->resize(static_cast<int64_t>(ids.size()), kDescriptorDim);
  for (size_t i = 0; i < ids.size(); ++i) {
    for (int k = 0; k < kDescriptorDim; ++k) {
      const float v = centres(ids[i], k);
      if (!(v >= 0.f && v <= 255.f) || v != std::floor(v)) return false;
      (*out)(static_cast<int64_t>(i), k) = static_cast<uint8_t>(v);
    }
  }
  return true;
}

// Offers (node, score) to a beam of at most `beam` nodes kept ascending by
// score, ties to the node offered first; false when the beam is full and the
// score does not beat its last.
bool OfferToBeam(int32_t node, int32_t score, int beam, int32_t* nodes, int32_t* scores,
                 int* size) {
  if (*size == beam && score >= scores[beam - 1]) return false;
  int pos = *size < beam ? (*size)++ : beam - 1;
  while (pos > 0 && scores[pos - 1] > score) {
    nodes[pos] = nodes[pos - 1];
    scores[pos] = scores[pos - 1];
    --pos;
  }
  nodes[pos] = node;
  scores[pos] = score;
  return true;
}

}  // namespace

void TreeWordAssignerOptions::Check() const {
  if (beam < 1)
    throw std::invalid_argument("localization.query_tree_beam must be >= 1, got " +
                                std::to_string(beam));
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
    throw std::invalid_argument("TreeWordAssigner: the vocabulary tree (" +
                                std::to_string(tree.fine_to_coarse.rows()) + " words, " +
                                std::to_string(L) + " levels) does not cover the " +
                                std::to_string(K) + " words");
  const int64_t b = tree.branching;
  int64_t parents = 1;
  for (int l = 1; l <= L; ++l) {
    const int64_t nodes = tree.centres[l - 1].rows();
    if (nodes != parents * b || static_cast<int64_t>(tree.num_words[l - 1].size()) != nodes)
      throw std::invalid_argument("TreeWordAssigner: tree level " + std::to_string(l) + " has " +
                                  std::to_string(nodes) + " nodes, expected " +
                                  std::to_string(parents * b));
    levels_.push_back(std::make_unique<QuantizedWords>(tree.centres[l - 1], options.kernel));
    std::vector<int32_t> nonempty;
    for (int64_t n = 0; n < nodes; ++n)
      if (tree.num_words[l - 1][n] > 0) nonempty.push_back(static_cast<int32_t>(n));
    std::vector<int64_t> offsets;
    std::vector<int32_t> index;
    Group(
        static_cast<int64_t>(nonempty.size()), parents, [&](int64_t i) { return nonempty[i] / b; },
        &offsets, &index);
    for (int32_t& i : index) i = nonempty[i];
    child_offsets_.push_back(std::move(offsets));
    children_.push_back(std::move(index));
    parents = nodes;
  }
  for (int64_t w = 0; w < K; ++w) {
    const int64_t leaf = L > 0 ? tree.fine_to_coarse(w, L - 1) : 0;
    if (leaf < 0 || leaf >= parents)
      throw std::invalid_argument("TreeWordAssigner: word " + std::to_string(w) +
                                  " has leaf node " + std::to_string(leaf) + " outside [0, " +
                                  std::to_string(parents) + ")");
  }
  Group(
      K, parents, [&](int64_t w) { return L > 0 ? tree.fine_to_coarse(w, L - 1) : 0; },
      &leaf_offsets_, &leaf_words_);
  // Integer centres: the exact uint8 kernels (all levels and the words, or
  // none), with AVX-512 VNNI or AVX2: ByteDescriptorScan's portable group
  // scores are slower than the int16 kernels (6K words, beam 2: ~2.0 against
  // ~0.8 us per descriptor with AVX2).
  if (!options.byte_kernels || words_->kernel() == ScoreKernel::kPortable) return;
  std::vector<std::unique_ptr<ByteDescriptorScan>> byte_levels;
  DescriptorMatrix rows;
  for (int l = 1; l <= L; ++l) {
    if (!IntegerRows(tree.centres[l - 1], children_[l - 1], &rows)) return;
    byte_levels.push_back(
        std::make_unique<ByteDescriptorScan>(rows, child_offsets_[l - 1], options.kernel));
  }
  if (!IntegerRows(words, leaf_words_, &rows)) return;
  byte_leaves_ = std::make_unique<ByteDescriptorScan>(rows, leaf_offsets_, options.kernel);
  byte_levels_ = std::move(byte_levels);
}

std::vector<int32_t> TreeWordAssigner::AssignBytes(const uint8_t* descriptors, int64_t n) const {
  // Descriptors are descended a chunk at a time, level by level: the
  // (descriptor, kept node) pairs of a level are grouped by node, and each
  // node's group (children or leaf words) is scored for all its descriptors
  // in one batch (ByteDescriptorScan::ScoreGroupBatch: each loaded block
  // serves several descriptors). Selection then runs per descriptor in its
  // kept order, as a descent of one descriptor at a time would.
  constexpr int64_t kChunk = 256;
  const int beam = options_.beam;
  const int num_levels = static_cast<int>(byte_levels_.size());
  int64_t stride = byte_leaves_->max_padded_group_size();
  for (const auto& level : byte_levels_) stride = std::max(stride, level->max_padded_group_size());
  std::vector<int32_t> out(static_cast<size_t>(n));
  std::vector<ByteDescriptorScan::Query> queries(kChunk);
  // Per descriptor i of the chunk: its kept nodes kept[i * beam + k], k < num_kept[i].
  std::vector<int32_t> kept(kChunk * beam), next(kChunk * beam), next_scores(kChunk * beam);
  std::vector<int> num_kept(kChunk), num_next(kChunk);
  std::vector<int32_t> scores(static_cast<size_t>(kChunk * beam * stride));
  std::vector<int32_t> positions(beam), least(beam);
  // The (descriptor, kept node) pairs of a level: descriptor and score row of
  // each, the pairs grouped by node, and their descriptors and rows in that
  // order.
  std::vector<int32_t> pair_query(kChunk * beam), pair_row(kChunk * beam), by_node;
  std::vector<int64_t> node_offsets;
  std::vector<const ByteDescriptorScan::Query*> batch(kChunk * beam);
  std::vector<int32_t*> rows(kChunk * beam);
  for (int64_t chunk = 0; chunk < n; chunk += kChunk) {
    const int m = static_cast<int>(std::min<int64_t>(kChunk, n - chunk));
    for (int i = 0; i < m; ++i) {
      queries[i].Set(descriptors + (chunk + i) * kDescriptorDim);
      kept[i * beam] = 0;
      num_kept[i] = 1;
    }
    for (int l = 0; l <= num_levels; ++l) {
      const ByteDescriptorScan& scan = l < num_levels ? *byte_levels_[l] : *byte_leaves_;
      // Pair (i, k) scores into row i * beam + k.
      int64_t num_pairs = 0;
      for (int i = 0; i < m; ++i) {
        for (int k = 0; k < num_kept[i]; ++k) {
          pair_query[num_pairs] = i;
          pair_row[num_pairs++] = i * beam + k;
        }
      }
      const int64_t num_nodes = scan.num_groups();
      Group(
          num_pairs, num_nodes, [&](int64_t j) { return kept[pair_row[j]]; }, &node_offsets,
          &by_node);
      for (int64_t t = 0; t < num_pairs; ++t) {
        batch[t] = &queries[pair_query[by_node[t]]];
        rows[t] = scores.data() + pair_row[by_node[t]] * stride;
      }
      for (int64_t g = 0; g < num_nodes; ++g) {
        const int64_t begin = node_offsets[g], count = node_offsets[g + 1] - begin;
        if (count > 0)
          scan.ScoreGroupBatch(batch.data() + begin, static_cast<int>(count), g,
                               rows.data() + begin);
      }
      if (l < num_levels) {
        // As Assign: the `beam` least (score, node) in the order the children
        // are met (kept order, then child order); a group's least come
        // ascending, so its first rejected one ends it.
        const int64_t* offsets = child_offsets_[l].data();
        const int32_t* children = children_[l].data();
        for (int i = 0; i < m; ++i) {
          int size = 0;
          for (int k = 0; k < num_kept[i]; ++k) {
            const int32_t node = kept[i * beam + k];
            const int64_t begin = offsets[node];
            const int take = static_cast<int>(std::min<int64_t>(beam, offsets[node + 1] - begin));
            scan.SelectLeast(node, take, scores.data() + (i * beam + k) * stride, positions.data(),
                             least.data());
            for (int c = 0; c < take; ++c) {
              if (!OfferToBeam(children[begin + positions[c]], least[c], beam, &next[i * beam],
                               &next_scores[i * beam], &size))
                break;
            }
          }
          num_next[i] = size;
        }
        std::swap(kept, next);
        std::swap(num_kept, num_next);
        continue;
      }
      // Exact distances: the least (score, word) wins; a leaf's words ascend,
      // so its first least is its lowest word of least score.
      for (int i = 0; i < m; ++i) {
        int32_t best = -1, best_score = std::numeric_limits<int32_t>::max();
        for (int k = 0; k < num_kept[i]; ++k) {
          const int32_t leaf = kept[i * beam + k];
          scan.SelectLeast(leaf, 1, scores.data() + (i * beam + k) * stride, positions.data(),
                           least.data());
          const int32_t w = leaf_words_[leaf_offsets_[leaf] + positions[0]];
          if (least[0] < best_score || (least[0] == best_score && w < best)) {
            best_score = least[0];
            best = w;
          }
        }
        out[chunk + i] = best;
      }
    }
  }
  return out;
}

std::vector<int32_t> TreeWordAssigner::Assign(const uint8_t* descriptors, int64_t n) const {
  if (byte_leaves_ != nullptr) return AssignBytes(descriptors, n);
  std::vector<int32_t> out(static_cast<size_t>(n));
  const int beam = options_.beam;
  // Scratch sized once: the largest group of children / leaf words times the beam.
  int64_t max_group = 1;
  for (const std::vector<int64_t>& offsets : child_offsets_)
    for (size_t g = 0; g + 1 < offsets.size(); ++g)
      max_group = std::max(max_group, offsets[g + 1] - offsets[g]);
  for (size_t g = 0; g + 1 < leaf_offsets_.size(); ++g)
    max_group = std::max(max_group, leaf_offsets_[g + 1] - leaf_offsets_[g]);
  std::vector<int32_t> kept_buf(beam), next_buf(beam), next_scores(beam);
  std::vector<int32_t> scores(static_cast<size_t>(beam * max_group)), candidates(scores.size());
  ScoreQuery query;
  for (int64_t i = 0; i < n; ++i) {
    query.Set(descriptors + i * kDescriptorDim);
    int32_t* kept = kept_buf.data();
    int32_t* next = next_buf.data();
    int num_kept = 1;
    kept[0] = 0;
    for (size_t l = 0; l < levels_.size(); ++l) {
      const int64_t* offsets = child_offsets_[l].data();
      const int32_t* children = children_[l].data();
      int num_next = 0;
      for (int k = 0; k < num_kept; ++k) {
        const int64_t begin = offsets[kept[k]];
        const int count = static_cast<int>(offsets[kept[k] + 1] - begin);
        levels_[l]->ScoreWords(query, children + begin, count, scores.data());
        // Keep the `beam` least (score, node), ascending; ties to the lower
        // node id (children come in id order, parents in kept order).
        for (int c = 0; c < count; ++c)
          OfferToBeam(children[begin + c], scores[c], beam, next, next_scores.data(), &num_next);
      }
      std::swap(kept, next);
      num_kept = num_next;
    }
    size_t num_candidates = 0;
    for (int k = 0; k < num_kept; ++k) {
      const int64_t begin = leaf_offsets_[kept[k]], end = leaf_offsets_[kept[k] + 1];
      std::copy(leaf_words_.data() + begin, leaf_words_.data() + end,
                candidates.data() + num_candidates);
      num_candidates += static_cast<size_t>(end - begin);
    }
    words_->ScoreWords(query, candidates.data(), static_cast<int>(num_candidates), scores.data());
    const int32_t least = *std::min_element(scores.data(), scores.data() + num_candidates);
    const int32_t threshold = CandidateThreshold(query, least);
    size_t count = 0;
    for (size_t k = 0; k < num_candidates; ++k)
      if (scores[k] <= threshold) candidates[count++] = candidates[k];
    out[i] = NearestCandidate(*words_, query, candidates.data(), count, nullptr);
  }
  return out;
}

}  // namespace hybridmap
