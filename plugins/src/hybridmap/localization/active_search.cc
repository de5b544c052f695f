// Active Search; see hybridmap/localization/active_search.h.
#include "hybridmap/localization/active_search.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <unordered_set>

#include "hybridmap/ransac/ransac.h"
#include "hybridmap/ransac/sampler.h"
#include "hybridmap/ransac/support_measurer.h"
#include "hybridmap/solvers/p6p_dlt.h"

namespace hybridmap {

void ActiveSearchOptions::Check() const {
  auto fail = [](const std::string& m) {
    throw std::invalid_argument("localization.active_search_" + m);
  };
  if (strategy != "combined" && strategy != "direct" && strategy != "afterwards")
    fail("strategy must be combined, direct or afterwards, got '" + strategy + "'");
  if (num_neighbors < 0) fail("num_neighbors must be >= 0, got " + std::to_string(num_neighbors));
  if (!(ratio_test > 0.0 && ratio_test <= 1.0))
    fail("ratio_test must be in (0, 1], got " + std::to_string(ratio_test));
  if (level_small < 1) fail("level_small must be >= 1, got " + std::to_string(level_small));
  if (level_large < 1) fail("level_large must be >= 1, got " + std::to_string(level_large));
  if (level_feature_threshold < 0)
    fail("level_feature_threshold must be >= 0, got " + std::to_string(level_feature_threshold));
  if (camera_set_k < 0) fail("camera_set_k must be >= 0, got " + std::to_string(camera_set_k));
  if (!(camera_set_max_angle_deg >= 0.0 && camera_set_max_angle_deg <= 180.0))
    fail("camera_set_max_angle must be in [0, 180], got " +
         std::to_string(camera_set_max_angle_deg));
}

// ---------------------------------------------------------------- KdTree3D

namespace {
constexpr int32_t kLeafSize = 8;
}

KdTree3D::KdTree3D(std::vector<Eigen::Vector3d> points) : points_(std::move(points)) {
  order_.resize(points_.size());
  std::iota(order_.begin(), order_.end(), 0);
  if (!points_.empty()) Build(0, static_cast<int32_t>(points_.size()));
}

int32_t KdTree3D::Build(int32_t begin, int32_t end) {
  const int32_t id = static_cast<int32_t>(nodes_.size());
  nodes_.push_back(Node{begin, end});
  if (end - begin <= kLeafSize) return id;
  Eigen::Vector3d lo = points_[order_[begin]], hi = lo;
  for (int32_t i = begin; i < end; ++i) {
    lo = lo.cwiseMin(points_[order_[i]]);
    hi = hi.cwiseMax(points_[order_[i]]);
  }
  int axis = 0;
  (hi - lo).maxCoeff(&axis);
  if (!(hi[axis] > lo[axis])) return id;  // all points equal: one leaf
  const int32_t mid = begin + (end - begin) / 2;
  std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                   [&](int32_t a, int32_t b) { return points_[a][axis] < points_[b][axis]; });
  const double split = points_[order_[mid]][axis];
  const int32_t left = Build(begin, mid);
  const int32_t right = Build(mid, end);
  nodes_[id].axis = axis;
  nodes_[id].split = split;
  nodes_[id].left = left;
  nodes_[id].right = right;
  return id;
}

std::vector<int32_t> KdTree3D::Nearest(const Eigen::Vector3d& query, int k, int32_t exclude) const {
  std::vector<int32_t> out;
  if (k <= 0 || nodes_.empty()) return out;
  using Entry = std::pair<double, int32_t>;  // (squared distance, index); max-heap
  std::vector<Entry> heap;
  heap.reserve(k + 1);
  auto offer = [&](int32_t i) {
    if (i == exclude) return;
    const Entry e((points_[i] - query).squaredNorm(), i);
    if (static_cast<int>(heap.size()) < k) {
      heap.push_back(e);
      std::push_heap(heap.begin(), heap.end());
    } else if (e < heap.front()) {
      std::pop_heap(heap.begin(), heap.end());
      heap.back() = e;
      std::push_heap(heap.begin(), heap.end());
    }
  };
  // Iterative depth-first search, near side first, far side pruned by the
  // distance to the splitting plane (ties explored: exact by (distance, index)).
  std::vector<std::pair<int32_t, double>> stack = {{0, 0.0}};
  while (!stack.empty()) {
    const auto [id, plane_sq] = stack.back();
    stack.pop_back();
    if (static_cast<int>(heap.size()) == k && plane_sq > heap.front().first) continue;
    const Node& node = nodes_[id];
    if (node.axis < 0) {
      for (int32_t i = node.begin; i < node.end; ++i) offer(order_[i]);
      continue;
    }
    const double diff = query[node.axis] - node.split;
    const int32_t near = diff < 0.0 ? node.left : node.right;
    const int32_t far = diff < 0.0 ? node.right : node.left;
    stack.push_back({far, std::max(plane_sq, diff * diff)});
    stack.push_back({near, plane_sq});
  }
  std::sort(heap.begin(), heap.end());
  out.reserve(heap.size());
  for (const Entry& e : heap) out.push_back(e.second);
  return out;
}

// ---------------------------------------------------------------- SearchQueue

namespace {
bool Later(const SearchQueue::Item& a, const SearchQueue::Item& b) {
  return a.cost != b.cost ? a.cost > b.cost : a.sequence > b.sequence;
}
}  // namespace

void SearchQueue::Push(int64_t cost, bool is_point, int32_t index) {
  heap_.push_back(Item{cost, next_sequence_++, is_point, index});
  std::push_heap(heap_.begin(), heap_.end(), Later);
}

SearchQueue::Item SearchQueue::Pop() {
  if (heap_.empty()) throw std::logic_error("SearchQueue::Pop on an empty queue");
  std::pop_heap(heap_.begin(), heap_.end(), Later);
  const Item item = heap_.back();
  heap_.pop_back();
  return item;
}

int CoarseLevelFor(int64_t num_features, const ActiveSearchOptions& options, int num_tree_levels) {
  const int level =
      num_features < options.level_feature_threshold ? options.level_small : options.level_large;
  return std::max(1, std::min(level, num_tree_levels));
}

// ---------------------------------------------------------------- camera sets

void ImageCentresAndDirections(const MapImages& images, std::vector<Eigen::Vector3d>* centres,
                               std::vector<Eigen::Vector3d>* directions) {
  const int64_t n = images.size();
  centres->resize(n);
  directions->resize(n);
  for (int64_t i = 0; i < n; ++i) {
    const Eigen::Quaterniond q(images.qvec(i, 0), images.qvec(i, 1), images.qvec(i, 2),
                               images.qvec(i, 3));
    const Eigen::Matrix3d R = q.normalized().toRotationMatrix();
    const Eigen::Vector3d t = images.tvec.row(i).transpose();
    (*centres)[i] = -R.transpose() * t;
    (*directions)[i] = R.row(2).transpose();  // principal axis in the world frame
  }
}

std::vector<std::vector<int32_t>> BuildCameraSets(const std::vector<Eigen::Vector3d>& centres,
                                                  const std::vector<Eigen::Vector3d>& directions,
                                                  int k, double max_angle_deg) {
  if (centres.size() != directions.size())
    throw std::invalid_argument("BuildCameraSets: sizes differ");
  const int32_t n = static_cast<int32_t>(centres.size());
  const double min_cos = std::cos(max_angle_deg * M_PI / 180.0);
  std::vector<std::vector<int32_t>> sim(n);
  std::vector<std::pair<double, int32_t>> dist;
  for (int32_t c = 0; c < n; ++c) {
    dist.clear();
    for (int32_t j = 0; j < n; ++j)
      if (j != c) dist.emplace_back((centres[j] - centres[c]).squaredNorm(), j);
    const size_t kk = std::min<size_t>(static_cast<size_t>(k), dist.size());
    std::partial_sort(dist.begin(), dist.begin() + kk, dist.end());
    sim[c].push_back(c);
    const Eigen::Vector3d dc = directions[c].normalized();
    for (size_t i = 0; i < kk; ++i) {
      const int32_t j = dist[i].second;
      if (dc.dot(directions[j].normalized()) >= min_cos - 1e-12) sim[c].push_back(j);
    }
    std::sort(sim[c].begin(), sim[c].end());
  }
  // Greedy set cover: the set with most uncovered cameras first (ties: lowest c).
  std::vector<char> covered(n, 0), used(n, 0);
  int32_t num_uncovered = n;
  std::vector<std::vector<int32_t>> selected;
  while (num_uncovered > 0) {
    int32_t best = -1, best_gain = 0;
    for (int32_t c = 0; c < n; ++c) {
      if (used[c]) continue;
      int32_t gain = 0;
      for (int32_t j : sim[c]) gain += covered[j] ? 0 : 1;
      if (gain > best_gain) {
        best_gain = gain;
        best = c;
      }
    }
    used[best] = 1;
    for (int32_t j : sim[best]) {
      if (!covered[j]) --num_uncovered;
      covered[j] = 1;
    }
    selected.push_back(sim[best]);
  }
  return selected;
}

bool VisibilityGraph::Share(int32_t a, int32_t b) const {
  int64_t i = offsets[a], ie = offsets[a + 1], j = offsets[b], je = offsets[b + 1];
  while (i < ie && j < je) {
    if (nodes[i] == nodes[j]) return true;
    if (nodes[i] < nodes[j])
      ++i;
    else
      ++j;
  }
  return false;
}

VisibilityGraph BuildVisibilityGraph(const std::vector<int64_t>& image_offsets,
                                     const std::vector<int32_t>& image_index, int32_t num_images,
                                     const std::vector<std::vector<int32_t>>& camera_sets) {
  if (image_offsets.empty()) throw std::invalid_argument("BuildVisibilityGraph: empty offsets");
  VisibilityGraph g;
  const int64_t num_points = static_cast<int64_t>(image_offsets.size()) - 1;
  std::vector<std::vector<int32_t>> image_sets;
  if (!camera_sets.empty()) {
    image_sets.resize(num_images);
    for (size_t s = 0; s < camera_sets.size(); ++s)
      for (int32_t im : camera_sets[s]) {
        if (im < 0 || im >= num_images)
          throw std::invalid_argument("BuildVisibilityGraph: image out of range");
        image_sets[im].push_back(static_cast<int32_t>(s));
      }
    g.num_nodes = static_cast<int32_t>(camera_sets.size());
  } else {
    g.num_nodes = num_images;
  }
  g.offsets.reserve(num_points + 1);
  std::vector<int32_t> nodes;
  for (int64_t p = 0; p < num_points; ++p) {
    nodes.clear();
    for (int64_t k = image_offsets[p]; k < image_offsets[p + 1]; ++k) {
      const int32_t im = image_index[k];
      if (im < 0 || im >= num_images)
        throw std::invalid_argument("BuildVisibilityGraph: image out of range");
      if (camera_sets.empty()) {
        nodes.push_back(im);
      } else {
        nodes.insert(nodes.end(), image_sets[im].begin(), image_sets[im].end());
      }
    }
    std::sort(nodes.begin(), nodes.end());
    nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
    g.nodes.insert(g.nodes.end(), nodes.begin(), nodes.end());
    g.offsets.push_back(static_cast<int64_t>(g.nodes.size()));
  }
  return g;
}

std::vector<char> LargestVisibilityComponent(const VisibilityGraph& graph,
                                             const std::vector<int32_t>& points) {
  const size_t n = points.size();
  std::vector<int32_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  std::unordered_map<int32_t, int32_t> owner;  // visibility node -> first match seeing it
  for (size_t i = 0; i < n; ++i) {
    const int32_t p = points[i];
    for (int64_t k = graph.offsets[p]; k < graph.offsets[p + 1]; ++k) {
      auto [it, inserted] = owner.emplace(graph.nodes[k], static_cast<int32_t>(i));
      if (!inserted) {
        const int32_t a = find(static_cast<int32_t>(i)), b = find(it->second);
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
      }
    }
  }
  std::vector<int32_t> size(n, 0);
  for (size_t i = 0; i < n; ++i) ++size[find(static_cast<int32_t>(i))];
  int32_t best = -1;
  for (size_t i = 0; i < n; ++i) {
    const int32_t r = find(static_cast<int32_t>(i));
    if (best < 0 || size[r] > size[best]) best = r;
  }
  std::vector<char> mask(n, 0);
  for (size_t i = 0; i < n; ++i) mask[i] = find(static_cast<int32_t>(i)) == best ? 1 : 0;
  return mask;
}

// ---------------------------------------------------------------- matcher

ActiveSearchMatcher::ActiveSearchMatcher(const HybridMap& map, const VPSMatcher& matcher,
                                         const VocabularyTree& tree,
                                         const ActiveSearchOptions& options)
    : map_(map), matcher_(matcher), tree_(tree), options_((options.Check(), options)), kdtree_([&] {
        std::vector<Eigen::Vector3d> xyz(map.NumFullPoints());
        for (int64_t i = 0; i < map.NumFullPoints(); ++i) xyz[i] = map.full_xyz.row(i).transpose();
        return xyz;
      }()) {
  if (tree.num_levels() < 1 || tree.fine_to_coarse.rows() != matcher.num_words() ||
      tree.fine_to_coarse.cols() != tree.num_levels())
    throw std::invalid_argument("ActiveSearchMatcher: the vocabulary tree (" +
                                std::to_string(tree.fine_to_coarse.rows()) + " words, " +
                                std::to_string(tree.num_levels()) + " levels) does not cover the " +
                                std::to_string(matcher.num_words()) + " words of the map");
  std::vector<std::vector<int32_t>> sets;
  const int32_t num_images = static_cast<int32_t>(map.images.size());
  if (options_.camera_sets && num_images > 0) {
    std::vector<Eigen::Vector3d> centres, directions;
    ImageCentresAndDirections(map.images, &centres, &directions);
    sets = BuildCameraSets(centres, directions, options_.camera_set_k,
                           options_.camera_set_max_angle_deg);
  }
  num_camera_sets_ = sets.size();
  int32_t max_image = num_images;
  for (int32_t im : map.full_image_index) max_image = std::max(max_image, im + 1);
  visibility_ = BuildVisibilityGraph(map.full_image_offsets, map.full_image_index, max_image, sets);
}

namespace {

// Query features grouped by their coarse vocabulary node (CSR): the features
// of node k are features[offsets[k] .. offsets[k + 1]).
struct FeaturesPerNode {
  std::vector<int64_t> offsets;
  std::vector<int32_t> features;
};

FeaturesPerNode GroupFeaturesByNode(const std::vector<int32_t>& words, const VocabularyTree& tree,
                                    int level) {
  const int32_t n = static_cast<int32_t>(words.size());
  const int64_t num_nodes = static_cast<int64_t>(tree.num_words[level - 1].size());
  FeaturesPerNode out;
  out.offsets.assign(num_nodes + 1, 0);
  out.features.resize(n);
  for (int32_t f = 0; f < n; ++f) ++out.offsets[tree.Coarse(words[f], level) + 1];
  for (int64_t k = 0; k < num_nodes; ++k) out.offsets[k + 1] += out.offsets[k];
  std::vector<int64_t> fill(out.offsets.begin(), out.offsets.end() - 1);
  for (int32_t f = 0; f < n; ++f) out.features[fill[tree.Coarse(words[f], level)]++] = f;
  return out;
}

// The matches of the search, by feature, into `result`: counts per direction,
// then (ransac_prefilter) only those in the largest connected component of
// their points' visibility subgraph.
void CollectMatches(const std::vector<int32_t>& feat_point, const std::vector<float>& feat_dist,
                    const std::vector<char>& feat_2d3d, bool ransac_prefilter,
                    const VisibilityGraph& visibility, ActiveSearchResult* result) {
  const int32_t n = static_cast<int32_t>(feat_point.size());
  std::vector<ActiveSearchMatch> all;
  std::vector<int32_t> points;
  for (int32_t f = 0; f < n; ++f) {
    if (feat_point[f] < 0) continue;
    all.push_back({f, feat_point[f], feat_dist[f], feat_2d3d[f] != 0});
    points.push_back(feat_point[f]);
    (feat_2d3d[f] ? result->num_2d3d : result->num_3d2d) += 1;
  }
  if (ransac_prefilter && !all.empty()) {
    const std::vector<char> keep = LargestVisibilityComponent(visibility, points);
    for (size_t i = 0; i < all.size(); ++i) {
      if (keep[i]) {
        result->matches.push_back(all[i]);
      } else {
        ++result->num_prefiltered;
      }
    }
  } else {
    result->matches = std::move(all);
  }
}

}  // namespace

ActiveSearchResult ActiveSearchMatcher::Match(const uint8_t* descriptors,
                                              const std::vector<int32_t>& words,
                                              const VPSOptions& vps) const {
  vps.Check();
  ActiveSearchResult result;
  const int32_t n = static_cast<int32_t>(words.size());
  for (int32_t f = 0; f < n; ++f)
    if (words[f] < 0 || words[f] >= matcher_.num_words())
      throw std::invalid_argument("ActiveSearchMatcher::Match: query feature " + std::to_string(f) +
                                  " has word " + std::to_string(words[f]) +
                                  " outside the vocabulary");
  const int level = CoarseLevelFor(n, options_, tree_.num_levels());
  result.level = level;
  const FeaturesPerNode by_node = GroupFeaturesByNode(words, tree_, level);
  const std::vector<int64_t>& node_offsets = by_node.offsets;
  const std::vector<int32_t>& node_features = by_node.features;
  auto node_of_point = [&](int32_t p) { return tree_.Coarse(map_.full_word[p], level); };

  // Correspondence state: one match per feature and per point.
  std::vector<int32_t> feat_point(n, -1);
  std::vector<float> feat_dist(n, 0.f);
  std::vector<char> feat_2d3d(n, 0);
  std::unordered_map<int32_t, int32_t> point_feature;
  std::unordered_set<int32_t> proposed, triggered;
  int64_t num_matches = 0;
  auto remove_match = [&](int32_t f) {
    point_feature.erase(feat_point[f]);
    feat_point[f] = -1;
    --num_matches;
  };
  auto add_match = [&](int32_t f, int32_t p, float dist, bool is_2d3d) {
    feat_point[f] = p;
    feat_dist[f] = dist;
    feat_2d3d[f] = is_2d3d ? 1 : 0;
    point_feature[p] = f;
    ++num_matches;
  };

  SearchQueue queue, direct_queue;
  for (int32_t f = 0; f < n; ++f) {
    const int64_t cost = matcher_.NumFullPointsInWord(words[f]);
    if (cost > 0) queue.Push(cost, false, f);
  }
  const bool direct = options_.strategy == "direct";
  const bool afterwards = options_.strategy == "afterwards";
  std::vector<int32_t> pending;  // afterwards: 2D-to-3D matched points
  bool pending_done = false;

  auto propose = [&](int32_t p, SearchQueue* q) {
    if (options_.num_neighbors <= 0) return;
    const std::vector<int32_t> neighbours =
        kdtree_.Nearest(map_.full_xyz.row(p).transpose(), options_.num_neighbors, p);
    for (const int32_t c : neighbours) {
      if (proposed.count(c) || point_feature.count(c)) continue;
      if (options_.point_filter && !visibility_.Share(p, c)) {
        ++result.num_filtered_candidates;
        continue;
      }
      proposed.insert(c);
      const int32_t node = node_of_point(c);
      const int64_t cost = node_offsets[node + 1] - node_offsets[node];
      if (cost < 2) continue;  // no second feature for the ratio test
      q->Push(cost, true, c);
    }
  };

  auto search_feature = [&](int32_t f) {
    int32_t best = -1;
    int64_t d1 = 0, d2 = 0;
    result.num_distance_computations += matcher_.NearestTwoInWord(
        descriptors + static_cast<int64_t>(f) * kDescriptorDim, words[f], &best, &d1, &d2);
    if (best < 0 || !VPSMatcher::PassesRatioTest(d1, d2, vps)) return;
    const float dist = static_cast<float>(std::sqrt(static_cast<double>(d1)));
    const auto it = point_feature.find(best);
    if (it != point_feature.end()) {
      const int32_t other = it->second;
      if (feat_2d3d[other] && !(dist < feat_dist[other]))
        return;             // VPS: the closer feature keeps the point
      remove_match(other);  // a farther 2D-to-3D match, or a 3D-to-2D match (superseded)
    }
    if (feat_point[f] >= 0) remove_match(f);  // a 3D-to-2D match of f (superseded)
    add_match(f, best, dist, true);
    if (triggered.insert(best).second) {
      if (afterwards) {
        pending.push_back(best);
      } else {
        propose(best, direct ? &direct_queue : &queue);
      }
    }
  };

  const double r2 = options_.ratio_test * options_.ratio_test;
  auto search_point = [&](int32_t p) {
    if (point_feature.count(p)) return;
    ++result.num_candidates;
    const int32_t node = node_of_point(p);
    const uint8_t* d = map_.full_descriptor.row(p).data();
    int32_t f1 = -1;
    int64_t d1 = std::numeric_limits<int64_t>::max(), d2 = d1;
    for (int64_t k = node_offsets[node]; k < node_offsets[node + 1]; ++k) {
      const int32_t f = node_features[k];
      const int64_t dist =
          DescriptorDistanceSquared(d, descriptors + static_cast<int64_t>(f) * kDescriptorDim);
      if (dist < d1) {
        d2 = d1;
        d1 = dist;
        f1 = f;
      } else if (dist < d2) {
        d2 = dist;
      }
    }
    result.num_distance_computations += node_offsets[node + 1] - node_offsets[node];
    if (f1 < 0 || d2 == std::numeric_limits<int64_t>::max()) return;
    if (!(static_cast<double>(d1) < r2 * static_cast<double>(d2))) return;
    const float dist = static_cast<float>(std::sqrt(static_cast<double>(d1)));
    if (feat_point[f1] >= 0) {
      if (feat_2d3d[f1] || !(dist < feat_dist[f1])) return;
      remove_match(f1);
    }
    add_match(f1, p, dist, false);
  };

  const int64_t limit =
      vps.max_num_matches > 0 ? vps.max_num_matches : std::numeric_limits<int64_t>::max();
  while (num_matches < limit) {
    SearchQueue::Item item;
    if (!direct_queue.Empty()) {
      item = direct_queue.Pop();
    } else if (!queue.Empty()) {
      item = queue.Pop();
    } else if (afterwards && !pending_done) {
      pending_done = true;
      for (const int32_t p : pending) propose(p, &queue);
      continue;
    } else {
      break;
    }
    if (item.is_point) {
      search_point(item.index);
    } else {
      search_feature(item.index);
    }
  }
  result.stopped_at_limit = num_matches >= limit && (!direct_queue.Empty() || !queue.Empty() ||
                                                     (afterwards && !pending_done));

  CollectMatches(feat_point, feat_dist, feat_2d3d, options_.ransac_prefilter, visibility_, &result);
  return result;
}

// ---------------------------------------------------------------- pose

namespace {
double MsSince(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
}
}  // namespace

AbsolutePoseResult EstimateAbsolutePoseActiveSearch(const AbsolutePoseOptions& options,
                                                    const std::vector<Eigen::Vector2d>& points2D,
                                                    const std::vector<Eigen::Vector3d>& points3D,
                                                    const QueryCamera& camera, bool focal_known) {
  options.Check();
  camera.Check();
  if (points2D.size() != points3D.size())
    throw std::invalid_argument("EstimateAbsolutePoseActiveSearch: 2D and 3D sizes differ");
  const size_t n = points2D.size();
  if (focal_known) {
    // P3P in RANSAC with uniform sampling (no multi-matches, no co-visibility).
    HybridMatches hm;
    hm.points2D = points2D;
    hm.points3D = points3D;
    hm.feature_index.resize(n);
    std::iota(hm.feature_index.begin(), hm.feature_index.end(), 0);
    hm.num_unique = n;
    AbsolutePoseOptions o = options;
    o.covisibility_sampling = false;
    o.use_multi_matches = false;
    return EstimateAbsolutePoseHybrid(o, hm, camera, true);
  }
  // Guessed focal: 6-point DLT on pixels.
  AbsolutePoseResult result;
  result.inlier_mask.assign(n, 0);
  const auto t0 = std::chrono::steady_clock::now();
  P6PDLTEstimator estimator(points2D, points3D);
  InlierSupportMeasurer measurer(n);
  RandomSampler sampler(n);
  RANSAC<P6PDLTEstimator, InlierSupportMeasurer, RandomSampler> ransac(options.ransac, estimator,
                                                                       measurer, sampler);
  const auto report = ransac.Estimate();
  result.ransac_ms = MsSince(t0);
  result.num_trials = report.num_trials;
  result.num_dropped_samples = report.num_dropped_samples;
  if (!report.success) return result;
  Eigen::Matrix3d K;
  CameraPose pose;
  if (!DecomposeProjectionMatrix(report.model, &K, &pose)) return result;
  const auto t1 = std::chrono::steady_clock::now();
  // Pinhole with the camera's principal point and one focal: points scaled by
  // the prior focal, focal refined relative to it.
  const double prior = camera.MeanFocal();
  const Eigen::Vector2d pp = camera.PrincipalPoint();
  std::vector<Eigen::Vector2d> xs(n);
  for (size_t i = 0; i < n; ++i) xs[i] = (points2D[i] - pp) / prior;
  double focal = 0.5 * (std::abs(K(0, 0)) + std::abs(K(1, 1))) / prior;
  if (!(focal > 0.0) || !std::isfinite(focal)) return result;
  // Refinement and recount on the pinhole model (the same loop as the hybrid
  // localizer's); the RANSAC support is the DLT's, so the first refinement is
  // kept whatever its support, and without one the DLT pose is recounted.
  const double max_sq = options.ransac.max_error * options.ransac.max_error;
  const P4PfEstimator pinhole(xs, points3D, prior, options.p4pf);
  CameraPoseFocal model{pose, focal};
  InlierSupport support;
  support.num_inliers = report.support.num_inliers;
  std::vector<char> mask = report.inlier_mask;
  if (options.refine) {
    RefineAndRecount(options.refinement, max_sq, xs, points3D, pinhole, measurer, prior,
                     /*refine_focal=*/true,
                     /*support_is_current=*/false, &model, &support, &mask);
  } else {
    std::vector<double> residuals;
    pinhole.Residuals(model, &residuals);
    support = measurer.Evaluate(residuals, max_sq, &mask);
  }
  pose = model.cam_from_world;
  focal = model.focal;
  result.refinement_ms = MsSince(t1);
  result.cam_from_world = pose;
  result.focal_px = focal * prior;
  result.num_inliers = support.num_inliers;
  result.num_unique_inliers = support.num_inliers;
  result.inlier_mask = mask;
  result.rejection =
      CheckPoseAcceptance(options, camera, points2D, points3D, mask, support.num_inliers,
                          P6PDLTEstimator::kMinNumSamples, pose, focal);
  result.success = result.rejection.empty();
  return result;
}

}  // namespace hybridmap
