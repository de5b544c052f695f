#include "hybridmap/retrieval/vocabulary.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "hybridmap/retrieval/kd_forest.h"
#include "hybridmap/retrieval/tree_word_assigner.h"
#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/util/errors.h"
#include "hybridmap/util/random.h"
#include "hybridmap/util/threading.h"

namespace hybridmap {
namespace {

int64_t RandomIndex(std::mt19937_64* rng, int64_t n) {
  return static_cast<int64_t>((*rng)() % static_cast<uint64_t>(n));
}

float DistanceToFloat(const uint8_t* d, const float* c) {
  float q[kDescriptorDim];
  for (int k = 0; k < kDescriptorDim; ++k) q[k] = d[k];
  return SquaredDistance(q, c, kDescriptorDim);
}

// k-means++ D^2 sampling: index i with probability d2[i] / total.
int64_t SampleByWeight(const std::vector<float>& d2, double total, std::mt19937_64* rng) {
  const int64_t n = static_cast<int64_t>(d2.size());
  double r = Uniform01(rng) * total;
  for (int64_t i = 0; i < n; ++i) {
    r -= d2[i];
    if (r < 0) return i;
  }
  return n - 1;
}

// Labels of `n` points for `k` centres, each centre taking at most
// `capacity` points (k * capacity >= n): the (point, centre) pairs in
// ascending squared distance (ties: lower point, then lower centre), a pair
// taken when its point is still free and its centre has room. `d2` is n x k,
// row-major.
std::vector<int> AssignWithCapacity(const std::vector<float>& d2, int n, int k, int capacity) {
  std::vector<int64_t> pairs(static_cast<size_t>(n) * k);
  std::iota(pairs.begin(), pairs.end(), int64_t{0});
  std::sort(pairs.begin(), pairs.end(),
            [&](int64_t a, int64_t b) { return d2[a] < d2[b] || (d2[a] == d2[b] && a < b); });
  std::vector<int> labels(n, -1), load(k, 0);
  int assigned = 0;
  for (const int64_t pair : pairs) {
    const int i = static_cast<int>(pair / k), c = static_cast<int>(pair % k);
    if (labels[i] >= 0 || load[c] == capacity) continue;
    labels[i] = c;
    ++load[c];
    if (++assigned == n) break;
  }
  return labels;
}

// Balanced k-means of a tree node's words: at most ceil(n / k) words per
// child (see vocabulary.h). k-means++ seeding and Lloyd until stable, then
// Lloyd steps with the capacity-constrained assignment (AssignWithCapacity)
// instead of the nearest centre, until the labels repeat or 100 steps.
// Returns a label in [0, k) per point.
std::vector<int> ClusterCentres(const FloatDescriptorMatrix& words,
                                const std::vector<int32_t>& members, int k, std::mt19937_64* rng) {
  const int n = static_cast<int>(members.size());
  std::vector<int> labels(n, 0);
  if (n <= k) {
    std::iota(labels.begin(), labels.end(), 0);
    return labels;
  }
  auto point = [&](int i) { return words.row(members[i]).data(); };
  FloatDescriptorMatrix centres(k, kDescriptorDim);
  std::vector<float> d2(n, std::numeric_limits<float>::infinity());
  int chosen = static_cast<int>(RandomIndex(rng, n));
  for (int c = 0; c < k; ++c) {
    centres.row(c) = words.row(members[chosen]);
    double total = 0;
    for (int i = 0; i < n; ++i) {
      d2[i] = std::min(d2[i], SquaredDistance(point(i), centres.row(c).data(), kDescriptorDim));
      total += d2[i];
    }
    if (c + 1 == k) break;
    chosen = static_cast<int>(SampleByWeight(d2, total, rng));
  }
  const auto move_centres = [&] {
    Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(k, kDescriptorDim);
    std::vector<int> counts(k, 0);
    for (int i = 0; i < n; ++i) {
      sums.row(labels[i]) += words.row(members[i]).cast<double>();
      ++counts[labels[i]];
    }
    for (int c = 0; c < k; ++c) {
      if (counts[c] > 0) centres.row(c) = (sums.row(c) / counts[c]).cast<float>();
    }
  };
  std::vector<float> distances(static_cast<size_t>(n) * k);
  const auto measure_distances = [&] {
    for (int i = 0; i < n; ++i)
      for (int c = 0; c < k; ++c)
        distances[static_cast<size_t>(i) * k + c] =
            SquaredDistance(point(i), centres.row(c).data(), kDescriptorDim);
  };
  // Plain k-means.
  for (int it = 0; it < 100; ++it) {
    measure_distances();
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      const float* row = distances.data() + static_cast<size_t>(i) * k;
      const int best = static_cast<int>(std::min_element(row, row + k) - row);
      if (it == 0 || labels[i] != best) changed = true;
      labels[i] = best;
    }
    if (!changed) break;
    move_centres();
  }
  // Capacity-constrained steps from the k-means centres.
  const int capacity = (n + k - 1) / k;
  for (int it = 0; it < 100; ++it) {
    measure_distances();
    std::vector<int> next = AssignWithCapacity(distances, n, k, capacity);
    const bool stable = it > 0 && next == labels;
    labels.swap(next);
    if (stable) break;
    move_centres();
  }
  return labels;
}

}  // namespace

int AutoTreeLevels(int words, int branching) {
  if (branching < 2) throw std::invalid_argument("vocabulary.tree_branching must be >= 2");
  int levels = 1;
  // branching^(levels + 1) <= words / 4, in integers: 4 * branching^(levels + 1) <= words.
  int64_t next = int64_t{branching} * branching;
  while (levels < 6 && 4 * next <= words) {
    ++levels;
    next *= branching;
  }
  return levels;
}

int64_t TreeDescentBlocks(int words, int branching, int levels, int beam) {
  if (words < 1 || branching < 2 || levels < 1 || beam < 1)
    throw std::invalid_argument("TreeDescentBlocks: words, levels, beam >= 1 and branching >= 2");
  const auto blocks = [](int64_t lanes) { return (lanes + 7) / 8; };
  int64_t leaf = words;
  for (int l = 0; l < levels; ++l) leaf = (leaf + branching - 1) / branching;
  return blocks(branching) + int64_t{levels - 1} * beam * blocks(branching) + beam * blocks(leaf);
}

int AutoTreeBranching(int words, int levels) {
  const int beam = TreeWordAssignerOptions{}.beam;
  // (blocks, levels), least first; a full tie keeps the first branching, 10.
  int best = 0;
  std::pair<int64_t, int> best_cost;
  for (const int branching : {10, 16}) {
    if (levels > 0 && TreeLevelNodes(branching, levels) > kMaxTreeLeaves) continue;
    const int depth = levels > 0 ? levels : AutoTreeLevels(words, branching);
    const std::pair<int64_t, int> cost{TreeDescentBlocks(words, branching, depth, beam), depth};
    if (best == 0 || cost < best_cost) {
      best = branching;
      best_cost = cost;
    }
  }
  return best;
}

void TrainVocabularyOptions::Check() const {
  auto fail = [](const std::string& field, const std::string& what) {
    throw std::invalid_argument("vocabulary." + field + " " + what);
  };
  if (size < 1) {
    fail("size", "must be >= 1 to train, got " + std::to_string(size) +
                     " (size 0, the size rule, is resolved by the train_vocabulary stage)");
  }
  if (max_training_descriptors < 1) {
    fail("max_training_descriptors",
         "must be >= 1, got " + std::to_string(max_training_descriptors));
  }
  if (max_training_descriptors < size) {
    fail("max_training_descriptors", "(" + std::to_string(max_training_descriptors) +
                                         ") must be >= vocabulary.size (" + std::to_string(size) +
                                         ")");
  }
  if (iterations < 1) fail("iterations", "must be >= 1, got " + std::to_string(iterations));
  if (init != "random" && init != "kmeans++") {
    fail("init", "must be 'random' or 'kmeans++', got '" + init + "'");
  }
  if (trees < 1) fail("trees", "must be >= 1, got " + std::to_string(trees));
  if (training_checks < 1) {
    fail("training_checks", "must be >= 1, got " + std::to_string(training_checks));
  }
  if (tree_branching != 0 && tree_branching < 2)
    fail("tree_branching", "must be 0 (automatic) or >= 2, got " + std::to_string(tree_branching));
  if (tree_levels < 0) {
    fail("tree_levels", "must be >= 0 (0: automatic), got " + std::to_string(tree_levels));
  }
  // With tree_branching 0, AutoTreeBranching leaves out a branching over the
  // limit, and 10 (its smaller choice) must fit.
  if (tree_levels > 0 &&
      TreeLevelNodes(tree_branching > 0 ? tree_branching : 10, tree_levels) > kMaxTreeLeaves) {
    fail("tree_levels", "gives tree_branching^tree_levels > 1e6 nodes on the last level");
  }
}

std::string VocabularyId(const FloatDescriptorMatrix& words) {
  // FNV-1a 64 (offset basis 14695981039346656037, prime 1099511628211) over
  // the centres as stored in vocabulary.h5: uint8, row-major, each value
  // rounded by RoundCentre (vocabulary.h). Unrounded and rounded
  // centres therefore get the same id, the id of the file.
  uint64_t h = 14695981039346656037ULL;
  const float* values = words.data();
  const size_t n = static_cast<size_t>(words.size());
  for (size_t i = 0; i < n; ++i) {
    h ^= RoundCentre(values[i]);
    h *= 1099511628211ULL;
  }
  char buffer[17];
  std::snprintf(buffer, sizeof(buffer), "%016llx", static_cast<unsigned long long>(h));
  return buffer;
}

void Vocabulary::Validate(const std::string& source) const {
  auto fail = [&](const std::string& what) { throw InputError("'" + source + "': " + what); };
  const int64_t K = size();
  if (K < 1) fail("the vocabulary has no words");
  if (!words.allFinite()) fail("words/centre contains NaN or inf");
  Eigen::Index low_row = 0, high_row = 0, col = 0;
  const float low = words.minCoeff(&low_row, &col), high = words.maxCoeff(&high_row, &col);
  if (low < 0.f || high > 255.f) {
    fail("words/centre must lie in [0, 255] (the range of uint8 SIFT), found " +
         std::to_string(low < 0.f ? low : high) + " in word " +
         std::to_string(low < 0.f ? low_row : high_row));
  }
  if (static_cast<int64_t>(training_count.size()) != K)
    fail("words/num_training_descriptors has wrong length");
  const int L = tree.num_levels();
  if (tree.branching < 2) fail("tree_branching must be >= 2");
  if (tree.fine_to_coarse.rows() != K || tree.fine_to_coarse.cols() != L) {
    fail("tree/fine_to_coarse must have shape [num_words, tree_levels]");
  }
  for (int l = 1; l <= L; ++l) {
    const int64_t nodes = TreeLevelNodes(tree.branching, l);
    if (tree.centres[l - 1].rows() != nodes ||
        static_cast<int64_t>(tree.num_words[l - 1].size()) != nodes) {
      fail("tree level " + std::to_string(l) + " must have " + std::to_string(nodes) + " nodes");
    }
    for (int64_t w = 0; w < K; ++w) {
      const int32_t node = tree.fine_to_coarse(w, l - 1);
      if (node < 0 || node >= nodes) {
        fail("tree/fine_to_coarse[" + std::to_string(w) + ", " + std::to_string(l - 1) +
             "] = " + std::to_string(node) + " is outside [0, " + std::to_string(nodes) + ")");
      }
      if (l > 1 && node / tree.branching != tree.fine_to_coarse(w, l - 2)) {
        fail("tree/fine_to_coarse row " + std::to_string(w) + " is not a path in the tree");
      }
    }
  }
}

namespace {

// Word assignment of the Lloyd steps: the training kd-forest settings.
WordAssignerOptions TrainingAssignerOptions(const TrainVocabularyOptions& options, uint64_t seed,
                                            int threads) {
  WordAssignerOptions assigner_options;
  assigner_options.trees = options.trees;
  assigner_options.checks = options.training_checks;
  assigner_options.seed = seed;
  assigner_options.threads = threads;
  return assigner_options;
}

// Initial centres: `K` distinct random descriptors (init "random") or k-means++
// seeding (Arthur & Vassilvitskii 2007).
FloatDescriptorMatrix InitialCentres(const DescriptorMatrix& data,
                                     const TrainVocabularyOptions& options, int threads,
                                     std::mt19937_64* rng, const Progress& progress) {
  const int64_t N = data.rows();
  const int K = options.size;
  FloatDescriptorMatrix centres(K, kDescriptorDim);
  if (options.init == "random") {
    std::vector<int64_t> indices(N);
    std::iota(indices.begin(), indices.end(), 0);
    for (int k = 0; k < K; ++k) {
      const int64_t j = k + RandomIndex(rng, N - k);
      std::swap(indices[k], indices[j]);
      centres.row(k) = data.row(indices[k]).cast<float>();
    }
    return centres;
  }
  std::vector<float> d2(N, std::numeric_limits<float>::infinity());
  int64_t chosen = RandomIndex(rng, N);
  for (int k = 0; k < K; ++k) {
    centres.row(k) = data.row(chosen).cast<float>();
    const float* centre = centres.row(k).data();
    std::vector<double> partial(threads, 0.0);
    ParallelFor(0, N, threads, [&](int64_t begin, int64_t end, int t) {
      double sum = 0;
      for (int64_t i = begin; i < end; ++i) {
        d2[i] = std::min(d2[i], DistanceToFloat(data.row(i).data(), centre));
        sum += d2[i];
      }
      partial[t] = sum;
    });
    if (k + 1 == K) break;
    double total = 0;
    for (double s : partial) total += s;
    if (!(total > 0)) {
      chosen = RandomIndex(rng, N);
      continue;
    }
    chosen = SampleByWeight(d2, total, rng);
    if (k > 0 && (k + 1) % 1000 == 0) {
      Report(progress, "kmeans++: " + std::to_string(k + 1) + "/" + std::to_string(K) + " centres");
    }
  }
  return centres;
}

// Centre update of a Lloyd step: exact integer sums per cluster, per thread,
// then reduced; an empty cluster is re-seeded with a random descriptor.
// Returns the number of empty clusters.
int UpdateCentres(const DescriptorMatrix& data, const std::vector<int32_t>& assignment, int threads,
                  std::mt19937_64* rng, FloatDescriptorMatrix* centres) {
  const int64_t N = data.rows();
  const int K = static_cast<int>(centres->rows());
  std::vector<std::vector<int64_t>> sums(threads);
  std::vector<std::vector<int64_t>> counts(threads);
  ParallelFor(0, N, threads, [&](int64_t begin, int64_t end, int t) {
    sums[t].assign(static_cast<size_t>(K) * kDescriptorDim, 0);
    counts[t].assign(K, 0);
    for (int64_t i = begin; i < end; ++i) {
      int64_t* s = sums[t].data() + static_cast<int64_t>(assignment[i]) * kDescriptorDim;
      const uint8_t* d = data.row(i).data();
      for (int k = 0; k < kDescriptorDim; ++k) s[k] += d[k];
      ++counts[t][assignment[i]];
    }
  });
  int empty = 0;
  for (int c = 0; c < K; ++c) {
    int64_t count = 0;
    for (int t = 0; t < threads; ++t) count += counts[t].empty() ? 0 : counts[t][c];
    if (count == 0) {
      ++empty;
      (*centres).row(c) = data.row(RandomIndex(rng, N)).cast<float>();
      continue;
    }
    for (int k = 0; k < kDescriptorDim; ++k) {
      int64_t s = 0;
      for (int t = 0; t < threads; ++t) {
        if (!sums[t].empty()) s += sums[t][static_cast<int64_t>(c) * kDescriptorDim + k];
      }
      (*centres)(c, k) = static_cast<float>(static_cast<double>(s) / count);
    }
  }
  return empty;
}

}  // namespace

KMeansResult KMeans(const DescriptorMatrix& data, const TrainVocabularyOptions& options,
                    const Progress& progress) {
  options.Check();
  const int64_t N = data.rows();
  const int K = options.size;
  if (K > N) {
    throw InputError("vocabulary.size = " + std::to_string(K) +
                     " is larger than the number of training descriptors (" + std::to_string(N) +
                     ")");
  }
  const int threads = ResolveNumThreads(options.threads);
  std::mt19937_64 rng(options.seed);
  KMeansResult result;
  result.centres = InitialCentres(data, options, threads, &rng, progress);

  // ---- Lloyd iterations
  std::vector<int32_t> assignment(N, -1);
  std::vector<float> dist2;
  for (int it = 0; it < options.iterations; ++it) {
    const WordAssigner assigner(
        result.centres,
        TrainingAssignerOptions(options, options.seed + 1 + static_cast<uint64_t>(it), threads));
    std::vector<int32_t> next = assigner.Assign(data, &dist2);
    int64_t changed = 0;
    for (int64_t i = 0; i < N; ++i) changed += next[i] != assignment[i];
    assignment.swap(next);
    double mse = 0;
    for (float d : dist2) mse += d;
    mse /= static_cast<double>(N);
    result.iterations_run = it + 1;
    result.mean_squared_error = mse;
    if (changed == 0) {
      Report(progress,
             "iteration " + std::to_string(it + 1) + ": converged, mse " + std::to_string(mse));
      break;
    }
    const int empty = UpdateCentres(data, assignment, threads, &rng, &result.centres);
    Report(progress, "iteration " + std::to_string(it + 1) + "/" +
                         std::to_string(options.iterations) + ": " + std::to_string(changed) +
                         " assignments changed, mse " + std::to_string(mse) + ", " +
                         std::to_string(empty) + " empty clusters re-seeded");
  }
  // Final assignment to the final centres (counts and error match them).
  const WordAssigner assigner(result.centres,
                              TrainingAssignerOptions(options, options.seed, threads));
  result.assignment = assigner.Assign(data, &dist2);
  double mse = 0;
  for (float d : dist2) mse += d;
  result.mean_squared_error = mse / static_cast<double>(N);
  result.counts.assign(K, 0);
  for (int32_t a : result.assignment) ++result.counts[a];
  return result;
}

VocabularyTree RoundedTree(VocabularyTree tree) {
  for (FloatDescriptorMatrix& c : tree.centres)
    c = c.unaryExpr([](float v) { return static_cast<float>(RoundCentre(v)); }).eval();
  return tree;
}

VocabularyTree BuildVocabularyTree(const FloatDescriptorMatrix& words, int branching, int levels,
                                   uint64_t seed) {
  if (branching < 2) throw std::invalid_argument("vocabulary.tree_branching must be >= 2");
  if (levels < 1) throw std::invalid_argument("vocabulary.tree_levels must be >= 1");
  const int64_t K = words.rows();
  VocabularyTree tree;
  tree.branching = branching;
  tree.fine_to_coarse.resize(K, levels);
  std::mt19937_64 rng(seed ^ 0x7EE7EEULL);
  struct Group {
    int64_t id;
    std::vector<int32_t> members;
  };
  std::vector<Group> groups(1);
  groups[0].id = 0;
  groups[0].members.resize(K);
  std::iota(groups[0].members.begin(), groups[0].members.end(), 0);
  for (int level = 1; level <= levels; ++level) {
    const int64_t nodes = TreeLevelNodes(branching, level);
    FloatDescriptorMatrix centres = FloatDescriptorMatrix::Zero(nodes, kDescriptorDim);
    std::vector<int32_t> num_words(nodes, 0);
    std::vector<Group> next;
    for (const Group& group : groups) {
      const std::vector<int> labels = ClusterCentres(words, group.members, branching, &rng);
      std::vector<Group> children(branching);
      for (int c = 0; c < branching; ++c) children[c].id = group.id * branching + c;
      for (size_t i = 0; i < group.members.size(); ++i) {
        children[labels[i]].members.push_back(group.members[i]);
      }
      for (Group& child : children) {
        if (child.members.empty()) continue;
        Eigen::RowVectorXd sum = Eigen::RowVectorXd::Zero(kDescriptorDim);
        for (int32_t w : child.members) {
          sum += words.row(w).cast<double>();
          tree.fine_to_coarse(w, level - 1) = static_cast<int32_t>(child.id);
        }
        centres.row(child.id) = (sum / static_cast<double>(child.members.size())).cast<float>();
        num_words[child.id] = static_cast<int32_t>(child.members.size());
        next.push_back(std::move(child));
      }
    }
    tree.centres.push_back(std::move(centres));
    tree.num_words.push_back(std::move(num_words));
    groups = std::move(next);
  }
  return tree;
}

Vocabulary TrainVocabulary(const DescriptorMatrix& training, const TrainVocabularyOptions& options,
                           const Progress& progress) {
  KMeansResult kmeans = KMeans(training, options, progress);
  Vocabulary vocabulary;
  vocabulary.words = std::move(kmeans.centres);
  vocabulary.training_count = std::move(kmeans.counts);
  vocabulary.iterations_run = kmeans.iterations_run;
  vocabulary.mean_squared_error = kmeans.mean_squared_error;
  vocabulary.options = options;
  const int branching = options.tree_branching > 0
                            ? options.tree_branching
                            : AutoTreeBranching(options.size, options.tree_levels);
  const int tree_levels =
      options.tree_levels > 0 ? options.tree_levels : AutoTreeLevels(options.size, branching);
  vocabulary.options.tree_branching = branching;
  vocabulary.options.tree_levels = tree_levels;
  vocabulary.tree = BuildVocabularyTree(vocabulary.words, branching, tree_levels, options.seed);
  vocabulary.id = VocabularyId(vocabulary.words);
  Report(progress, "vocabulary tree: " + std::to_string(tree_levels) + " levels, branching " +
                       std::to_string(branching));
  return vocabulary;
}

}  // namespace hybridmap
