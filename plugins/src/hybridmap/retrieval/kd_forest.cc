#include "hybridmap/retrieval/kd_forest.h"

#include <algorithm>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>

namespace hybridmap {
namespace {

constexpr int kSampleMean = 100;  // points used to estimate mean/variance
constexpr int kRandomDims = 5;    // split among this many top-variance dims

}  // namespace

float SquaredDistance(const float* a, const float* b, int dim) {
  float acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int i = 0;
  for (; i + 8 <= dim; i += 8) {
    for (int j = 0; j < 8; ++j) {
      const float d = a[i + j] - b[i + j];
      acc[j] += d * d;
    }
  }
  float sum = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
  for (; i < dim; ++i) {
    const float d = a[i] - b[i];
    sum += d * d;
  }
  return sum;
}

float SquaredDistanceBounded(const float* a, const float* b, int dim, float bound) {
  float sum = 0;
  int i = 0;
  for (; i + 16 <= dim; i += 16) {
    sum += SquaredDistance(a + i, b + i, 16);
    if (sum > bound) return sum;
  }
  if (i < dim) sum += SquaredDistance(a + i, b + i, dim - i);
  return sum;
}

void KdForestOptions::Check() const {
  if (trees < 1) {
    throw std::invalid_argument("KdForestOptions.trees must be >= 1, got " + std::to_string(trees));
  }
  if (leaf_size < 1) {
    throw std::invalid_argument("KdForestOptions.leaf_size must be >= 1, got " +
                                std::to_string(leaf_size));
  }
}

KdForest::KdForest(const float* points, int64_t n, int dim, const KdForestOptions& options)
    : num_points_(n), dim_(dim) {
  options.Check();
  leaf_size_ = options.leaf_size;
  if (n < 1 || n > std::numeric_limits<int32_t>::max() / 2) {
    throw std::invalid_argument("KdForest: number of points must be in [1, 2^30), got " +
                                std::to_string(n));
  }
  if (dim < 1) throw std::invalid_argument("KdForest: dim must be >= 1");
  points_.assign(points, points + n * dim);
  nodes_.reserve(static_cast<size_t>(options.trees) * (2 * n));
  std::vector<int32_t> indices(n);
  std::vector<float> mean(dim), var(dim);
  std::mt19937_64 seeder(options.seed);
  for (int t = 0; t < options.trees; ++t) {
    std::iota(indices.begin(), indices.end(), 0);
    uint64_t rng_state = seeder();
    std::mt19937_64 shuffle_rng(rng_state);
    // Fisher-Yates with our own index draw (portable across standard libraries).
    for (int64_t i = n - 1; i > 0; --i) {
      const int64_t j = static_cast<int64_t>(shuffle_rng() % static_cast<uint64_t>(i + 1));
      std::swap(indices[i], indices[j]);
    }
    rng_state = shuffle_rng();
    roots_.push_back(Build(indices.data(), static_cast<int32_t>(n), &rng_state, &mean, &var));
  }
}

int32_t KdForest::Build(int32_t* indices, int32_t count, uint64_t* rng_state,
                        std::vector<float>* mean, std::vector<float>* var) {
  const int32_t id = static_cast<int32_t>(nodes_.size());
  if (count <= leaf_size_) {
    nodes_.push_back(Node{-1, count, static_cast<int32_t>(leaf_points_.size()), 0.f});
    leaf_points_.insert(leaf_points_.end(), indices, indices + count);
    return id;
  }
  nodes_.push_back(Node{-1, -1, -1, 0.f});

  // Mean and variance on a sample (the indices were shuffled at the root).
  const int sample = std::min<int32_t>(count, kSampleMean + 1);
  std::fill(mean->begin(), mean->end(), 0.f);
  std::fill(var->begin(), var->end(), 0.f);
  for (int s = 0; s < sample; ++s) {
    const float* p = point(indices[s]);
    for (int d = 0; d < dim_; ++d) (*mean)[d] += p[d];
  }
  for (int d = 0; d < dim_; ++d) (*mean)[d] /= static_cast<float>(sample);
  for (int s = 0; s < sample; ++s) {
    const float* p = point(indices[s]);
    for (int d = 0; d < dim_; ++d) {
      const float diff = p[d] - (*mean)[d];
      (*var)[d] += diff * diff;
    }
  }
  // Top-variance dimensions, ties broken by index (deterministic).
  const int num_top = std::min(kRandomDims, dim_);
  std::vector<int> dims(dim_);
  std::iota(dims.begin(), dims.end(), 0);
  std::partial_sort(dims.begin(), dims.begin() + num_top, dims.end(), [&](int a, int b) {
    return (*var)[a] > (*var)[b] || ((*var)[a] == (*var)[b] && a < b);
  });
  // splitmix64 step for the choice.
  uint64_t z = (*rng_state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  z ^= z >> 31;
  const int split_dim = dims[z % static_cast<uint64_t>(num_top)];
  float split_value = (*mean)[split_dim];

  int32_t* middle = std::partition(indices, indices + count,
                                   [&](int32_t i) { return point(i)[split_dim] < split_value; });
  int32_t num_left = static_cast<int32_t>(middle - indices);
  if (num_left == 0 || num_left == count) {
    // Degenerate split (duplicates / outliers): split at the median instead.
    num_left = count / 2;
    std::nth_element(indices, indices + num_left, indices + count, [&](int32_t a, int32_t b) {
      return point(a)[split_dim] < point(b)[split_dim];
    });
    split_value = point(indices[num_left])[split_dim];
  }
  const int32_t left = Build(indices, num_left, rng_state, mean, var);
  const int32_t right = Build(indices + num_left, count - num_left, rng_state, mean, var);
  nodes_[id] = Node{left, right, split_dim, split_value};
  return id;
}

void KdForest::StartSearch(Scratch* scratch) const {
  if (scratch->visited.size() != static_cast<size_t>(num_points_)) {
    scratch->visited.assign(num_points_, 0);
    scratch->stamp = 0;
  }
  if (++scratch->stamp == 0) {  // wrapped: reset marks
    std::fill(scratch->visited.begin(), scratch->visited.end(), 0);
    scratch->stamp = 1;
  }
  scratch->heap.clear();
}

int32_t KdForest::Nearest(const float* query, int checks, Scratch* scratch, float* dist2) const {
  int32_t best = -1;
  float best_dist = std::numeric_limits<float>::infinity();
  Search(query, checks, scratch, [&](const int32_t* points, int count) {
    for (int i = 0; i < count; ++i) {
      const float d = SquaredDistanceBounded(query, point(points[i]), dim_, best_dist);
      if (d < best_dist || best < 0) {
        best_dist = d;
        best = points[i];
      }
    }
    return best_dist;
  });
  if (dist2 != nullptr) *dist2 = best_dist;
  return best;
}

}  // namespace hybridmap
