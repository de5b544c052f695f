#include "hybridmap/vocabulary.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>

#include "hybridmap/io/hdf5.h"
#include "hybridmap/io/scene_io.h"
#include "hybridmap/io/vocabulary_io.h"
#include "hybridmap/kd_forest.h"
#include "hybridmap/util/errors.h"
#include "hybridmap/util/threading.h"
#include "hybridmap/word_assigner.h"

namespace hybridmap {
namespace {

double Uniform01(std::mt19937_64* rng) { return ((*rng)() >> 11) * (1.0 / 9007199254740992.0); }

int64_t RandomIndex(std::mt19937_64* rng, int64_t n) {
  return static_cast<int64_t>((*rng)() % static_cast<uint64_t>(n));
}

float DistanceToFloat(const uint8_t* d, const float* c) {
  float q[kDescriptorDim];
  for (int k = 0; k < kDescriptorDim; ++k) q[k] = d[k];
  return SquaredDistance(q, c, kDescriptorDim);
}

int64_t Power(int base, int exp) {
  int64_t r = 1;
  for (int i = 0; i < exp; ++i) r *= base;
  return r;
}

// Exact k-means of a few float points (tree nodes): k-means++ init, then
// Lloyd until stable. Returns a label in [0, k) per point.
std::vector<int> ClusterCentres(const FloatDescriptorMatrix& words,
                                const std::vector<int32_t>& members, int k,
                                std::mt19937_64* rng) {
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
    double r = Uniform01(rng) * total;
    chosen = n - 1;
    for (int i = 0; i < n; ++i) {
      r -= d2[i];
      if (r < 0) {
        chosen = i;
        break;
      }
    }
  }
  for (int it = 0; it < 100; ++it) {
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      int best = 0;
      float best_d = std::numeric_limits<float>::infinity();
      for (int c = 0; c < k; ++c) {
        const float d = SquaredDistance(point(i), centres.row(c).data(), kDescriptorDim);
        if (d < best_d) {
          best_d = d;
          best = c;
        }
      }
      if (it == 0 || labels[i] != best) changed = true;
      labels[i] = best;
    }
    if (!changed) break;
    Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(k, kDescriptorDim);
    std::vector<int> counts(k, 0);
    for (int i = 0; i < n; ++i) {
      sums.row(labels[i]) += words.row(members[i]).cast<double>();
      ++counts[labels[i]];
    }
    for (int c = 0; c < k; ++c) {
      if (counts[c] > 0) centres.row(c) = (sums.row(c) / counts[c]).cast<float>();
    }
  }
  return labels;
}

}  // namespace

void TrainVocabularyOptions::Check() const {
  auto fail = [](const std::string& field, const std::string& what) {
    throw std::invalid_argument("vocabulary." + field + " " + what);
  };
  if (size < 1) fail("size", "must be >= 1, got " + std::to_string(size));
  if (max_training_descriptors < 1) {
    fail("max_training_descriptors", "must be >= 1, got " + std::to_string(max_training_descriptors));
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
  if (tree_branching < 2) fail("tree_branching", "must be >= 2, got " + std::to_string(tree_branching));
  if (tree_levels < 1) fail("tree_levels", "must be >= 1, got " + std::to_string(tree_levels));
  if (Power(tree_branching, tree_levels) > 1000000) {
    fail("tree_levels", "gives tree_branching^tree_levels > 1e6 nodes on the last level");
  }
}

std::string VocabularyId(const FloatDescriptorMatrix& words) {
  // FNV-1a 64 (offset basis 14695981039346656037, prime 1099511628211) over
  // the centres as stored in vocabulary.h5: uint8, row-major, each value
  // rounded by RoundCentre (io/vocabulary_io.h). Unrounded and rounded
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
  if (static_cast<int64_t>(training_count.size()) != K) fail("words/num_training_descriptors has wrong length");
  const int L = tree.num_levels();
  if (tree.branching < 2) fail("tree_branching must be >= 2");
  if (tree.fine_to_coarse.rows() != K || tree.fine_to_coarse.cols() != L) {
    fail("tree/fine_to_coarse must have shape [num_words, tree_levels]");
  }
  for (int l = 1; l <= L; ++l) {
    const int64_t nodes = Power(tree.branching, l);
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
  result.centres.resize(K, kDescriptorDim);

  // ---- initialisation
  if (options.init == "random") {
    std::vector<int64_t> indices(N);
    std::iota(indices.begin(), indices.end(), 0);
    for (int k = 0; k < K; ++k) {
      const int64_t j = k + RandomIndex(&rng, N - k);
      std::swap(indices[k], indices[j]);
      result.centres.row(k) = data.row(indices[k]).cast<float>();
    }
  } else {  // kmeans++
    std::vector<float> d2(N, std::numeric_limits<float>::infinity());
    int64_t chosen = RandomIndex(&rng, N);
    for (int k = 0; k < K; ++k) {
      result.centres.row(k) = data.row(chosen).cast<float>();
      const float* centre = result.centres.row(k).data();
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
        chosen = RandomIndex(&rng, N);
        continue;
      }
      double r = Uniform01(&rng) * total;
      chosen = N - 1;
      for (int64_t i = 0; i < N; ++i) {
        r -= d2[i];
        if (r < 0) {
          chosen = i;
          break;
        }
      }
      if (k > 0 && (k + 1) % 1000 == 0) {
        Report(progress, "kmeans++: " + std::to_string(k + 1) + "/" + std::to_string(K) + " centres");
      }
    }
  }

  // ---- Lloyd iterations
  std::vector<int32_t> assignment(N, -1);
  std::vector<float> dist2;
  for (int it = 0; it < options.iterations; ++it) {
    WordAssignerOptions assigner_options;
    assigner_options.trees = options.trees;
    assigner_options.checks = options.training_checks;
    assigner_options.seed = options.seed + 1 + static_cast<uint64_t>(it);
    assigner_options.threads = threads;
    const WordAssigner assigner(result.centres, assigner_options);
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
      Report(progress, "iteration " + std::to_string(it + 1) + ": converged, mse " +
                           std::to_string(mse));
      break;
    }
    // Exact integer sums per cluster, per thread, then reduced.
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
        result.centres.row(c) = data.row(RandomIndex(&rng, N)).cast<float>();
        continue;
      }
      for (int k = 0; k < kDescriptorDim; ++k) {
        int64_t s = 0;
        for (int t = 0; t < threads; ++t) {
          if (!sums[t].empty()) s += sums[t][static_cast<int64_t>(c) * kDescriptorDim + k];
        }
        result.centres(c, k) = static_cast<float>(static_cast<double>(s) / count);
      }
    }
    Report(progress, "iteration " + std::to_string(it + 1) + "/" +
                         std::to_string(options.iterations) + ": " + std::to_string(changed) +
                         " assignments changed, mse " + std::to_string(mse) + ", " +
                         std::to_string(empty) + " empty clusters re-seeded");
  }
  // Final assignment to the final centres (counts and error match them).
  {
    WordAssignerOptions assigner_options;
    assigner_options.trees = options.trees;
    assigner_options.checks = options.training_checks;
    assigner_options.seed = options.seed;
    assigner_options.threads = threads;
    const WordAssigner assigner(result.centres, assigner_options);
    result.assignment = assigner.Assign(data, &dist2);
    double mse = 0;
    for (float d : dist2) mse += d;
    result.mean_squared_error = mse / static_cast<double>(N);
    result.counts.assign(K, 0);
    for (int32_t a : result.assignment) ++result.counts[a];
  }
  return result;
}

VocabularyTree BuildVocabularyTree(const FloatDescriptorMatrix& words, int branching,
                                   int levels, uint64_t seed) {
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
    const int64_t nodes = Power(branching, level);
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

Vocabulary TrainVocabulary(const DescriptorMatrix& training,
                           const TrainVocabularyOptions& options, const Progress& progress) {
  KMeansResult kmeans = KMeans(training, options, progress);
  Vocabulary vocabulary;
  vocabulary.words = std::move(kmeans.centres);
  vocabulary.training_count = std::move(kmeans.counts);
  vocabulary.iterations_run = kmeans.iterations_run;
  vocabulary.mean_squared_error = kmeans.mean_squared_error;
  vocabulary.options = options;
  vocabulary.tree = BuildVocabularyTree(vocabulary.words, options.tree_branching,
                                        options.tree_levels, options.seed);
  vocabulary.id = VocabularyId(vocabulary.words);
  Report(progress, "vocabulary tree: " + std::to_string(options.tree_levels) +
                       " levels, branching " + std::to_string(options.tree_branching));
  return vocabulary;
}

DescriptorMatrix SampleTrainingDescriptors(const std::vector<std::string>& scene_paths,
                                           int64_t max_descriptors, uint64_t seed,
                                           std::vector<int64_t>* per_scene,
                                           std::vector<std::string>* scene_names,
                                           const Progress& progress) {
  if (scene_paths.empty()) throw std::invalid_argument("no input scenes given");
  if (max_descriptors < 1) throw std::invalid_argument("vocabulary.max_training_descriptors must be >= 1");
  // Pass 1: counts (checks format and descriptor shape without loading).
  std::vector<int64_t> counts;
  for (const std::string& path : scene_paths) {
    const h5::File file = h5::File::Open(path);
    file.RequireFormatVersion(kSceneFormatVersion);
    const int64_t O = file.ReadIntAttribute("num_observations");
    file.RequireShape<uint8_t>("tracks/descriptor", {O, kDescriptorDim});
    counts.push_back(O);
  }
  const int64_t total = std::accumulate(counts.begin(), counts.end(), int64_t{0});
  if (total == 0) {
    std::string list;
    for (const std::string& p : scene_paths) list += (list.empty() ? "'" : ", '") + p + "'";
    throw InputError("no observation descriptors in " + list + ": the scenes are empty");
  }
  const int64_t M = std::min(total, max_descriptors);
  // Selection sampling (Knuth, Algorithm S): sorted, uniform, no replacement.
  std::vector<char> selected(static_cast<size_t>(total), M == total ? 1 : 0);
  if (M < total) {
    std::mt19937_64 rng(seed ^ 0x5A3D1EULL);
    int64_t needed = M;
    for (int64_t i = 0; i < total && needed > 0; ++i) {
      if (Uniform01(&rng) * static_cast<double>(total - i) < static_cast<double>(needed)) {
        selected[i] = 1;
        --needed;
      }
    }
  }
  DescriptorMatrix out(M, kDescriptorDim);
  if (per_scene != nullptr) per_scene->clear();
  if (scene_names != nullptr) scene_names->clear();
  int64_t global = 0, row = 0;
  for (size_t s = 0; s < scene_paths.size(); ++s) {
    std::string name;
    const SceneTracks tracks = ReadSceneDescriptors(scene_paths[s], &name);
    int64_t taken = 0;
    for (int64_t o = 0; o < counts[s]; ++o, ++global) {
      if (!selected[global]) continue;
      out.row(row++) = tracks.descriptor.row(o);
      ++taken;
    }
    if (per_scene != nullptr) per_scene->push_back(taken);
    if (scene_names != nullptr) scene_names->push_back(name.empty() ? scene_paths[s] : name);
    Report(progress, "sampled " + std::to_string(taken) + " of " + std::to_string(counts[s]) +
                         " descriptors from '" + scene_paths[s] + "'");
  }
  return out;
}

void RunTrainVocabulary(const std::vector<std::string>& scene_paths,
                        const std::string& output_path, const TrainVocabularyOptions& options,
                        const Progress& progress) {
  options.Check();
  std::vector<int64_t> per_scene;
  std::vector<std::string> names;
  const DescriptorMatrix training = SampleTrainingDescriptors(
      scene_paths, options.max_training_descriptors, options.seed, &per_scene, &names, progress);
  if (options.size > training.rows()) {
    std::string list;
    for (const std::string& p : scene_paths) list += (list.empty() ? "'" : ", '") + p + "'";
    throw InputError("vocabulary.size = " + std::to_string(options.size) +
                     " is larger than the number of training descriptors (" +
                     std::to_string(training.rows()) + " observations in " + list +
                     "); lower vocabulary.size or add scenes");
  }
  Report(progress, "training " + std::to_string(options.size) + " words on " +
                       std::to_string(training.rows()) + " descriptors");
  Vocabulary vocabulary = TrainVocabulary(training, options, progress);
  vocabulary.source_scenes = names;
  vocabulary.source_num_descriptors = per_scene;
  WriteVocabulary(output_path, vocabulary);
  Report(progress, "wrote " + output_path + " (id " + vocabulary.id + ")");
}

}  // namespace hybridmap
