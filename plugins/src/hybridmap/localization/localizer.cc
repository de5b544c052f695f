#include "hybridmap/localization/localizer.h"

#include <time.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "hybridmap/estimators/query_camera.h"
#include "hybridmap/util/errors.h"
#include "hybridmap/util/threading.h"

namespace hybridmap {
namespace {

// The pose estimate's figures and the registration verdict of a query.
void RecordPose(const AbsolutePoseResult& pose, int64_t min_num_inliers, QueryResult* r) {
  r->ms_ransac = pose.ransac_ms;
  r->ms_refinement = pose.refinement_ms;
  r->num_ransac_iterations = static_cast<int64_t>(pose.num_trials);
  r->num_inliers = static_cast<int64_t>(pose.num_inliers);
  r->num_unique_inliers = static_cast<int64_t>(pose.num_unique_inliers);
  r->cam_from_world = pose.cam_from_world;
  r->focal_px = pose.focal_px;
  r->registered = pose.success && r->num_inliers >= min_num_inliers;
  // An accepted pose has min_num_inliers (CheckPoseAcceptance, whose
  // ransac.min_num_inliers the Localizer sets to it), so a query that did not
  // register was rejected there or got no pose.
  if (!r->registered) r->rejection = pose.rejection.empty() ? "ransac: no pose" : pose.rejection;
}

// A query's figures summed over its matching passes (Localizer's
// retry_without_limit): Record() gives `r` the last pass's verdict and the
// times and iterations of all passes.
struct PassTotals {
  double ms_matching = 0, ms_ransac = 0, ms_refinement = 0;
  int64_t num_ransac_iterations = 0;

  void Record(const AbsolutePoseResult& pose, int64_t min_num_inliers, QueryResult* r) {
    ms_ransac += pose.ransac_ms;
    ms_refinement += pose.refinement_ms;
    num_ransac_iterations += static_cast<int64_t>(pose.num_trials);
    r->rejection.clear();
    RecordPose(pose, min_num_inliers, r);
    r->ms_matching = ms_matching;
    r->ms_ransac = ms_ransac;
    r->ms_refinement = ms_refinement;
    r->num_ransac_iterations = num_ransac_iterations;
  }
};

// The inlier features of the final pose and their matched world points (the
// first inlier datum of every feature).
void RecordInliers(const std::vector<char>& mask, const std::vector<int32_t>& feature,
                   const std::vector<Eigen::Vector3d>& xyz, QueryResult* r) {
  const size_t n = std::min(mask.size(), feature.size());
  int32_t max_feature = -1;
  for (size_t i = 0; i < n; ++i) max_feature = std::max(max_feature, feature[i]);
  std::vector<char> seen(static_cast<size_t>(max_feature + 1), 0);
  for (size_t i = 0; i < n; ++i) {
    if (!mask[i] || seen[feature[i]]) continue;
    seen[feature[i]] = 1;
    r->inlier_feature.push_back(feature[i]);
    r->inlier_xyz.push_back(xyz[i]);
  }
}

using Clock = std::chrono::steady_clock;

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// CPU time of the calling thread, milliseconds.
double ThreadCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

WordAssignerOptions QueryWords(const LocalizationOptions& options) {
  WordAssignerOptions o = options.words;
  o.threads = 1;  // parallelism is across queries
  // Only "forest" searches the kd-forest; the others need no forest built.
  if (options.query_assignment != "forest") o.search = SearchMethod::kExact;
  return o;
}

}  // namespace

void LocalizationOptions::Check() const {
  if (mode != "hybrid" && mode != "active_search")
    throw std::invalid_argument("localization.mode must be 'hybrid' or 'active_search', got '" +
                                mode + "'");
  if (query_assignment != "tree" && query_assignment != "forest" && query_assignment != "exact")
    throw std::invalid_argument(
        "localization.query_assignment must be 'tree', 'forest' or 'exact', got '" +
        query_assignment + "'");
  tree_words.Check();
  matching.Check();
  active_search.Check();
  pose.Check();
  words.Check();
  if (min_num_inliers < 0)
    throw std::invalid_argument("localization.min_num_inliers must be >= 0, got " +
                                std::to_string(min_num_inliers));
}

uint64_t QuerySeed(uint64_t seed, int64_t index) {
  uint64_t z = seed + 0x9E3779B97F4A7C15ull * (static_cast<uint64_t>(index) + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

Localizer::Localizer(const HybridMap& map, const FloatDescriptorMatrix& vocabulary,
                     const LocalizationOptions& options, const VocabularyTree* tree)
    : map_(map),
      options_(options),
      assigner_((options.Check(), vocabulary), QueryWords(options)),
      matcher_(map.full_descriptor, map.full_word, map.compressed_word,
               std::max<int64_t>(1, vocabulary.rows())) {
  if (map.NumFullPoints() == 0)
    throw InputError("the map has no full points (nothing to match query descriptors against)");
  if (map.attributes.vocabulary_num_words != vocabulary.rows())
    throw InputError("the vocabulary has " + std::to_string(vocabulary.rows()) +
                     " words but the map's words use " +
                     std::to_string(map.attributes.vocabulary_num_words));
  // Only hybrid localization with multi-matches reads them.
  if (options_.mode == "hybrid" && options_.pose.use_multi_matches) {
    compressed_xyz_by_word_.reserve(matcher_.compressed_points_by_word().size());
    for (const int32_t p : matcher_.compressed_points_by_word())
      compressed_xyz_by_word_.push_back(map.compressed_xyz.row(p).transpose());
  }
  // One switch each (localization.min_num_inliers / multi_matches) for the
  // parts that use them.
  options_.pose.ransac.min_num_inliers = options_.min_num_inliers;
  options_.matching.multi_matches = options_.pose.use_multi_matches;
  const VocabularyTree* query_tree = tree;
  if (options_.query_assignment == "tree") {
    if (query_tree == nullptr || query_tree->num_levels() < 1) {
      own_tree_ = std::make_unique<VocabularyTree>(BuildVocabularyTree(vocabulary, 10, 3, 0));
      query_tree = own_tree_.get();
    }
    tree_assigner_ =
        std::make_unique<TreeWordAssigner>(vocabulary, *query_tree, options_.tree_words);
  }
  if (options_.mode == "hybrid" && options_.matching.ratio_test_scope == "global") {
    // Ratio-test cells: the nodes of a coarse level of the vocabulary tree
    // (vps_matcher.h), none without a tree.
    const int level = query_tree == nullptr
                          ? 0
                          : RatioTestCellLevel(map.NumFullPoints(), query_tree->branching,
                                               query_tree->num_levels(),
                                               options_.matching.ratio_test_cell_points);
    std::vector<int32_t> word_cell;
    if (level > 0) {
      word_cell.resize(static_cast<size_t>(vocabulary.rows()));
      for (int64_t w = 0; w < vocabulary.rows(); ++w)
        word_cell[w] = query_tree->fine_to_coarse(w, level - 1);
    }
    matcher_.BuildGlobalIndex(word_cell);
  }
  if (options_.mode == "active_search") {
    if (tree == nullptr || tree->num_levels() < 1)
      throw std::invalid_argument(
          "localization.mode active_search needs the vocabulary tree (tree/* of vocabulary.h5) "
          "passed to Localizer");
    active_search_ =
        std::make_unique<ActiveSearchMatcher>(map_, matcher_, *tree, options_.active_search);
  }
}

std::vector<int32_t> Localizer::AssignWords(const uint8_t* descriptors, int64_t n) const {
  if (tree_assigner_) return tree_assigner_->Assign(descriptors, n);
  return assigner_.Assign(descriptors, n);
}

QueryResult Localizer::Localize(const QuerySet& queries, int64_t q, int64_t seed_index) const {
  const auto t0 = Clock::now();
  const double cpu0 = ThreadCpuMs();
  QueryResult r;
  r.name = queries.name[q];
  r.num_features = queries.NumFeatures(q);
  auto finish = [&]() {
    r.ms_total = Ms(t0, Clock::now());
    r.cpu_ms_total = ThreadCpuMs() - cpu0;
    return r;
  };
  // Camera: problems with it make this query bad, never the run.
  QueryCamera camera;
  try {
    camera.model = queries.camera_model[q];
    camera.width = queries.width[q];
    camera.height = queries.height[q];
    const int np = queries.camera_num_params[q];
    if (np < 0 || np > kMaxCameraParams)
      throw std::invalid_argument("camera_num_params " + std::to_string(np));
    camera.params.assign(queries.camera_params.row(q).data(),
                         queries.camera_params.row(q).data() + np);
    camera.Check();
    const std::string& source = queries.camera_source[q];
    if (source == "known" || source == "exif") {
      r.focal_known = true;
    } else if (source == "guessed") {
      r.focal_known = false;
    } else {
      throw std::invalid_argument("camera_source must be known, exif or guessed, got '" + source +
                                  "'");
    }
  } catch (const std::invalid_argument& e) {
    r.error = std::string("unusable camera: ") + e.what();
    return finish();
  }
  if (r.num_features == 0) {
    r.error = "no features";
    return finish();
  }
  // Words.
  const int64_t begin = queries.feature_offsets[q];
  const uint8_t* descriptors = queries.descriptor.row(begin).data();
  const auto t1 = Clock::now();
  const std::vector<int32_t> words = AssignWords(descriptors, r.num_features);
  const auto t2 = Clock::now();
  r.ms_words = Ms(t1, t2);
  if (active_search_) {
    r = LocalizeActiveSearch(queries, q, QuerySeed(options_.seed, seed_index), camera, words, t0,
                             t2, r);
    r.cpu_ms_total = ThreadCpuMs() - cpu0;
    return r;
  }
  // Matching and pose. When N_t stopped the matching and its matches give no
  // accepted pose, once more with every feature searched (retry_without_limit;
  // the multi-matches do not depend on N_t and are kept).
  AbsolutePoseOptions pose_options = options_.pose;
  pose_options.ransac.random_seed = QuerySeed(options_.seed, seed_index);
  VPSOptions matching = options_.matching;
  VPSResult matches;
  HybridMatches hm;
  AbsolutePoseResult pose;
  PassTotals totals;
  for (int pass = 0; pass < 2; ++pass) {
    const auto a = pass == 0 ? t2 : Clock::now();
    VPSResult found = matcher_.Match(descriptors, words, matching);
    if (pass > 0) found.multi = std::move(matches.multi);
    matches = std::move(found);
    hm = BuildHybridMatches(queries, q, matches);
    totals.ms_matching += Ms(a, Clock::now());
    pose = EstimateAbsolutePoseHybrid(pose_options, hm, camera, r.focal_known);
    totals.Record(pose, options_.min_num_inliers, &r);
    if (r.registered || !matches.stopped_at_limit || !options_.retry_without_limit) break;
    matching.max_num_matches = 0;
    matching.multi_matches = false;
  }
  r.num_unique_matches = static_cast<int64_t>(matches.unique.size());
  r.num_multi_matches = static_cast<int64_t>(matches.multi.size());
  RecordInliers(pose.inlier_mask, hm.feature_index, hm.points3D, &r);
  return finish();
}

HybridMatches Localizer::BuildHybridMatches(const QuerySet& queries, int64_t q,
                                            const VPSResult& matches) const {
  const int64_t begin = queries.feature_offsets[q];
  HybridMatches hm;
  const size_t nu = matches.unique.size();
  const size_t nm = options_.pose.use_multi_matches ? matches.multi.size() : 0;
  hm.points2D.reserve(nu + nm);
  hm.points3D.reserve(nu + nm);
  hm.feature_index.reserve(nu + nm);
  hm.covis_offsets.reserve(nu + 1);
  hm.covis_offsets.push_back(0);
  auto keypoint = [&](int32_t f) {
    const auto row = queries.keypoint.row(begin + f);
    return Eigen::Vector2d(row(0), row(1));
  };
  for (const UniqueMatch& m : matches.unique) {
    hm.points2D.push_back(keypoint(m.feature));
    hm.points3D.push_back(map_.full_xyz.row(m.point).transpose());
    hm.feature_index.push_back(m.feature);
    const int64_t a = map_.full_image_offsets[m.point], b = map_.full_image_offsets[m.point + 1];
    const size_t start = hm.covis_images.size();
    hm.covis_images.insert(hm.covis_images.end(), map_.full_image_index.begin() + a,
                           map_.full_image_index.begin() + b);
    std::sort(hm.covis_images.begin() + start, hm.covis_images.end());
    hm.covis_offsets.push_back(static_cast<int64_t>(hm.covis_images.size()));
  }
  hm.num_unique = nu;
  // Whether RANSAC draws by them is its option (sampling_weights).
  std::vector<float> ratios(nu);
  for (size_t i = 0; i < nu; ++i) ratios[i] = matches.unique[i].ratio;
  hm.sample_weights = RatioSamplingWeights(ratios, options_.matching.ratio_test,
                                           options_.pose.sampling_weight_floor);
  for (size_t k = 0; k < nm; ++k) {
    const MultiMatch& m = matches.multi[k];
    hm.points2D.push_back(keypoint(m.feature));
    hm.points3D.push_back(compressed_xyz_by_word_[m.slot]);
    hm.feature_index.push_back(m.feature);
  }
  return hm;
}

QueryResult Localizer::LocalizeActiveSearch(const QuerySet& queries, int64_t q,
                                            uint64_t ransac_seed, const QueryCamera& camera,
                                            const std::vector<int32_t>& words, Clock::time_point t0,
                                            Clock::time_point t2, QueryResult r) const {
  const int64_t begin = queries.feature_offsets[q];
  const uint8_t* descriptors = queries.descriptor.row(begin).data();
  AbsolutePoseOptions pose_options = options_.pose;
  pose_options.ransac.random_seed = ransac_seed;
  // As in Localize: once more without N_t when it stopped the search and the
  // pose was not accepted (retry_without_limit).
  VPSOptions matching = options_.matching;
  ActiveSearchResult matches;
  std::vector<Eigen::Vector2d> x;
  std::vector<Eigen::Vector3d> X;
  AbsolutePoseResult pose;
  PassTotals totals;
  for (int pass = 0; pass < 2; ++pass) {
    const auto a = pass == 0 ? t2 : Clock::now();
    matches = active_search_->Match(descriptors, words, matching);
    x.clear();
    X.clear();
    x.reserve(matches.matches.size());
    X.reserve(matches.matches.size());
    int64_t num_3d2d = 0;
    for (const ActiveSearchMatch& m : matches.matches) {
      const auto row = queries.keypoint.row(begin + m.feature);
      x.emplace_back(row(0), row(1));
      X.push_back(map_.full_xyz.row(m.point).transpose());
      num_3d2d += m.is_2d3d ? 0 : 1;
    }
    totals.ms_matching += Ms(a, Clock::now());
    r.num_unique_matches = static_cast<int64_t>(matches.matches.size());
    r.num_multi_matches = num_3d2d;
    r.num_2d3d_matches = matches.num_2d3d;
    r.num_3d2d_matches = matches.num_3d2d;
    r.num_prefiltered = matches.num_prefiltered;
    pose = EstimateAbsolutePoseActiveSearch(pose_options, x, X, camera, r.focal_known);
    totals.Record(pose, options_.min_num_inliers, &r);
    if (r.registered || !matches.stopped_at_limit || !options_.retry_without_limit) break;
    matching.max_num_matches = 0;
  }
  std::vector<int32_t> features;
  features.reserve(matches.matches.size());
  for (const ActiveSearchMatch& m : matches.matches) features.push_back(m.feature);
  RecordInliers(pose.inlier_mask, features, X, &r);
  r.ms_total = Ms(t0, Clock::now());
  return r;
}

std::vector<QueryResult> Localizer::LocalizeAll(const QuerySet& queries) const {
  std::vector<QueryResult> results(queries.size());
  ParallelFor(0, queries.size(), options_.threads, [&](int64_t begin, int64_t end, int) {
    for (int64_t q = begin; q < end; ++q) results[q] = Localize(queries, q);
  });
  return results;
}

}  // namespace hybridmap
