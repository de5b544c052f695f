// Active Search (active_search.h): the combined priority queue, the coarse
// level choice, the exact 3D kd-tree, the point filter, connected components
// and camera sets on hand-made graphs, and end to end on a synthetic scene in
// which most query features fall into a neighbouring (sibling) word of their
// point's word: VPS alone cannot match them, 3D-to-2D search in the shared
// coarse node can.
#include "hybridmap/localization/active_search.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "benchmark/problem_generator.h"
#include "hybridmap/localization/localizer.h"
#include "hybridmap/testing/test_map.h"

namespace hybridmap {
namespace {

TEST(SearchQueue, AscendingCostTiesInInsertionOrder) {
  SearchQueue q;
  q.Push(5, false, 0);
  q.Push(2, true, 7);
  q.Push(5, true, 1);
  q.Push(1, false, 3);
  q.Push(2, false, 9);
  std::vector<std::pair<bool, int32_t>> order;
  std::vector<int64_t> costs;
  while (!q.Empty()) {
    const auto item = q.Pop();
    order.emplace_back(item.is_point, item.index);
    costs.push_back(item.cost);
  }
  EXPECT_EQ(costs, (std::vector<int64_t>{1, 2, 2, 5, 5}));
  const std::vector<std::pair<bool, int32_t>> expected = {
      {false, 3}, {true, 7}, {false, 9}, {false, 0}, {true, 1}};
  EXPECT_EQ(order, expected);
  EXPECT_THROW(q.Pop(), std::logic_error);
}

TEST(ActiveSearch, CoarseLevelFollowsFeatureCount) {
  ActiveSearchOptions o;  // level 2 below 5,000 features, else 3
  EXPECT_EQ(CoarseLevelFor(100, o, 3), 2);
  EXPECT_EQ(CoarseLevelFor(4999, o, 3), 2);
  EXPECT_EQ(CoarseLevelFor(5000, o, 3), 3);
  EXPECT_EQ(CoarseLevelFor(20000, o, 2), 2);  // clamped to the tree's depth
  EXPECT_EQ(CoarseLevelFor(100, o, 1), 1);
  o.level_small = 1;
  EXPECT_EQ(CoarseLevelFor(10, o, 3), 1);
  o.strategy = "sideways";
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

TEST(KdTree3D, MatchesBruteForce) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-5.0, 5.0);
  std::vector<Eigen::Vector3d> pts(2000);
  for (auto& p : pts) p = Eigen::Vector3d(u(rng), u(rng), u(rng));
  pts[10] = pts[11];  // duplicates are fine
  const KdTree3D tree(pts);
  for (int trial = 0; trial < 50; ++trial) {
    const int32_t self = trial * 37;
    const Eigen::Vector3d q = pts[self];
    const std::vector<int32_t> got = tree.Nearest(q, 25, self);
    std::vector<std::pair<double, int32_t>> all;
    for (int32_t i = 0; i < static_cast<int32_t>(pts.size()); ++i)
      if (i != self) all.emplace_back((pts[i] - q).squaredNorm(), i);
    std::sort(all.begin(), all.end());
    ASSERT_EQ(got.size(), 25u);
    for (int k = 0; k < 25; ++k) EXPECT_EQ(got[k], all[k].second);
  }
  EXPECT_EQ(tree.Nearest(pts[0], 5000).size(), pts.size());
}

// Points 0..4 with observing images: 0:{0,1} 1:{1} 2:{2} 3:{2,3} 4:{5}.
VisibilityGraph HandGraph(const std::vector<std::vector<int32_t>>& sets = {}) {
  const std::vector<int64_t> offsets = {0, 2, 3, 4, 6, 7};
  const std::vector<int32_t> images = {0, 1, 1, 2, 2, 3, 5};
  return BuildVisibilityGraph(offsets, images, 6, sets);
}

TEST(ActiveSearch, PointFilterOnImages) {
  const VisibilityGraph g = HandGraph();
  EXPECT_TRUE(g.Share(0, 1));   // image 1
  EXPECT_FALSE(g.Share(1, 2));  // near in 3D maybe, never seen together
  EXPECT_TRUE(g.Share(2, 3));
  EXPECT_FALSE(g.Share(0, 4));
  EXPECT_TRUE(g.Share(4, 4));
}

TEST(ActiveSearch, PointFilterOnCameraSets) {
  // Sets {0,1,2} and {3,4,5}: points 1 and 2 now share set 0.
  const VisibilityGraph g = HandGraph({{0, 1, 2}, {3, 4, 5}});
  EXPECT_EQ(g.num_nodes, 2);
  EXPECT_TRUE(g.Share(1, 2));
  EXPECT_TRUE(g.Share(3, 4));  // via set 1
  EXPECT_TRUE(g.Share(0, 3));  // 3 is in both sets
  const VisibilityGraph h = HandGraph({{0, 1}, {2, 3}, {4, 5}});
  EXPECT_FALSE(h.Share(1, 2));
  EXPECT_FALSE(h.Share(3, 4));
}

TEST(ActiveSearch, LargestConnectedComponent) {
  const VisibilityGraph g = HandGraph();
  // Matches on points 0,1 (component A via image 1), 2,3 (B via image 2),
  // 4 (C), and a second match on point 3: B is the largest.
  const std::vector<char> mask = LargestVisibilityComponent(g, {0, 1, 2, 3, 4, 3});
  EXPECT_EQ(mask, (std::vector<char>{0, 0, 1, 1, 0, 1}));
  // Ties: the component of the earliest match.
  EXPECT_EQ(LargestVisibilityComponent(g, {4, 0, 1, 2, 3}), (std::vector<char>{0, 1, 1, 0, 0}));
  EXPECT_EQ(LargestVisibilityComponent(g, {}), std::vector<char>{});
  // With a camera set joining images 1 and 2 everything but point 4 connects.
  const VisibilityGraph s = HandGraph({{0, 1, 2, 3}, {4, 5}});
  EXPECT_EQ(LargestVisibilityComponent(s, {0, 1, 2, 3, 4}), (std::vector<char>{1, 1, 1, 1, 0}));
}

TEST(ActiveSearch, CameraSetsByDistanceAngleAndSetCover) {
  // Five cameras on a line (x = 0..4) looking along +z; camera 5 at x = 2
  // looking along -z (opposite direction: never in a set with the others).
  std::vector<Eigen::Vector3d> c, d;
  for (int i = 0; i < 5; ++i) {
    c.emplace_back(i, 0, 0);
    d.emplace_back(0, 0, 1);
  }
  c.emplace_back(2, 0.1, 0);
  d.emplace_back(0, 0, -1);
  // k = 2: sim(0) = {0,1,2} (camera 5 at sqrt(4.01) > 2 is third); sim(2) =
  // {1,2}: its nearest, camera 5, looks the other way; sim(5) = {5}.
  const auto sets = BuildCameraSets(c, d, 2, 60.0);
  // Greedy cover: first the set with most uncovered cameras, lowest index on
  // ties: sim(0) = {0,1,2}; then sim(3) = {2,3,4} adds 3 and 4 (as does
  // sim(4) = {2,3,4}); then camera 5 alone.
  ASSERT_EQ(sets.size(), 3u);
  EXPECT_EQ(sets[0], (std::vector<int32_t>{0, 1, 2}));
  EXPECT_EQ(sets[1], (std::vector<int32_t>{2, 3, 4}));
  EXPECT_EQ(sets[2], (std::vector<int32_t>{5}));
  // k = 0: one set per camera.
  EXPECT_EQ(BuildCameraSets(c, d, 0, 60.0).size(), 6u);
  // A 180 degree bound lets camera 5 join: sim(2) = {1,2,5} or similar, and
  // the cover needs fewer sets.
  EXPECT_LE(BuildCameraSets(c, d, 2, 180.0).size(), 3u);
}

// ---------------------------------------------------------------- end to end

constexpr int kWords = 200;    // fine words; siblings 2j, 2j+1 share level-2 node j
constexpr int kPerWord = 5;    // full points per word
constexpr int kVisible = 300;  // points seen by the queries

uint8_t Clamp(double v) {
  return static_cast<uint8_t>(std::max(0.0, std::min(255.0, std::round(v))));
}

struct World {
  FloatDescriptorMatrix words;
  VocabularyTree tree;
  HybridMap map;
  QuerySet queries;
  CameraPose gt;
};

// Word centres random; sibling 2j+1 = 2j + delta_j with delta only in
// dimensions 0..15. Point descriptors: centre + an offset in dimensions
// 16..127. A "moved" query feature is its point's descriptor + delta (its
// nearest word is the sibling: VPS searches the wrong word); the rest keep
// their point's word. Queries differ in the fraction of moved features.
World MakeWorld(const std::vector<double>& moved_fractions) {
  World w;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> uc(60.0, 195.0), ud(-8.0, 8.0), uo(-25.0, 25.0),
      un(-1.0, 1.0);
  w.words.resize(kWords, kDescriptorDim);
  for (int j = 0; j < kWords / 2; ++j) {
    for (int k = 0; k < kDescriptorDim; ++k) {
      const float c = static_cast<float>(std::round(uc(rng)));
      w.words(2 * j, k) = c;
      w.words(2 * j + 1, k) =
          k < 16 ? static_cast<float>(std::round(c + (ud(rng) > 0 ? 10.0 : -10.0))) : c;
    }
  }
  // Tree: branching 10, two levels; word w -> level 1 node w / 20, level 2 node w / 2.
  w.tree.branching = 10;
  w.tree.fine_to_coarse.resize(kWords, 2);
  w.tree.centres.assign(2, FloatDescriptorMatrix());
  w.tree.centres[0].setZero(10, kDescriptorDim);
  w.tree.centres[1].setZero(100, kDescriptorDim);
  w.tree.num_words = {std::vector<int32_t>(10, 0), std::vector<int32_t>(100, 0)};
  for (int i = 0; i < kWords; ++i) {
    w.tree.fine_to_coarse(i, 0) = i / 20;
    w.tree.fine_to_coarse(i, 1) = i / 2;
    ++w.tree.num_words[0][i / 20];
    ++w.tree.num_words[1][i / 2];
  }
  // Full points: the first kVisible in front of the query camera, the others
  // far away (another part of the scene).
  const int nf = kWords * kPerWord;
  auto problem = testing::MakePoseProblem(nf, &rng, 1.0, 0.0, 0.35, 3.0, 12.0);
  w.gt = problem.cam_from_world;
  HybridMap& m = w.map;
  m.full_xyz.resize(nf, 3);
  m.full_descriptor.resize(nf, kDescriptorDim);
  std::vector<int32_t> point_order(nf);
  for (int i = 0; i < nf; ++i) point_order[i] = i;
  std::shuffle(point_order.begin(), point_order.end(), rng);  // words independent of visibility
  std::uniform_int_distribution<int> img(0, 7);
  for (int i = 0; i < nf; ++i) {
    Eigen::Vector3d X = problem.points3D[i];
    if (i >= kVisible) X += Eigen::Vector3d(1000.0, 0.0, 0.0);
    m.full_xyz.row(i) = X.transpose();
    const int word = point_order[i] % kWords;
    m.full_word.push_back(word);
    for (int k = 0; k < kDescriptorDim; ++k)
      m.full_descriptor(i, k) = Clamp(w.words(word, k) + (k < 16 ? 0 : uo(rng)));
    int a = img(rng), b = img(rng);
    if (a > b) std::swap(a, b);
    m.full_image_index.push_back(a);
    if (b != a) m.full_image_index.push_back(b);
    m.full_image_offsets.push_back(static_cast<int64_t>(m.full_image_index.size()));
  }
  m.compressed_xyz.resize(0, 3);
  testing::SetTestImageTable(8, 0.1, &m);
  m.attributes.vocabulary_num_words = kWords;

  QuerySet& q = w.queries;
  q.scene = "synthetic";
  q.feature_offsets = {0};
  std::vector<Eigen::Vector2f> kps;
  std::vector<std::vector<uint8_t>> descs;
  std::normal_distribution<double> px(0.0, 0.3);
  std::uniform_real_distribution<double> u01(0.0, 1.0), ux(0.0, 640.0), uy(0.0, 480.0);
  std::uniform_int_distribution<int> any_word(0, kWords - 1);
  for (size_t qi = 0; qi < moved_fractions.size(); ++qi) {
    for (int i = 0; i < kVisible; ++i) {
      const Eigen::Vector2d x = 800.0 * problem.points2D[i] + Eigen::Vector2d(320, 240);
      kps.emplace_back(static_cast<float>(x.x() + px(rng)), static_cast<float>(x.y() + px(rng)));
      const int word = m.full_word[i];
      const int sibling = word ^ 1;
      const bool moved = u01(rng) < moved_fractions[qi];
      std::vector<uint8_t> d(kDescriptorDim);
      for (int k = 0; k < kDescriptorDim; ++k)
        d[k] = Clamp(m.full_descriptor(i, k) +
                     (moved ? w.words(sibling, k) - w.words(word, k) : 0.0) + un(rng));
      descs.push_back(d);
    }
    for (int i = 0; i < 100; ++i) {  // outliers
      kps.emplace_back(static_cast<float>(ux(rng)), static_cast<float>(uy(rng)));
      const int word = any_word(rng);
      std::vector<uint8_t> d(kDescriptorDim);
      for (int k = 0; k < kDescriptorDim; ++k)
        d[k] = Clamp(w.words(word, k) + (k < 16 ? 0 : uo(rng)));
      descs.push_back(d);
    }
    const bool guessed = qi % 2 == 1;
    std::vector<double> params =
        guessed ? std::vector<double>{768, 320, 240, 0.0} : std::vector<double>{800, 800, 320, 240};
    q.name.push_back("q" + std::to_string(qi) + (guessed ? "_guessed" : "_known"));
    q.width.push_back(640);
    q.height.push_back(480);
    q.camera_model.push_back(guessed ? "SIMPLE_RADIAL" : "PINHOLE");
    q.camera_num_params.push_back(static_cast<int32_t>(params.size()));
    params.resize(kMaxCameraParams, NAN);
    q.camera_params.conservativeResize(q.camera_params.rows() + 1, kMaxCameraParams);
    for (int k = 0; k < kMaxCameraParams; ++k)
      q.camera_params(q.camera_params.rows() - 1, k) = params[k];
    q.camera_source.push_back(guessed ? "guessed" : "known");
    q.feature_offsets.push_back(static_cast<int64_t>(kps.size()));
  }
  testing::SetTestFeatures(kps, descs, &q);
  return w;
}

int CountRegistered(const std::vector<QueryResult>& results, const CameraPose& gt,
                    const char* label) {
  int n = 0;
  for (const QueryResult& r : results) {
    const double pos = (r.cam_from_world.Center() - gt.Center()).norm();
    const double rot = RotationErrorRad(r.cam_from_world.rotation, gt.rotation) * 180.0 / M_PI;
    std::printf(
        "[%s] %-12s reg=%d matches=%ld (3D-2D %ld, 2D-3D before filter %ld, pre-filtered %ld) "
        "inl=%ld "
        "pos=%.4f rot=%.3f focal=%.1f ms=%.2f %s\n",
        label, r.name.c_str(), r.registered, r.num_unique_matches, r.num_multi_matches,
        r.num_2d3d_matches, r.num_prefiltered, r.num_inliers, pos, rot, r.focal_px, r.ms_total,
        r.error.c_str());
    if (r.registered) {
      EXPECT_LT(pos, 0.05) << r.name;
      EXPECT_LT(rot, 0.5) << r.name;
      ++n;
    }
  }
  return n;
}

TEST(ActiveSearchLocalizer, RegistersAtLeastAsManyAsVPSWhenMatchesFallIntoNeighbouringWords) {
  const std::vector<double> moved = {0.3, 0.3, 0.9, 0.9, 0.96, 0.96};
  const World w = MakeWorld(moved);
  LocalizationOptions vps;  // mode hybrid on a map without compressed points = VPS
  vps.seed = 1;
  vps.query_assignment = "exact";          // the test tree has no centres to descend
  vps.matching.ratio_test_scope = "word";  // VPS as Sattler et al. compare it (in-word ratio test)
  const int n_vps =
      CountRegistered(Localizer(w.map, w.words, vps).LocalizeAll(w.queries), w.gt, "VPS");
  int n_as_by_strategy[3];
  const char* strategies[3] = {"combined", "direct", "afterwards"};
  for (int s = 0; s < 3; ++s) {
    LocalizationOptions as = vps;
    as.mode = "active_search";
    as.active_search.strategy = strategies[s];
    const auto results = Localizer(w.map, w.words, as, &w.tree).LocalizeAll(w.queries);
    n_as_by_strategy[s] = CountRegistered(results, w.gt, strategies[s]);
    for (const auto& r : results) EXPECT_TRUE(r.error.empty()) << r.error;
  }
  std::printf("registered: VPS %d, AS combined %d, direct %d, afterwards %d of %zu\n", n_vps,
              n_as_by_strategy[0], n_as_by_strategy[1], n_as_by_strategy[2], moved.size());
  EXPECT_GE(n_as_by_strategy[0], n_vps);
  EXPECT_GT(n_as_by_strategy[0], n_vps);  // the scene is built so that VPS misses some
  EXPECT_EQ(n_as_by_strategy[0], static_cast<int>(moved.size()));
  EXPECT_GE(n_as_by_strategy[1], n_vps);
  EXPECT_GE(n_as_by_strategy[2], n_vps);
}

TEST(ActiveSearchLocalizer, NeedsTheTreeAndIsDeterministicAcrossThreads) {
  const World w = MakeWorld({0.5, 0.9});
  LocalizationOptions as;
  as.mode = "active_search";
  as.query_assignment = "exact";  // the test tree has no centres to descend
  EXPECT_THROW(Localizer(w.map, w.words, as), std::invalid_argument);  // no tree
  as.threads = 1;
  const auto a = Localizer(w.map, w.words, as, &w.tree).LocalizeAll(w.queries);
  as.threads = 2;
  const auto b = Localizer(w.map, w.words, as, &w.tree).LocalizeAll(w.queries);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].registered, b[i].registered);
    EXPECT_EQ(a[i].num_inliers, b[i].num_inliers);
    EXPECT_EQ(a[i].num_unique_matches, b[i].num_unique_matches);
    EXPECT_TRUE(a[i].cam_from_world.translation.isApprox(b[i].cam_from_world.translation));
  }
}

// N_t's retry in Active Search: with N_t = 5 the search stops below the 12
// inliers a pose needs, so only the second pass, without N_t, registers.
TEST(ActiveSearchLocalizer, RetriesWithoutNtWhenItsMatchesGiveNoPose) {
  const World w = MakeWorld({0.0, 0.0});
  LocalizationOptions as;
  as.mode = "active_search";
  as.query_assignment = "exact";  // the test tree has no centres to descend
  as.matching.max_num_matches = 5;
  as.retry_without_limit = false;
  const auto once = Localizer(w.map, w.words, as, &w.tree).LocalizeAll(w.queries);
  as.retry_without_limit = true;
  const auto retried = Localizer(w.map, w.words, as, &w.tree).LocalizeAll(w.queries);
  ASSERT_EQ(once.size(), 2u);
  for (size_t q = 0; q < once.size(); ++q) {
    EXPECT_FALSE(once[q].registered) << once[q].name;
    EXPECT_LE(once[q].num_unique_matches, 5);
    EXPECT_GT(retried[q].num_unique_matches, 50) << retried[q].name;
  }
  EXPECT_EQ(CountRegistered(retried, w.gt, "AS retry"), 2);
}

TEST(ActiveSearchPose, P6PDLTRegistersGuessedCamera) {
  std::mt19937 rng(5);
  auto problem = testing::MakePoseProblem(80, &rng, 1.0, 0.0, 0.35, 3.0, 12.0);
  QueryCamera camera{"SIMPLE_RADIAL", 640, 480, {700.0, 320.0, 240.0, 0.0}};  // true focal 800
  std::vector<Eigen::Vector2d> x;
  std::vector<Eigen::Vector3d> X = problem.points3D;
  std::normal_distribution<double> noise(0.0, 0.5);
  std::uniform_real_distribution<double> ux(0.0, 640.0), uy(0.0, 480.0);
  for (size_t i = 0; i < X.size(); ++i) {
    if (i % 4 == 3) {
      x.emplace_back(ux(rng), uy(rng));  // 25% outliers
    } else {
      x.push_back(800.0 * problem.points2D[i] +
                  Eigen::Vector2d(320 + noise(rng), 240 + noise(rng)));
    }
  }
  AbsolutePoseOptions options;
  options.ransac.random_seed = 3;
  const AbsolutePoseResult r = EstimateAbsolutePoseActiveSearch(options, x, X, camera, false);
  ASSERT_TRUE(r.success);
  EXPECT_GE(r.num_inliers, 55u);
  EXPECT_NEAR(r.focal_px, 800.0, 8.0);
  EXPECT_LT((r.cam_from_world.Center() - problem.cam_from_world.Center()).norm(), 0.05);
}

}  // namespace
}  // namespace hybridmap
