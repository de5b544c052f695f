// Localizer on a synthetic map and query set: registration of good queries
// (known and guessed cameras), bad queries reported without stopping the
// others, determinism across thread counts, and the `localize` binary on
// files (outputs, bad inputs, exit codes).
#include "hybridmap/localization/localizer.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>

#include "benchmark/problem_generator.h"
#include "hybridmap/compression/map_file.h"
#include "hybridmap/estimators/query_camera.h"
#include "hybridmap/io/hdf5.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/scene/queries_io.h"
#include "hybridmap/stages/localize.h"
#include "hybridmap/stages/localize_query.h"
#include "hybridmap/testing/test_map.h"
#include "hybridmap/testing/test_util.h"

namespace hybridmap {
namespace {

constexpr int kWords = 40;

struct World {
  FloatDescriptorMatrix vocabulary;
  HybridMap map;
  QuerySet queries;
  std::vector<CameraPose> gt;  // per query
  double focal = 800.0;
};

uint8_t Clamp(double v) {
  return static_cast<uint8_t>(std::max(0.0, std::min(255.0, std::round(v))));
}

// One query camera sees every map point. Full points: 300 (word i % 40,
// descriptor = word centre + a point-specific offset); compressed: 300
// (random word). Query 0 (known camera) and query 1 (same view, guessed focal
// 768 instead of 800) observe 120 full and 100 compressed points plus 80
// outlier features; query 2 has no features; query 3 an unsupported camera
// model; query 4 only outlier features.
World MakeWorld(uint64_t seed = 0) {
  World w;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u255(40.0, 215.0), u20(-20.0, 20.0), u2(-2.0, 2.0);
  w.vocabulary.resize(kWords, kDescriptorDim);
  for (int k = 0; k < kWords; ++k)
    for (int d = 0; d < kDescriptorDim; ++d)
      w.vocabulary(k, d) = static_cast<float>(std::round(u255(rng)));
  auto problem = testing::MakePoseProblem(600, &rng, 1.0, 0.0, 0.35, 3.0, 12.0);
  const CameraPose cam = problem.cam_from_world;
  HybridMap& m = w.map;
  const int nf = 300, nc = 300;
  m.full_xyz.resize(nf, 3);
  m.full_descriptor.resize(nf, kDescriptorDim);
  std::uniform_int_distribution<int> img(0, 7), word(0, kWords - 1);
  for (int i = 0; i < nf; ++i) {
    m.full_xyz.row(i) = problem.points3D[i].transpose();
    m.full_word.push_back(i % kWords);
    for (int d = 0; d < kDescriptorDim; ++d)
      m.full_descriptor(i, d) = Clamp(w.vocabulary(i % kWords, d) + u20(rng));
    // Observing images: two of eight (sorted, distinct).
    int a = img(rng), b = img(rng);
    if (a > b) std::swap(a, b);
    m.full_image_index.push_back(a);
    if (b != a) m.full_image_index.push_back(b);
    m.full_image_offsets.push_back(static_cast<int64_t>(m.full_image_index.size()));
  }
  m.compressed_xyz.resize(nc, 3);
  for (int i = 0; i < nc; ++i) {
    m.compressed_xyz.row(i) = problem.points3D[nf + i].transpose();
    m.compressed_word.push_back(word(rng));
  }
  testing::SetTestImageTable(8, 0.0, &m);
  m.attributes.vocabulary_num_words = kWords;
  m.attributes.scene_name = "synthetic";

  QuerySet& q = w.queries;
  q.scene = "synthetic";
  std::vector<Eigen::Vector2f> kps;
  std::vector<std::vector<uint8_t>> descs;
  std::normal_distribution<double> px_noise(0.0, 0.3);
  std::uniform_real_distribution<double> ux(0.0, 640.0), uy(0.0, 480.0);
  auto project = [&](int point) {
    const Eigen::Vector2d x = w.focal * problem.points2D[point] + Eigen::Vector2d(320, 240);
    return Eigen::Vector2f(static_cast<float>(x.x() + px_noise(rng)),
                           static_cast<float>(x.y() + px_noise(rng)));
  };
  auto add_descriptor = [&](const std::function<double(int)>& value) {
    std::vector<uint8_t> d(kDescriptorDim);
    for (int k = 0; k < kDescriptorDim; ++k) d[k] = Clamp(value(k) + u2(rng));
    descs.push_back(d);
  };
  auto add_outliers = [&](int n) {
    for (int i = 0; i < n; ++i) {
      kps.emplace_back(static_cast<float>(ux(rng)), static_cast<float>(uy(rng)));
      const int wd = word(rng);
      add_descriptor([&](int k) { return w.vocabulary(wd, k) + u20(rng); });
    }
  };
  auto add_query = [&](const std::string& name, const std::string& model,
                       std::vector<double> params, const std::string& source) {
    q.name.push_back(name);
    q.width.push_back(640);
    q.height.push_back(480);
    q.camera_model.push_back(model);
    q.camera_num_params.push_back(static_cast<int32_t>(params.size()));
    params.resize(kMaxCameraParams, NAN);
    q.camera_params.conservativeResize(q.camera_params.rows() + 1, kMaxCameraParams);
    for (int k = 0; k < kMaxCameraParams; ++k)
      q.camera_params(q.camera_params.rows() - 1, k) = params[k];
    q.camera_source.push_back(source);
    q.feature_offsets.push_back(static_cast<int64_t>(kps.size()));
    w.gt.push_back(cam);
  };
  q.feature_offsets = {0};
  for (int variant = 0; variant < 2; ++variant) {
    for (int i = 0; i < 120; ++i) {
      kps.push_back(project(i));
      add_descriptor([&](int k) { return m.full_descriptor(i, k); });
    }
    for (int i = 0; i < 100; ++i) {
      kps.push_back(project(nf + i));
      add_descriptor([&](int k) { return w.vocabulary(m.compressed_word[i], k); });
    }
    add_outliers(80);
    if (variant == 0) {
      add_query("query_known.jpg", "PINHOLE", {800, 800, 320, 240}, "known");
    } else {
      add_query("query_guessed.jpg", "SIMPLE_RADIAL", {768, 320, 240, 0.0}, "guessed");
    }
  }
  add_query("query_empty.jpg", "PINHOLE", {800, 800, 320, 240}, "exif");
  add_outliers(20);
  add_query("query_badcamera.jpg", "FOV_WEIRD", {800, 320, 240}, "known");
  add_outliers(150);
  add_query("query_outliers.jpg", "PINHOLE", {800, 800, 320, 240}, "known");
  testing::SetTestFeatures(kps, descs, &q);
  return w;
}

TEST(QueryCamera, UndistortionRoundTripAndChecks) {
  const std::vector<std::pair<std::string, std::vector<double>>> cams = {
      {"SIMPLE_PINHOLE", {700, 320, 240}},
      {"PINHOLE", {700, 710, 320, 240}},
      {"SIMPLE_RADIAL", {700, 320, 240, -0.1}},
      {"RADIAL", {700, 320, 240, -0.1, 0.02}},
      {"OPENCV", {700, 710, 320, 240, -0.1, 0.02, 0.001, -0.002}}};
  for (const auto& [model, params] : cams) {
    QueryCamera c{model, 640, 480, params};
    c.Check();
    for (const Eigen::Vector2d& px :
         {Eigen::Vector2d(10, 20), Eigen::Vector2d(320, 240), Eigen::Vector2d(630, 470)}) {
      const Eigen::Vector2d back = c.NormalizedToImage(c.ImageToNormalized(px));
      EXPECT_LT((back - px).norm(), 1e-6) << model;
    }
  }
  EXPECT_THROW((QueryCamera{"FISHEYE", 640, 480, {1, 2, 3}}.Check()), std::invalid_argument);
  EXPECT_THROW((QueryCamera{"PINHOLE", 640, 480, {700, 700, 320}}.Check()), std::invalid_argument);
  EXPECT_THROW((QueryCamera{"PINHOLE", 640, 480, {-700, 700, 320, 240}}.Check()),
               std::invalid_argument);
  EXPECT_THROW((QueryCamera{"PINHOLE", 0, 480, {700, 700, 320, 240}}.Check()),
               std::invalid_argument);
  EXPECT_THROW((QueryCamera{"PINHOLE", 640, 480, {NAN, 700, 320, 240}}.Check()),
               std::invalid_argument);
}

TEST(Localizer, RegistersGoodQueriesAndReportsBadOnes) {
  const World w = MakeWorld();
  LocalizationOptions options;
  const Localizer localizer(w.map, w.vocabulary, options);
  const auto results = localizer.LocalizeAll(w.queries);
  ASSERT_EQ(results.size(), 5u);
  for (const auto& r : results) {
    std::printf(
        "[Localizer] %-20s reg=%d feat=%ld unique=%ld multi=%ld inl=%ld (unique %ld) it=%ld "
        "focal=%.1f ms=%.2f %s\n",
        r.name.c_str(), r.registered, static_cast<long>(r.num_features),
        static_cast<long>(r.num_unique_matches), static_cast<long>(r.num_multi_matches),
        static_cast<long>(r.num_inliers), static_cast<long>(r.num_unique_inliers),
        static_cast<long>(r.num_ransac_iterations), r.focal_px, r.ms_total, r.error.c_str());
  }
  for (int q = 0; q < 2; ++q) {
    const QueryResult& r = results[q];
    EXPECT_TRUE(r.registered) << r.name;
    EXPECT_TRUE(r.error.empty());
    EXPECT_GE(r.num_unique_matches, 100);  // N_t = 100 stops VPS
    EXPECT_GT(r.num_multi_matches, 100);
    EXPECT_GE(r.num_inliers, 200);  // unique + multi-match inliers
    // Both kinds support the pose; a unique inlier is a unique match.
    EXPECT_GT(r.num_unique_inliers, 0);
    EXPECT_LT(r.num_unique_inliers, r.num_inliers);
    EXPECT_LE(r.num_unique_inliers, r.num_unique_matches);
    EXPECT_LT(RotationErrorRad(r.cam_from_world.rotation, w.gt[q].rotation) * 180.0 / M_PI, 0.1);
    EXPECT_LT((r.cam_from_world.Center() - w.gt[q].Center()).norm(), 0.05);
  }
  EXPECT_TRUE(results[0].focal_known);
  EXPECT_FALSE(results[1].focal_known);
  EXPECT_NEAR(results[1].focal_px, 800.0, 8.0);  // estimated from the 768 guess
  EXPECT_EQ(results[2].error, "no features");
  EXPECT_FALSE(results[2].registered);
  EXPECT_NE(results[3].error.find("unusable camera"), std::string::npos);
  EXPECT_FALSE(results[4].registered);
  EXPECT_TRUE(results[4].error.empty());
  EXPECT_LT(results[4].num_ransac_iterations, 400);  // R = 0.2 bound
}

// N_t's retry: in query 0 the matches of the cheapest words (full points of
// words 20-39 hold 7 points, the others 8) get keypoints far from their
// points' projections, so the first N_t = 40 unique matches are all wrong and
// give no pose; the other 60 and the multi-matches are right. Query 1 is
// left as it is and registers on its first 40.
TEST(Localizer, RetriesWithoutNtWhenItsMatchesGiveNoPose) {
  World w = MakeWorld();
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> ux(0.f, 640.f), uy(0.f, 480.f);
  for (int i = 0; i < 120; ++i) {
    if (i % kWords < kWords / 2) continue;
    w.queries.keypoint(i, 0) = ux(rng);
    w.queries.keypoint(i, 1) = uy(rng);
  }
  LocalizationOptions options;
  options.matching.max_num_matches = 40;
  options.retry_without_limit = false;
  const auto once = Localizer(w.map, w.vocabulary, options).LocalizeAll(w.queries);
  options.retry_without_limit = true;
  const auto retried = Localizer(w.map, w.vocabulary, options).LocalizeAll(w.queries);
  EXPECT_FALSE(once[0].registered);
  EXPECT_EQ(once[0].num_unique_matches, 40);
  ASSERT_TRUE(retried[0].registered) << retried[0].rejection;
  EXPECT_GE(retried[0].num_unique_matches, 110);  // every feature searched
  EXPECT_GT(retried[0].num_ransac_iterations, once[0].num_ransac_iterations);  // both passes
  EXPECT_LT(RotationErrorRad(retried[0].cam_from_world.rotation, w.gt[0].rotation) * 180.0 / M_PI,
            0.1);
  EXPECT_LT((retried[0].cam_from_world.Center() - w.gt[0].Center()).norm(), 0.05);
  // Registered at N_t: no second pass, the same result either way.
  for (const auto* results : {&once, &retried}) {
    EXPECT_TRUE((*results)[1].registered);
    EXPECT_EQ((*results)[1].num_unique_matches, 40);
  }
  EXPECT_EQ(once[1].num_inliers, retried[1].num_inliers);
  EXPECT_EQ(once[1].cam_from_world.translation, retried[1].cam_from_world.translation);
  // Outliers only: both passes fail, the query stays unregistered.
  EXPECT_FALSE(retried[4].registered);
  EXPECT_TRUE(retried[4].error.empty());
}

TEST(Localizer, DeterministicAcrossThreads) {
  const World w = MakeWorld(3);
  LocalizationOptions options;
  options.seed = 17;
  std::vector<std::vector<QueryResult>> runs;
  for (int threads : {1, 2, 3}) {
    options.threads = threads;
    runs.push_back(Localizer(w.map, w.vocabulary, options).LocalizeAll(w.queries));
  }
  for (size_t k = 1; k < runs.size(); ++k) {
    for (size_t q = 0; q < runs[0].size(); ++q) {
      EXPECT_EQ(runs[k][q].registered, runs[0][q].registered);
      EXPECT_EQ(runs[k][q].num_inliers, runs[0][q].num_inliers);
      EXPECT_EQ(runs[k][q].num_ransac_iterations, runs[0][q].num_ransac_iterations);
      EXPECT_EQ(runs[k][q].cam_from_world.rotation, runs[0][q].cam_from_world.rotation);
      EXPECT_EQ(runs[k][q].cam_from_world.translation, runs[0][q].cam_from_world.translation);
    }
  }
  EXPECT_NE(QuerySeed(0, 0), QuerySeed(0, 1));
  EXPECT_NE(QuerySeed(0, 0), QuerySeed(1, 0));
}

TEST(Localizer, RejectsUnusableMaps) {
  World w = MakeWorld();
  LocalizationOptions options;
  HybridMap no_full = w.map;
  no_full.full_xyz.resize(0, 3);
  no_full.full_descriptor.resize(0, kDescriptorDim);
  no_full.full_word.clear();
  no_full.full_image_offsets = {0};
  no_full.full_image_index.clear();
  EXPECT_THROW(Localizer(no_full, w.vocabulary, options), InputError);
  FloatDescriptorMatrix small = w.vocabulary.topRows(kWords - 1);
  EXPECT_THROW(Localizer(w.map, small, options), std::exception);
  options.mode = "active_search";
  EXPECT_THROW(Localizer(w.map, w.vocabulary, options), std::invalid_argument);
}

// ---------------------------------------------------------------- operating point

// A hybrid map as compress makes it at a small budget: 2,000 words, 60 full
// points each alone in its word (the occupancy penalty spreads them; most
// words hold none), 800 compressed points in other words. SIFT-like
// magnitudes: word centres uniform in [0, 100] (unrelated descriptors ~460
// apart), a point's descriptor = its word centre + N(0, 10) per dimension, a
// query feature of a point = that + N(0, 18) (~200 from the point's mean, a
// ratio of ~0.45 to an unrelated point, like real SIFT matches; not +-2).
// The query sees 40 full and 400 compressed points plus 400 outlier features
// (descriptors of other words at random pixels); known camera.
World MakeSparseWorld(uint64_t seed) {
  constexpr int kSparseWords = 2000, kFull = 60, kCompressed = 800;
  World w;
  std::mt19937 rng(static_cast<uint32_t>(seed));
  std::uniform_real_distribution<double> centre(0.0, 100.0);
  std::normal_distribution<double> point_noise(0.0, 10.0), feature_noise(0.0, 18.0);
  w.vocabulary.resize(kSparseWords, kDescriptorDim);
  for (int k = 0; k < kSparseWords; ++k)
    for (int d = 0; d < kDescriptorDim; ++d) w.vocabulary(k, d) = static_cast<float>(centre(rng));
  auto problem = testing::MakePoseProblem(kFull + kCompressed, &rng, 1.0, 0.0, 0.35, 3.0, 12.0);
  HybridMap& m = w.map;
  m.full_xyz.resize(kFull, 3);
  m.full_descriptor.resize(kFull, kDescriptorDim);
  std::uniform_int_distribution<int> img(0, 7);
  for (int i = 0; i < kFull; ++i) {
    const int word = (i * 7919) % kSparseWords;  // distinct words
    m.full_xyz.row(i) = problem.points3D[i].transpose();
    m.full_word.push_back(word);
    for (int d = 0; d < kDescriptorDim; ++d)
      m.full_descriptor(i, d) = Clamp(w.vocabulary(word, d) + point_noise(rng));
    int a = img(rng), b = img(rng);
    if (a > b) std::swap(a, b);
    m.full_image_index.push_back(a);
    if (b != a) m.full_image_index.push_back(b);
    m.full_image_offsets.push_back(static_cast<int64_t>(m.full_image_index.size()));
  }
  // Compressed points: the words after the full points' (at most one per word).
  std::vector<char> used(kSparseWords, 0);
  for (int32_t word : m.full_word) used[word] = 1;
  std::vector<int32_t> free_words;
  for (int k = 0; k < kSparseWords; ++k)
    if (!used[k]) free_words.push_back(k);
  std::shuffle(free_words.begin(), free_words.end(), rng);
  m.compressed_xyz.resize(kCompressed, 3);
  for (int i = 0; i < kCompressed; ++i) {
    m.compressed_xyz.row(i) = problem.points3D[kFull + i].transpose();
    m.compressed_word.push_back(free_words[i]);
  }
  testing::SetTestImageTable(8, 0.0, &m);
  m.attributes.vocabulary_num_words = kSparseWords;
  m.attributes.scene_name = "sparse";

  QuerySet& q = w.queries;
  q.scene = "sparse";
  std::vector<Eigen::Vector2f> kps;
  std::vector<std::vector<uint8_t>> descs;
  std::normal_distribution<double> px_noise(0.0, 0.5);
  std::uniform_real_distribution<double> ux(0.0, 640.0), uy(0.0, 480.0);
  auto add = [&](const Eigen::Vector2d& x, const std::function<double(int)>& value) {
    kps.emplace_back(static_cast<float>(x.x()), static_cast<float>(x.y()));
    std::vector<uint8_t> d(kDescriptorDim);
    for (int k = 0; k < kDescriptorDim; ++k) d[k] = Clamp(value(k) + feature_noise(rng));
    descs.push_back(d);
  };
  auto project = [&](int point) {
    return Eigen::Vector2d(w.focal * problem.points2D[point] +
                           Eigen::Vector2d(320 + px_noise(rng), 240 + px_noise(rng)));
  };
  for (int i = 0; i < 40; ++i) add(project(i), [&](int k) { return m.full_descriptor(i, k); });
  for (int i = 0; i < 400; ++i) {
    std::vector<double> mean(kDescriptorDim);
    for (int k = 0; k < kDescriptorDim; ++k)
      mean[k] = w.vocabulary(m.compressed_word[i], k) + point_noise(rng);
    add(project(kFull + i), [&](int k) { return mean[k]; });
  }
  for (int i = 0; i < 400; ++i) {
    const int word =
        free_words[kCompressed + i % (static_cast<int>(free_words.size()) - kCompressed)];
    add(Eigen::Vector2d(ux(rng), uy(rng)),
        [&](int k) { return w.vocabulary(word, k) + point_noise(rng); });
  }
  q.feature_offsets = {0};
  q.name.push_back("query_sparse.jpg");
  q.width.push_back(640);
  q.height.push_back(480);
  q.camera_model.push_back("PINHOLE");
  q.camera_num_params.push_back(4);
  std::vector<double> params = {800, 800, 320, 240};
  params.resize(kMaxCameraParams, NAN);
  q.camera_params.resize(1, kMaxCameraParams);
  for (int k = 0; k < kMaxCameraParams; ++k) q.camera_params(0, k) = params[k];
  q.camera_source.push_back("known");
  q.feature_offsets.push_back(static_cast<int64_t>(kps.size()));
  w.gt.push_back(problem.cam_from_world);
  testing::SetTestFeatures(kps, descs, &q);
  return w;
}

// The defaults register queries against maps whose words hold zero or one
// full point. The in-word ratio test (the localizer before the global scope)
// finds no unique match there, so nothing registers.
TEST(Localizer, RegistersWhenWordsHoldAtMostOneFullPoint) {
  int registered = 0, registered_word_scope = 0;
  const int kTrials = 5;
  for (int trial = 0; trial < kTrials; ++trial) {
    const World w = MakeSparseWorld(100 + trial);
    LocalizationOptions options;  // the defaults: tree descent, global ratio test
    options.seed = static_cast<uint64_t>(trial);
    const QueryResult r = Localizer(w.map, w.vocabulary, options).Localize(w.queries, 0);
    const double rot = RotationErrorRad(r.cam_from_world.rotation, w.gt[0].rotation) * 180.0 / M_PI;
    const double pos = (r.cam_from_world.Center() - w.gt[0].Center()).norm();
    std::printf(
        "[sparse %d] reg=%d unique=%ld multi=%ld inl=%ld it=%ld rot=%.3f deg pos=%.4f ms=%.2f\n",
        trial, r.registered, static_cast<long>(r.num_unique_matches),
        static_cast<long>(r.num_multi_matches), static_cast<long>(r.num_inliers),
        static_cast<long>(r.num_ransac_iterations), rot, pos, r.ms_total);
    EXPECT_GE(r.num_unique_matches, 25) << trial;  // of 40 seen full points
    if (r.registered) {
      EXPECT_LT(rot, 0.5) << trial;
      EXPECT_LT(pos, 0.1) << trial;
      ++registered;
    }
    options.matching.ratio_test_scope = "word";
    const QueryResult old = Localizer(w.map, w.vocabulary, options).Localize(w.queries, 0);
    EXPECT_EQ(old.num_unique_matches, 0) << trial;
    registered_word_scope += old.registered ? 1 : 0;
  }
  EXPECT_EQ(registered, kTrials);
  EXPECT_EQ(registered_word_scope, 0);
}

// ---------------------------------------------------------------- files / CLI

std::string ReadText(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

int RunLocalizeCli(const std::string& args, std::string* output = nullptr) {
  const std::string log = testing::ProcessTempFile("cli.log");
  const std::string cmd =
      std::string(HYBRIDMAP_BIN_DIR) + "/localize " + args + " > " + log + " 2>&1";
  const int status = std::system(cmd.c_str());
  if (output) *output = ReadText(log);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

struct Files {
  std::string map, queries, vocabulary;
};

Files WriteWorld(World* w, const std::string& tag) {
  Files f{testing::ProcessTempFile(tag + "_map.h5"), testing::ProcessTempFile(tag + "_queries.h5"),
          testing::ProcessTempFile(tag + "_vocabulary.h5")};
  Vocabulary v;
  v.words = w->vocabulary;
  v.training_count.assign(kWords, 1);
  v.tree = BuildVocabularyTree(v.words, 10, 1, 0);
  v.id = VocabularyId(v.words);
  WriteVocabulary(f.vocabulary, v);
  w->map.attributes.vocabulary_path = f.vocabulary;
  w->map.attributes.vocabulary_checksum = FileChecksum(f.vocabulary);
  WriteMap(w->map, f.map);
  WriteQueries(f.queries, w->queries);
  return f;
}

TEST(LocalizeTool, WritesPosesAndCsv) {
  World w = MakeWorld();
  const Files f = WriteWorld(&w, "ok");
  const std::string poses = testing::ProcessTempFile("poses.txt"),
                    csv = testing::ProcessTempFile("localization.csv");
  std::string out;
  ASSERT_EQ(RunLocalizeCli("--map " + f.map + " --queries " + f.queries + " --poses " + poses +
                               " --csv " + csv + " --threads 2 --localization.seed 3",
                           &out),
            0)
      << out;
  // poses.txt: two registered queries.
  std::istringstream p(ReadText(poses));
  std::string line;
  int pose_lines = 0;
  while (std::getline(p, line)) {
    // No header or comment lines (hloc's readers take every line as a pose).
    ASSERT_FALSE(line.empty() || line[0] == '#') << line;
    std::istringstream l(line);
    std::string name;
    double v[7];
    l >> name;
    for (double& x : v) l >> x;
    ASSERT_FALSE(l.fail()) << line;
    EXPECT_TRUE(name == "query_known.jpg" || name == "query_guessed.jpg");
    EXPECT_NEAR(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3], 1.0, 1e-9);
    ++pose_lines;
  }
  EXPECT_EQ(pose_lines, 2);
  // localization.csv: header + one row per query.
  std::istringstream c(ReadText(csv));
  std::vector<std::string> rows;
  while (std::getline(c, line)) rows.push_back(line);
  ASSERT_EQ(rows.size(), 6u);
  EXPECT_EQ(rows[0],
            "name,registered,features,unique_matches,multi_matches,inliers,unique_inliers,"
            "ransac_iterations,ms_words,ms_matching,ms_ransac,ms_refinement,ms_total,cpu_ms_total,"
            "focal_px,error,rejection");
  EXPECT_EQ(rows[1].rfind("query_known.jpg,1,", 0), 0u);
  EXPECT_EQ(rows[3].rfind("query_empty.jpg,0,0,", 0), 0u);
  EXPECT_NE(rows[3].find("no features"), std::string::npos);
  EXPECT_NE(rows[4].find("unusable camera"), std::string::npos);
  // rejection: empty when registered or bad (error says why), else the reason.
  EXPECT_EQ(rows[1].back(), ',');
  EXPECT_EQ(rows[3].back(), ',');
  EXPECT_EQ(rows[5].rfind("query_outliers.jpg,0,", 0), 0u);
  EXPECT_NE(rows[5].back(), ',') << rows[5];
  // Vocabulary given explicitly works too; a different vocabulary is refused.
  EXPECT_EQ(RunLocalizeCli("--map " + f.map + " --queries " + f.queries + " --vocabulary " +
                           f.vocabulary + " --poses " + poses + " --csv " + csv),
            0);
  World other = MakeWorld(5);
  const Files g = WriteWorld(&other, "other");
  EXPECT_EQ(RunLocalizeCli("--map " + f.map + " --queries " + f.queries + " --vocabulary " +
                               g.vocabulary + " --poses " + poses + " --csv " + csv,
                           &out),
            1);
  EXPECT_NE(out.find("checksum"), std::string::npos) << out;
}

TEST(LocalizeTool, BadInputsFailClearly) {
  World w = MakeWorld();
  const Files f = WriteWorld(&w, "bad");
  const std::string poses = testing::ProcessTempFile("bad_poses.txt"),
                    csv = testing::ProcessTempFile("bad_localization.csv");
  std::filesystem::remove(poses);
  std::filesystem::remove(csv);
  std::string out;
  // Map without full points.
  World empty = MakeWorld();
  empty.map.full_xyz.resize(0, 3);
  empty.map.full_descriptor.resize(0, kDescriptorDim);
  empty.map.full_word.clear();
  empty.map.full_image_offsets = {0};
  empty.map.full_image_index.clear();
  const Files e = WriteWorld(&empty, "empty");
  EXPECT_EQ(RunLocalizeCli("--map " + e.map + " --queries " + f.queries + " --poses " + poses +
                               " --csv " + csv,
                           &out),
            1);
  EXPECT_NE(out.find("no full points"), std::string::npos) << out;
  // Corrupt map: truncated file.
  const std::string corrupt = testing::ProcessTempFile("corrupt_map.h5");
  {
    const std::string bytes = ReadText(f.map);
    std::ofstream c(corrupt, std::ios::binary);
    c << bytes.substr(0, bytes.size() / 3);
  }
  EXPECT_EQ(RunLocalizeCli("--map " + corrupt + " --queries " + f.queries + " --poses " + poses +
                               " --csv " + csv,
                           &out),
            1);
  EXPECT_NE(out.find("corrupt_map.h5"), std::string::npos) << out;
  // Queries with 64-wide descriptors.
  const std::string narrow = testing::ProcessTempFile("narrow_queries.h5");
  {
    h5::File file = h5::File::Create(narrow);
    file.WriteAttribute("format_version", int64_t{1});
    file.WriteStrings("queries/name", {"a.jpg"});
    file.Write("queries/width", std::vector<int32_t>{640});
    file.Write("queries/height", std::vector<int32_t>{480});
    file.WriteStrings("queries/camera_model", {"PINHOLE"});
    std::vector<double> params(kMaxCameraParams, NAN);
    params[0] = params[1] = 800;
    params[2] = 320;
    params[3] = 240;
    file.Write<double>("queries/camera_params", {1, kMaxCameraParams}, params.data());
    file.Write("queries/camera_num_params", std::vector<int32_t>{4});
    file.WriteStrings("queries/camera_source", {"known"});
    file.Write("features/offsets", std::vector<int64_t>{0, 1});
    const float kp[2] = {1, 2};
    file.Write<float>("features/keypoint", {1, 2}, kp);
    file.Write("features/scale", std::vector<float>{1});
    file.Write("features/orientation", std::vector<float>{0});
    std::vector<uint8_t> d(64, 1);
    file.Write<uint8_t>("features/descriptor", {1, 64}, d.data());
    file.Close();
  }
  EXPECT_EQ(
      RunLocalizeCli(
          "--map " + f.map + " --queries " + narrow + " --poses " + poses + " --csv " + csv, &out),
      1);
  EXPECT_NE(out.find("features/descriptor"), std::string::npos) << out;
  // No partial outputs after failures.
  EXPECT_FALSE(std::filesystem::exists(poses));
  EXPECT_FALSE(std::filesystem::exists(csv));
  // Usage errors: exit 2.
  EXPECT_EQ(RunLocalizeCli("--map " + f.map, &out), 2);
  EXPECT_EQ(RunLocalizeCli("--map " + f.map + " --queries " + f.queries + " --poses " + poses +
                           " --csv " + csv + " --localization.ratio_test 1.5"),
            2);
  EXPECT_EQ(RunLocalizeCli("--help", &out), 0);
  EXPECT_NE(out.find("--localization.max_num_matches"), std::string::npos);
  EXPECT_EQ(RunLocalizeCli("--print-defaults", &out), 0);
  EXPECT_NE(out.find("localization:\n  mode: hybrid\n"), std::string::npos) << out;
  EXPECT_NE(out.find("  max_num_matches: 100\n"), std::string::npos);
  EXPECT_NE(out.find("  min_num_inliers: 12\n"), std::string::npos);
}

// The in-memory entry (localize_query.h) on one query at a time equals the
// stage's LocalizeAll on the query set, and records one inlier per inlier
// feature with its matched world point.
TEST(LocalizeQuery, EqualsTheStageAndRecordsInliers) {
  const World w = MakeWorld();
  const Localizer localizer(w.map, w.vocabulary, LocalizationOptions());
  const auto expected = localizer.LocalizeAll(w.queries);
  for (int64_t q = 0; q < w.queries.size(); ++q) {
    QueryFeatures query;
    query.name = w.queries.name[q];
    query.camera.model = w.queries.camera_model[q];
    query.camera.width = w.queries.width[q];
    query.camera.height = w.queries.height[q];
    const int np = std::max(0, w.queries.camera_num_params[q]);
    for (int k = 0; k < np; ++k) query.camera.params.push_back(w.queries.camera_params(q, k));
    query.camera_source = w.queries.camera_source[q];
    const int64_t a = w.queries.feature_offsets[q], n = w.queries.NumFeatures(q);
    query.keypoint = w.queries.keypoint.middleRows(a, n);
    query.descriptor = w.queries.descriptor.middleRows(a, n);
    const QueryResult r = LocalizeQuery(localizer, query, q);
    const QueryResult& e = expected[q];
    EXPECT_EQ(r.name, e.name);
    EXPECT_EQ(r.registered, e.registered) << q;
    EXPECT_EQ(r.error, e.error);
    EXPECT_EQ(r.num_inliers, e.num_inliers);
    EXPECT_EQ(r.num_unique_inliers, e.num_unique_inliers);
    EXPECT_EQ(r.num_ransac_iterations, e.num_ransac_iterations);
    EXPECT_EQ(r.cam_from_world.translation, e.cam_from_world.translation);
    EXPECT_EQ(r.inlier_feature, e.inlier_feature);
    ASSERT_EQ(r.inlier_xyz.size(), r.inlier_feature.size());
    if (r.registered) {
      EXPECT_EQ(static_cast<int64_t>(r.inlier_feature.size()), r.num_inliers);
      for (size_t i = 0; i < r.inlier_feature.size(); ++i) {
        EXPECT_LT(r.inlier_feature[i], n);
        // Inliers reproject within the RANSAC threshold (known focal, query 0).
        if (q == 0) {
          const Eigen::Vector3d x = r.cam_from_world.Transform(r.inlier_xyz[i]);
          const Eigen::Vector2d kp =
              query.keypoint.row(r.inlier_feature[i]).cast<double>().transpose();
          QueryCamera camera = query.camera;
          const Eigen::Vector2d projected = camera.NormalizedToImage(x.hnormalized());
          EXPECT_LT((projected - kp).norm(), LocalizationOptions().pose.ransac.max_error + 1e-6);
        }
      }
    }
  }
  // Any row index seeds a lone query, at no cost (a one-row set).
  QueryFeatures first;
  first.camera.model = w.queries.camera_model[0];
  first.camera.width = w.queries.width[0];
  first.camera.height = w.queries.height[0];
  for (int k = 0; k < w.queries.camera_num_params[0]; ++k)
    first.camera.params.push_back(w.queries.camera_params(0, k));
  first.camera_source = w.queries.camera_source[0];
  first.keypoint = w.queries.keypoint.topRows(w.queries.NumFeatures(0));
  first.descriptor = w.queries.descriptor.topRows(w.queries.NumFeatures(0));
  EXPECT_TRUE(LocalizeQuery(localizer, first, int64_t{1} << 40).error.empty());
  QueryFeatures bad;
  bad.keypoint.resize(3, 2);
  bad.descriptor.resize(2, kDescriptorDim);
  EXPECT_THROW(LocalizeQuery(localizer, bad, 0), std::invalid_argument);
  EXPECT_THROW(LocalizeQuery(localizer, QueryFeatures(), -1), std::invalid_argument);
}

}  // namespace
}  // namespace hybridmap
