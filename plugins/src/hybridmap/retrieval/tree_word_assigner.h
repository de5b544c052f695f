// Query word assignment by descending the vocabulary tree (Nister & Stewenius
// 2006; what Active Search uses for its query features, Sattler et al. PAMI
// 2017 Sec. 4): at each level the query is compared with the children of the
// `beam` nodes kept from the level above (level 1: the root's children) and
// the `beam` nearest are kept; at the leaves (the tree's last level) the
// words under the kept nodes are compared and the nearest of them wins (exact
// float comparison among the candidates, as WordAssigner: first word of least
// distance, ties to the lower id). Node and word comparisons use the int16
// score kernels of quantized_words.h; when every word and node centre is an
// integer (vocabulary.h5 stores them as uint8, so always for vocabularies
// read from file) and the CPU has AVX2 or AVX-512 VNNI, they use
// ByteDescriptorScan's exact uint8 kernels instead, each node's children and
// each leaf's words laid out as one group: the same integer ordering, hence
// the same words, without the float tie-break (the float distance of integer
// centres is exact), and each group's least are selected in vector lanes
// (ByteDescriptorScan::SelectLeast) instead of a branch per node or word.
// That path descends a chunk of descriptors level by level, scoring each
// node's group for all the chunk's descriptors that kept the node in one
// batch (ByteDescriptorScan::ScoreGroupBatch), so that each loaded block
// serves several descriptors. Measured: AVX-512 VNNI, 0.88 -> 0.43 us per
// descriptor at 6K words, beam 2 (tree_word_assigner_test), DTU scan37,
// 1,172 words: 13.1 -> 4.4 ms a query (one descriptor at a time); AVX2 (AMD
// EPYC, Zen 2), the shared 352-word vocabulary on DTU scan37's query
// features: 0.87 -> 0.48 us per descriptor at beam 3 (rebuild_vocabulary_tree
// --queries), 10.1 -> 5.9-6.6 ms a query, 6K synthetic words at beam 3: 0.90
// us against the int16 kernels' 1.12.
//
// Cost per descriptor with branching b, L levels and K words: about
// beam x (b x L + K / b^L) comparisons (a node's group scored in whole
// 8-lane blocks: 10 children take 16 lanes, as 16 do), a bound since the tree is balanced
// (vocabulary.h: a leaf holds at most 6 words at b = 10, L = 3, K = 6,000;
// beam 3: ~108 of the exact scan's 6,000). The plain k-means tree before it
// kept dense regions of words in large leaves (~1,000 words per query
// feature's leaf on the 1.9M-point synthetic map), which cost more and found
// the exact word more often. It is approximate: a descriptor near a node
// boundary may descend into the wrong branch; a larger beam finds the exact
// word more often. The map's words come from the exact scan (or a kd-forest),
// so a wrongly descended feature loses its match. Exact-word rate and CPU per
// descriptor, beam 1 / 2 / 3 / 4 (plugins/benchmark/rebuild_vocabulary_tree
// --queries, load ~7 on 2 cores): the 6,000-word vocabulary of the 1.9M-point
// synthetic map (tests/benchmarks/bench_localization_scale.py), balanced tree
// 20 / 32 / 40 / 47% at 0.27 / 0.41 / 0.55 / 0.76 us, plain tree 51 / 66 /
// 76 / 84% at 1.9 / 1.9 / 2.6 / 3.2 us (at equal exact-word rates the two
// cost about the same: balanced beam 8, 64% at 2.1 us); the shared 1,172-word
// vocabulary on DTU scan37's query features, balanced 42 / 63 / 74 / 81%,
// plain 46 / 68 / 79 / 86%, both 0.19 / 0.25 / 0.34 / 0.44 us. On 6K
// synthetic words (tree_word_assigner_test) beam 1 / 2 / 3: 52% / 67% / 74%
// at ~0.35 / ~0.4 / ~0.6 us with the byte kernels (exact scan ~9 us). The
// default beam is 3: with the balanced tree, beam 2 registered 96 of 100
// queries on the 1.9M-point map (plain tree and beam 3: 98). DTU scan37 and the
// shared scenes at 1.5% and 3% (tests/benchmarks/bench_query_speed.py, hybrid):
// 63 of 74 queries registered as with main's plain tree and beam 2 (dtu 3%:
// 15 against 16, temple 1.5%: 6 against 5), 6.8 against 6.5 ms CPU per query
// on DTU at 1.5% (load 6.7 on 2 cores). For that block layout the default
// tree_branching 0 picks 16 where it descends in fewer blocks (or as few, with fewer levels)
// (vocabulary.h, AutoTreeBranching): the shared 352-word vocabulary (one
// level) then costs 88 lanes a descent instead of 136 at beam 3, with 92.0% instead of 95.0% exact
// words on DTU scan37's 198K query features (beam 4: 95.9% at 112 lanes). With the global ratio
// test a feature's word only orders the search for unique matches (and picks the cell on large
// maps), so a wrong word mostly moves its multi-matches.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "hybridmap/retrieval/byte_descriptor_scan.h"
#include "hybridmap/retrieval/quantized_words.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

struct TreeWordAssignerOptions {
  // Nodes kept per level (config localization.query_tree_beam).
  int beam = 3;
  // Integer score kernel (quantized_words.h); every kernel gives the same words.
  ScoreKernel kernel = ScoreKernel::kAuto;
  // Integer centres and the AVX-512 VNNI kernel: the exact uint8 kernels
  // (byte_descriptor_scan.h); false: always the int16 kernels. Both give the
  // same words.
  bool byte_kernels = true;

  void Check() const;  // throws std::invalid_argument naming the field
};

class TreeWordAssigner {
 public:
  // `words` [K, 128] and their tree (`tree.fine_to_coarse` K x L). Throws
  // std::invalid_argument if the tree does not cover the words. A tree
  // without levels makes every word a candidate (the exact scan).
  TreeWordAssigner(const FloatDescriptorMatrix& words, const VocabularyTree& tree,
                   const TreeWordAssignerOptions& options);

  // Word of each of the n descriptors (row-major n x 128 uint8). Thread-safe.
  std::vector<int32_t> Assign(const uint8_t* descriptors, int64_t n) const;
  int64_t num_words() const { return words_->size(); }
  // Whether the exact uint8 kernels serve this vocabulary (integer centres,
  // AVX-512 VNNI).
  bool uses_byte_kernels() const { return byte_leaves_ != nullptr; }

 private:
  TreeWordAssignerOptions options_;
  std::unique_ptr<QuantizedWords> words_;
  // Per level l = 1..L (index l - 1): node centres as int16, the non-empty
  // children of each node of the level above (CSR; level 1: one parent).
  std::vector<std::unique_ptr<QuantizedWords>> levels_;
  std::vector<std::vector<int64_t>> child_offsets_;
  std::vector<std::vector<int32_t>> children_;
  // Words under each node of the last level (CSR).
  std::vector<int64_t> leaf_offsets_;
  std::vector<int32_t> leaf_words_;
  // Integer centres: per level, the children_ rows grouped by parent; the
  // leaf_words_ rows grouped by leaf (null otherwise).
  std::vector<std::unique_ptr<ByteDescriptorScan>> byte_levels_;
  std::unique_ptr<ByteDescriptorScan> byte_leaves_;

  std::vector<int32_t> AssignBytes(const uint8_t* descriptors, int64_t n) const;
};

}  // namespace hybridmap
