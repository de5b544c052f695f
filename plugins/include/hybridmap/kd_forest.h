// Randomized kd-tree forest for approximate nearest-neighbour search
// (Silpa-Anan & Hartley 2008; the algorithm of FLANN's KDTreeIndex, Muja &
// Lowe 2009, with the same `trees` and `checks` parameters).
//
// Why not FLANN itself: Debian's FLANN 1.9.2 shuffles the points with
// std::random_device while building its trees, so two builds over the same
// vocabulary give different trees and different approximate neighbours.
// The workflow needs reproducible outputs for a seed (k-means training and
// word assignment), so this is a small, deterministic re-implementation:
//
// Build: each tree recursively splits its points at the mean of a randomly
// chosen dimension among the 5 of highest variance (estimated on up to 100
// points) until at most `leaf_size` points remain (FLANN: 1; small buckets
// make each visited leaf cheaper, the count of compared points is what
// `checks` limits either way). Randomness comes from a seeded
// std::mt19937_64 only.
// Search: one priority queue over all trees ordered by the lower bound of the
// squared distance to the unexplored branch; stops after `checks` distinct
// points were compared (at least one). checks >= number of points gives the
// exact nearest neighbour.
//
// A built forest is immutable; Nearest() is const and thread-safe when each
// thread uses its own Scratch.
#pragma once

#include <cstdint>
#include <vector>

namespace hybridmap {

struct KdForestOptions {
  // Number of randomized trees (FLANN `trees`).
  int trees = 8;
  // Seed of the split-dimension choice and of the point shuffles.
  uint64_t seed = 0;
  // Maximum points per leaf.
  int leaf_size = 8;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

class KdForest {
 public:
  // Per-thread search state (visited marks and the branch queue).
  class Scratch {
   private:
    friend class KdForest;
    struct Branch {
      float mindist;
      int32_t node;
    };
    std::vector<uint32_t> visited;
    uint32_t stamp = 0;
    std::vector<Branch> heap;
  };

  // Copies `n` points of `dim` floats (row-major). n >= 1, dim >= 1.
  KdForest(const float* points, int64_t n, int dim, const KdForestOptions& options);

  // Index of the (approximate) nearest point to `query` (dim floats), after
  // comparing at most max(1, checks) points; `dist2` (optional) receives its
  // squared L2 distance.
  int32_t Nearest(const float* query, int checks, Scratch* scratch,
                  float* dist2 = nullptr) const;

  int64_t size() const { return num_points_; }
  int dim() const { return dim_; }
  const float* point(int64_t i) const { return points_.data() + i * dim_; }

 private:
  struct Node {
    int32_t left;   // -1 for a leaf
    int32_t right;  // leaf: number of points
    int32_t index;  // split dimension, or the first entry in leaf_points_
    float value;    // split value
  };
  int32_t Build(int32_t* indices, int32_t count, uint64_t* rng_state, std::vector<float>* mean,
                std::vector<float>* var);

  int leaf_size_ = 1;
  std::vector<int32_t> leaf_points_;  // points of all leaves, leaf by leaf
  void SearchLevel(const float* query, int32_t node, float mindist, int checks,
                   Scratch* scratch, int* num_checked, int32_t* best, float* best_dist) const;

  int64_t num_points_ = 0;
  int dim_ = 0;
  std::vector<float> points_;
  std::vector<Node> nodes_;
  std::vector<int32_t> roots_;
};

// Squared L2 distance of two float vectors (vectorizable).
float SquaredDistance(const float* a, const float* b, int dim);
// The same, abandoned once a partial sum (blocks of 16 entries) exceeds
// `bound`: the result is exact if <= bound, else some value > bound.
float SquaredDistanceBounded(const float* a, const float* b, int dim, float bound);

}  // namespace hybridmap
