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

#include <algorithm>
#include <cstdint>
#include <limits>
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
  // Per-thread search state (visited marks, the branch queue, a leaf buffer).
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
    std::vector<int32_t> fresh;
  };

  // Copies `n` points of `dim` floats (row-major). n >= 1, dim >= 1.
  KdForest(const float* points, int64_t n, int dim, const KdForestOptions& options);

  // Index of the (approximate) nearest point to `query` (dim floats), after
  // comparing at most max(1, checks) points; `dist2` (optional) receives its
  // squared L2 distance.
  int32_t Nearest(const float* query, int checks, Scratch* scratch, float* dist2 = nullptr) const;

  // The priority search behind Nearest() with the comparison left to the
  // caller: for each reached leaf, visit_leaf(const int32_t* points, int
  // count) receives its points not seen before in this search and returns an
  // upper bound of the squared distance of the best point so far (branches
  // whose lower bound exceeds it are pruned). Stops once `checks` points
  // were handed out (at least one leaf).
  template <typename LeafVisitor>
  void Search(const float* query, int checks, Scratch* scratch, LeafVisitor&& visit_leaf) const;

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
  // Clears the visited marks and the queue.
  void StartSearch(Scratch* scratch) const;
  // A functor (not a function pointer) so that the heap operations inline it.
  struct BranchGreater {
    bool operator()(const Scratch::Branch& a, const Scratch::Branch& b) const {
      return a.mindist > b.mindist;
    }
  };
  template <typename LeafVisitor>
  void SearchLevel(const float* query, int32_t node, float mindist, int checks, Scratch* scratch,
                   int* num_checked, float* bound, LeafVisitor& visit_leaf) const;

  int leaf_size_ = 1;
  std::vector<int32_t> leaf_points_;  // points of all leaves, leaf by leaf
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

// ---------------------------------------------------------------- templates

template <typename LeafVisitor>
void KdForest::Search(const float* query, int checks, Scratch* scratch,
                      LeafVisitor&& visit_leaf) const {
  checks = std::max(checks, 1);
  StartSearch(scratch);
  int num_checked = 0;
  float bound = std::numeric_limits<float>::infinity();
  for (int32_t root : roots_) {
    SearchLevel(query, root, 0.f, checks, scratch, &num_checked, &bound, visit_leaf);
  }
  while (!scratch->heap.empty() && num_checked < checks) {
    std::pop_heap(scratch->heap.begin(), scratch->heap.end(), BranchGreater());
    const Scratch::Branch branch = scratch->heap.back();
    scratch->heap.pop_back();
    SearchLevel(query, branch.node, branch.mindist, checks, scratch, &num_checked, &bound,
                visit_leaf);
  }
}

template <typename LeafVisitor>
void KdForest::SearchLevel(const float* query, int32_t node_id, float mindist, int checks,
                           Scratch* scratch, int* num_checked, float* bound,
                           LeafVisitor& visit_leaf) const {
  while (true) {
    if (mindist > *bound) return;
    const Node& node = nodes_[node_id];
    if (node.left < 0) {
      if (*num_checked >= checks) return;
      const int32_t* members = leaf_points_.data() + node.index;
      scratch->fresh.clear();
      for (int32_t m = 0; m < node.right; ++m) {
        const int32_t p = members[m];
        if (scratch->visited[p] == scratch->stamp) continue;
        scratch->visited[p] = scratch->stamp;
        scratch->fresh.push_back(p);
      }
      if (!scratch->fresh.empty()) {
        *num_checked += static_cast<int>(scratch->fresh.size());
        *bound = visit_leaf(scratch->fresh.data(), static_cast<int>(scratch->fresh.size()));
      }
      return;
    }
    const float diff = query[node.index] - node.value;
    const int32_t first = diff < 0 ? node.left : node.right;
    const int32_t other = diff < 0 ? node.right : node.left;
    const float other_dist = mindist + diff * diff;
    if (other_dist < *bound) {
      scratch->heap.push_back(Scratch::Branch{other_dist, other});
      std::push_heap(scratch->heap.begin(), scratch->heap.end(), BranchGreater());
    }
    node_id = first;
  }
}

}  // namespace hybridmap
