// Visual vocabulary (stage train_vocabulary): k-means word centres and a
// vocabulary tree over the words (Nister & Stewenius 2006; used by Active
// Search, Sattler et al. PAMI 2017 Sec. 4, for the coarse levels).
//
// Training set: observation descriptors (raw SIFT, as the query features the
// vocabulary will later quantize), pooled from one or several scene.h5 files;
// if there are more than `max_training_descriptors`, a uniform random subset
// of that size (without replacement, seeded) is used. Per-point means are not
// used: they are smoother than the raw descriptors queries bring, and a
// small scene has several times more observations than points, so small
// scenes can still train a useful vocabulary.
//
// k-means: Lloyd iterations; each iteration assigns every training descriptor
// to its nearest centre with a randomized kd-forest (approximate k-means,
// Philbin et al. CVPR 2007, as for the Active Search vocabularies) and moves
// centres to the mean of their members. Sums are exact integers, so results
// depend only on the seed, never on the thread count. Empty clusters are
// re-seeded with a random training descriptor. Initialisation: "random"
// (`size` distinct training descriptors) or "kmeans++" (Arthur & Vassilvitskii
// 2007; exact, O(N * size) distances, for small vocabularies).
//
// Default size 6000: the hybrid-compression paper uses one generic 6K-word
// vocabulary for all its scenes (trained on Dubrovnik) and its word-occupancy
// weights assume words shared by many points; Active Search uses 100K words
// for city-scale models (Dubrovnik, Rome, Vienna). Small scenes need fewer:
// with fewer training descriptors than words training is refused, and with
// only a few points per word the word-based matching and compression lose
// their meaning (use ~1 word per 10-50 points).
//
// Vocabulary tree (branching b = 10 or 16 by AutoTreeBranching, L levels by
// AutoTreeLevels: 10, 100, 1000 nodes at 6,000 words; 16 below 400): the
// word centres are clustered hierarchically into b children per node by
// balanced k-means: exact k-means (k-means++ seeded, Lloyd until stable), then
// Lloyd steps whose assignment is capacity-constrained, each child taking at
// most ceil(n / b) of its node's n words: the (word, centre) pairs in
// ascending distance, a pair taken while its word is free and its centre has
// room (greedy; ties to the lower word, then the lower centre), until the
// labels repeat (at most 100 steps). So a node of level l holds at most
// ceil(K / b) divided by b and rounded up l - 1 more times (leaves: 6 words at
// 6,000 words, 3 levels; when b^L divides K, exactly K / b^l). Why: the word
// centres are clustered (dense regions of descriptor space hold many words),
// and plain k-means keeps a dense region in one child; on the Dubrovnik-sized
// synthetic scene (tests/benchmarks/bench_localization_scale.py, 6,000 words)
// one level-1 child kept 3,173 of the 6,000 words, 221 of 1,000 leaves were
// used and a query feature's leaf held ~1,000 words, so the tree descent
// (tree_word_assigner.h) scanned about a third of the vocabulary per feature.
// The greedy constrained assignment is the simple, deterministic heuristic for
// the balanced assignment (the exact one is an assignment problem, solved by
// the Hungarian algorithm in Malinen & Franti's balanced k-means, 2014, at
// O(n^3) per step). A word moved off its nearest child is found by a query
// near it only if the descent's beam keeps both children (exact-word rates and
// their cost in tree_word_assigner.h). A node with at most b words gives each
// word its own child. Deterministic for the seed. Node ids on level l are
// parent * b + child in [0, b^l) (nodes may be empty);
// `fine_to_coarse(w, l - 1)` is the node of word w on level l, so a fine
// assignment gives the coarse ones by lookup. vocabulary.h5 stores the tree
// (format unchanged), so files trained before the balanced construction keep
// their plain k-means tree; plugins/benchmark/rebuild_vocabulary_tree rebuilds
// it from the stored words (same words and id; maps must be compressed again,
// as they record the vocabulary file's checksum).
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/util/progress.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

struct TrainVocabularyOptions {
  // Number of visual words (config vocabulary.size). 0: the size rule of the
  // stage (stages/train_vocabulary.h VocabularySizeForPoints, with
  // points_per_word / min_size / max_size below), resolved before training;
  // TrainVocabulary itself needs size >= 1.
  int size = 0;
  int points_per_word = 100;
  int min_size = 250;
  int max_size = 6000;
  // Cap on the training descriptors sampled from the observations of all
  // input scenes (config vocabulary.max_training_descriptors).
  int64_t max_training_descriptors = 500000;
  // Maximum Lloyd iterations; stops earlier when no assignment changes
  // (config vocabulary.iterations).
  int iterations = 20;
  // "random" or "kmeans++" (config vocabulary.init).
  std::string init = "random";
  // Seed of sampling, initialisation, re-seeding and the kd-forests
  // (config vocabulary.seed).
  uint64_t seed = 0;
  // kd-forest of the assignment step: trees as for word assignment (config
  // vocabulary.trees), but fewer checks (config vocabulary.training_checks):
  // approximate k-means tolerates approximate assignments, and training
  // assigns max_training_descriptors descriptors per iteration.
  int trees = 16;
  int training_checks = 64;
  // Vocabulary tree (config vocabulary.tree_branching / tree_levels);
  // tree_branching 0: AutoTreeBranching(size, tree_levels); tree_levels 0:
  // AutoTreeLevels(size, branching).
  int tree_branching = 0;
  int tree_levels = 0;
  // Worker threads; <= 0 means all hardware threads.
  int threads = 1;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

// Nodes a tree's last level may have (tree_branching^tree_levels), for
// training and for reading vocabulary.h5.
constexpr int64_t kMaxTreeLeaves = 1000000;

// Nodes of level `level` of a full tree of `branching` >= 1: branching^level
// (level 0 is the root), or kMaxTreeLeaves + 1 once it exceeds kMaxTreeLeaves,
// so that sizes read from a file cannot overflow.
inline int64_t TreeLevelNodes(int branching, int level) {
  int64_t nodes = 1;
  for (int i = 0; i < level; ++i) {
    nodes *= branching;
    if (nodes > kMaxTreeLeaves) return kMaxTreeLeaves + 1;
  }
  return nodes;
}

// 8-lane blocks one query descent scores (TreeWordAssigner's byte kernels:
// a node's children and a leaf's words each take whole blocks of 8): the
// root's children, `beam` nodes' children on each further level, and `beam`
// leaves of the balanced bound ceil(ceil(K / b) ... / b) words.
int64_t TreeDescentBlocks(int words, int branching, int levels, int beam);

// The branching of tree_branching 0: 10 (Nister & Stewenius' and Active
// Search's) or 16, whichever the query descent at the default beam scores in
// fewer blocks (TreeDescentBlocks, each with `levels`, or AutoTreeLevels of
// it when 0); of equal blocks, the tree with fewer levels (fewer node groups
// a descent scores and selects in), then 10. 10 children leave 6 of two
// blocks' 16 lanes idle and 16 fill them, but 16 adds a level later (from 4 x
// 16^l words): over the size rule's 250-6,000 words, 16 for 250-399 (the
// shared scenes' 352: 11 blocks instead of 17) and from 1,024 on, 10 for
// 400-1,023 (1,002: 14 blocks against 26). From 4,097 words the two take as
// many blocks (17 at 6,000), 16 with 2 levels and 10 with 3; on the 6,000
// words of the 1.9M-point synthetic map (its 30,000 first query features,
// beam 3, plugins/benchmark/rebuild_vocabulary_tree --queries) 16 found
// 43.6% of the exact words at 0.60 us a descriptor, 10 41.2% at 0.75 us, and
// that map's word assignment took 1.86-2.04 instead of 2.43-2.53 ms a query
// (tests/benchmarks/bench_localization_scale.py). Measured on the shared
// 352-word vocabulary (DTU scan37's 198K query features, beam 3): 92.0%
// instead of 95.0% exact words, and DTU scan37 at 1.5% took 5.0 instead of
// 6.6 ms of word assignment a query, with registrations within a query at
// every budget of the shared scenes' hybrid maps
// (tests/benchmarks/bench_operating_point.py; tree_word_assigner.h).
int AutoTreeBranching(int words, int levels);

// The tree depth of tree_levels 0: the deepest level l >= 1 with
// branching^l <= words / 4, so that leaves hold at least 4 words on average
// and the node centres (128 B each, stored with the vocabulary) stay a small
// share of the file: with branching 16, 2 levels for 1,024-16,383 words, 1
// below (branching 10: 3 levels for 6,000 words, 2 for 400-3,999).
int AutoTreeLevels(int words, int branching);

struct VocabularyTree {
  int branching = 10;
  // Level l = 1..L is index l-1: node centres [b^l, 128] (mean of the word
  // centres under the node; zeros for an empty node) and word counts [b^l].
  std::vector<FloatDescriptorMatrix> centres;
  std::vector<std::vector<int32_t>> num_words;
  // [K, L]: node of each word on each level.
  Eigen::Matrix<int32_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> fine_to_coarse;

  int num_levels() const { return static_cast<int>(centres.size()); }
  int32_t Coarse(int32_t word, int level) const { return fine_to_coarse(word, level - 1); }
};

struct Vocabulary {
  FloatDescriptorMatrix words;          // [K, 128] word centres
  std::vector<int64_t> training_count;  // [K] training descriptors per word
  VocabularyTree tree;
  std::string id;  // VocabularyId(words)

  // Training record (attributes of vocabulary.h5).
  TrainVocabularyOptions options;
  int iterations_run = 0;
  double mean_squared_error = 0;  // of the training descriptors
  std::vector<std::string> source_scenes;
  std::vector<int64_t> source_num_descriptors;  // sampled from each scene
  // Observations each scene had when the vocabulary was trained, and the
  // training options asked for (stages/train_vocabulary.h TrainingRequest):
  // what the stage compares to keep a vocabulary instead of retraining it.
  // Empty for files written before they were recorded.
  std::vector<int64_t> source_num_observations;
  std::string training_request;

  int64_t size() const { return words.rows(); }
  // Sizes, ranges and finiteness; throws InputError mentioning `source`.
  void Validate(const std::string& source) const;
};

// A centre value as vocabulary.h5 stores it (uint8, format_version 2): round
// half up, clamped to [0, 255] (centres are validated to lie in [0, 255]; NaN
// maps to 0).
inline uint8_t RoundCentre(float value) {
  if (!(value > 0.f)) return 0;
  if (value >= 255.f) return 255;
  return static_cast<uint8_t>(std::floor(value + 0.5f));
}

// 16-hex-digit FNV-1a 64 hash of the centres as stored (RoundCentre, uint8,
// row-major); stored in every file that depends on the vocabulary, so
// mismatched inputs are detected.
std::string VocabularyId(const FloatDescriptorMatrix& words);

struct KMeansResult {
  FloatDescriptorMatrix centres;
  std::vector<int32_t> assignment;  // nearest centre (approximate) per datum
  std::vector<int64_t> counts;
  int iterations_run = 0;
  double mean_squared_error = 0;
};

// Approximate k-means over uint8 descriptors (see above). Throws
// InputError if options.size exceeds the number of descriptors.
KMeansResult KMeans(const DescriptorMatrix& data, const TrainVocabularyOptions& options,
                    const Progress& progress = {});

// The balanced tree above; `seed` drives the k-means++ seeding.
VocabularyTree BuildVocabularyTree(const FloatDescriptorMatrix& words, int branching, int levels,
                                   uint64_t seed);

// The tree as vocabulary.h5 stores it, and ReadVocabulary returns it: node
// centres rounded by RoundCentre (integer centres: TreeWordAssigner's byte
// kernels serve it).
VocabularyTree RoundedTree(VocabularyTree tree);

// k-means + tree; `training` are the sampled descriptors.
Vocabulary TrainVocabulary(const DescriptorMatrix& training, const TrainVocabularyOptions& options,
                           const Progress& progress = {});

}  // namespace hybridmap
