// Active Search (Sattler, Leibe, Kobbelt, "Efficient & Effective Prioritized
// Matching for Large-Scale Image-Based Localization", TPAMI 2017, Sec. 3-6):
// VPS 2D-to-3D matching plus 3D-to-2D matching of the 3D neighbours of every
// 2D-to-3D match, with visibility filtering, against the full points of a map
// (every point of an uncompressed map, method `none`).
//
// Per query:
//   1. 2D-to-3D (VPS, vps_matcher.h, shared code): a feature's search cost is
//      the number of full points in its fine word; two nearest points by
//      linear search, ratio test tau = 0.7 (localization.ratio_test); a point
//      keeps its closest feature.
//   2. Active Search: every new 2D-to-3D match (f, p) proposes the N_3D = 200
//      nearest full points of p in 3D (exact kd-tree, KdTree3D) as 3D-to-2D
//      candidates. Point filter (Sec. 5): a candidate p' is dropped if it
//      shares no visibility node (database image, or camera set) with p.
//      Points already matched or already proposed are not proposed again.
//   3. 3D-to-2D: a candidate's descriptor is compared with the query features
//      whose word shares its node on the coarse level l of the vocabulary tree
//      (l = 2 when the query has < 5,000 features, else 3; clamped to the
//      tree's depth); two nearest features by linear search; match if
//      d1 < 0.6 d2. It never replaces a 2D-to-3D match; it replaces an earlier
//      3D-to-2D match of the same feature only if closer. A later 2D-to-3D
//      match of a feature or point supersedes a 3D-to-2D one.
//   4. Prioritisation (Sec. 4): query features and candidates are ordered by
//      search cost (descriptor comparisons: points in the fine word for a
//      feature, features in the coarse node for a point; ties in insertion
//      order). Strategies: `combined` (one queue), `direct` (a match's
//      candidates are all evaluated before 2D-to-3D search resumes),
//      `afterwards` (3D-to-2D search only after every feature was considered,
//      candidates of all 2D-to-3D matches). Search stops at N_t = 100 matches
//      (both directions).
//   5. RANSAC pre-filter (Sec. 5): only the matches in the largest connected
//      component of the matches' visibility subgraph are kept.
// Camera sets (Sec. 5): every database image c with those of its k = 10
// nearest images (camera centres) whose viewing directions differ from c's by
// at most 60 degrees; the sets are reduced by greedy set cover; a point's
// visibility nodes are the selected sets holding one of its images.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hybridmap/compression/map_file.h"
#include "hybridmap/estimators/absolute_pose.h"
#include "hybridmap/estimators/query_camera.h"
#include "hybridmap/localization/vps_matcher.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

struct ActiveSearchOptions {
  // Prioritisation: "combined" (the paper's default), "direct" or "afterwards".
  std::string strategy = "combined";
  // N_3D: 3D neighbours proposed per 2D-to-3D match (0: VPS only).
  int num_neighbors = 200;
  // Ratio test of 3D-to-2D matching (0.6, Sec. 4 "Technical details").
  double ratio_test = 0.6;
  // Coarse level for 3D-to-2D matching: `level_small` if the query has fewer
  // than `level_feature_threshold` features, else `level_large`.
  int level_small = 2;
  int level_large = 3;
  int level_feature_threshold = 5000;
  // Visibility filtering (Sec. 5).
  bool point_filter = true;
  bool ransac_prefilter = true;
  bool camera_sets = true;
  // k nearest images (by camera centre) clustered with each image.
  int camera_set_k = 10;
  // Maximum angle between the viewing directions of a camera set, degrees.
  double camera_set_max_angle_deg = 60.0;

  void Check() const;  // throws std::invalid_argument naming the field
};

// Exact k-nearest-neighbour search over 3D points (a small static kd-tree).
class KdTree3D {
 public:
  explicit KdTree3D(std::vector<Eigen::Vector3d> points);
  // Indices of the k nearest points of `query` (excluding index `exclude`,
  // -1: none), ascending distance, ties by index. Thread-safe.
  std::vector<int32_t> Nearest(const Eigen::Vector3d& query, int k, int32_t exclude = -1) const;
  size_t size() const { return points_.size(); }

 private:
  struct Node {
    int32_t begin, end;  // range of order_
    int32_t left = -1, right = -1;
    int axis = -1;  // -1: leaf
    double split = 0.0;
  };
  int32_t Build(int32_t begin, int32_t end);
  std::vector<Eigen::Vector3d> points_;
  std::vector<int32_t> order_;
  std::vector<Node> nodes_;
};

// Combined priority queue of 2D-to-3D (feature) and 3D-to-2D (point) search
// steps, ascending cost, ties in insertion order.
class SearchQueue {
 public:
  struct Item {
    int64_t cost = 0;
    int64_t sequence = 0;
    bool is_point = false;  // false: query feature (2D-to-3D)
    int32_t index = -1;     // feature or point index
  };
  void Push(int64_t cost, bool is_point, int32_t index);
  bool Empty() const { return heap_.empty(); }
  size_t Size() const { return heap_.size(); }
  Item Pop();  // throws std::logic_error when empty

 private:
  std::vector<Item> heap_;
  int64_t next_sequence_ = 0;
};

// Coarse vocabulary level used for a query with `num_features` features,
// clamped to [1, num_tree_levels].
int CoarseLevelFor(int64_t num_features, const ActiveSearchOptions& options, int num_tree_levels);

// Camera sets: sets[s] = sorted images of the s-th selected set (greedy set
// cover order). centres / viewing directions per database image.
std::vector<std::vector<int32_t>> BuildCameraSets(const std::vector<Eigen::Vector3d>& centres,
                                                  const std::vector<Eigen::Vector3d>& directions,
                                                  int k, double max_angle_deg);
// Camera centres and viewing directions (world frame) of a map's images.
void ImageCentresAndDirections(const MapImages& images, std::vector<Eigen::Vector3d>* centres,
                               std::vector<Eigen::Vector3d>* directions);

// Visibility nodes per point in CSR form (sorted ranges).
struct VisibilityGraph {
  std::vector<int64_t> offsets = {0};
  std::vector<int32_t> nodes;
  int32_t num_nodes = 0;
  int64_t NumPoints() const { return static_cast<int64_t>(offsets.size()) - 1; }
  // Point filter: true if points a and b share a node.
  bool Share(int32_t a, int32_t b) const;
};
// Nodes = images (sets empty) or the camera sets holding the point's images.
VisibilityGraph BuildVisibilityGraph(const std::vector<int64_t>& image_offsets,
                                     const std::vector<int32_t>& image_index, int32_t num_images,
                                     const std::vector<std::vector<int32_t>>& camera_sets);

// RANSAC pre-filter: for the points of a match list, the mask of the matches
// in the largest connected component (most matches; ties: the component of
// the earliest match) of the subgraph of `graph` they induce.
std::vector<char> LargestVisibilityComponent(const VisibilityGraph& graph,
                                             const std::vector<int32_t>& points);

struct ActiveSearchMatch {
  int32_t feature = -1;
  int32_t point = -1;
  float distance = 0.f;
  bool is_2d3d = true;  // false: found by 3D-to-2D search
};

struct ActiveSearchResult {
  std::vector<ActiveSearchMatch> matches;  // after the pre-filter, ordered by feature
  int64_t num_2d3d = 0, num_3d2d = 0;      // before the pre-filter
  int64_t num_prefiltered = 0;             // removed by the pre-filter
  int64_t num_candidates = 0;              // 3D-to-2D candidates evaluated
  int64_t num_filtered_candidates = 0;     // dropped by the point filter
  int64_t num_distance_computations = 0;
  int level = 0;
  bool stopped_at_limit = false;  // N_t ended the search while the queues held items
};

class ActiveSearchMatcher {
 public:
  // Keeps references to map, matcher and tree (must outlive it). Throws
  // std::invalid_argument for bad options or a tree that does not cover the
  // map's words.
  ActiveSearchMatcher(const HybridMap& map, const VPSMatcher& matcher, const VocabularyTree& tree,
                      const ActiveSearchOptions& options);
  // `descriptors`: num_features x 128 uint8; words: fine words. Thread-safe.
  ActiveSearchResult Match(const uint8_t* descriptors, const std::vector<int32_t>& words,
                           const VPSOptions& vps) const;
  const VisibilityGraph& visibility() const { return visibility_; }
  size_t num_camera_sets() const { return num_camera_sets_; }

 private:
  const HybridMap& map_;
  const VPSMatcher& matcher_;
  const VocabularyTree& tree_;
  ActiveSearchOptions options_;
  KdTree3D kdtree_;
  VisibilityGraph visibility_;
  size_t num_camera_sets_ = 0;
};

// Pose from Active Search matches: P3P (known focal) or the 6-point DLT
// (guessed focal; focal and pose from the RQ decomposition), uniform RANSAC
// sampling, refinement (pose, plus focal for DLT) and a recount.
AbsolutePoseResult EstimateAbsolutePoseActiveSearch(const AbsolutePoseOptions& options,
                                                    const std::vector<Eigen::Vector2d>& points2D,
                                                    const std::vector<Eigen::Vector3d>& points3D,
                                                    const QueryCamera& camera, bool focal_known);

}  // namespace hybridmap
