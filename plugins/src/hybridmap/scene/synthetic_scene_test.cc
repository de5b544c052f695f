#include "hybridmap/scene/synthetic_scene.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "hybridmap/testing/test_util.h"

namespace hybridmap {
namespace {

TEST(SyntheticScene, GeometryIsConsistent) {
  SyntheticSceneOptions o = SyntheticSceneOptions::Small(3000, 40);
  o.keypoint_noise = 0.0;
  const Scene scene = GenerateSyntheticScene(o);
  EXPECT_NO_THROW(scene.Validate("synthetic"));
  EXPECT_EQ(scene.points.size(), 3000);
  EXPECT_EQ(scene.images.size(), 40);
  for (int64_t p = 0; p < scene.points.size(); ++p) {
    const int64_t begin = scene.tracks.offsets[p], end = scene.tracks.offsets[p + 1];
    ASSERT_GE(end - begin, o.min_track_length);
    for (int64_t k = begin; k < end; ++k) {
      if (k > begin) {
        EXPECT_LT(scene.tracks.image_index[k - 1], scene.tracks.image_index[k]);
      }
      const int i = scene.tracks.image_index[k];
      const auto q = scene.images.qvec.row(i);
      const Eigen::Quaterniond rotation(q(0), q(1), q(2), q(3));
      const Eigen::Vector3d x =
          rotation * scene.points.xyz.row(p).transpose() + scene.images.tvec.row(i).transpose();
      ASSERT_GT(x.z(), 0);
      const int c = scene.images.camera_index[i];
      const double f = scene.cameras.params(c, 0), cx = scene.cameras.params(c, 1),
                   cy = scene.cameras.params(c, 2);
      const Eigen::Vector2d uv(f * x.x() / x.z() + cx, f * x.y() / x.z() + cy);
      EXPECT_NEAR(uv.x(), scene.tracks.keypoint(k, 0), 1e-2);
      EXPECT_NEAR(uv.y(), scene.tracks.keypoint(k, 1), 1e-2);
      EXPECT_GE(scene.tracks.keypoint(k, 0), 0);
      EXPECT_LE(scene.tracks.keypoint(k, 0), scene.cameras.width[c]);
      EXPECT_LE(scene.tracks.keypoint(k, 1), scene.cameras.height[c]);
    }
  }
}

TEST(SyntheticScene, LongTailedTracksAndSimilarObservations) {
  SyntheticSceneOptions o = SyntheticSceneOptions::Small(20000, 400);
  o.threads = 2;
  const Scene scene = GenerateSyntheticScene(o);
  std::vector<int64_t> lengths(scene.points.size());
  for (int64_t p = 0; p < scene.points.size(); ++p) {
    lengths[p] = scene.tracks.offsets[p + 1] - scene.tracks.offsets[p];
  }
  const double mean = static_cast<double>(scene.tracks.num_observations()) / lengths.size();
  EXPECT_NEAR(mean, o.mean_track_length, 0.6);
  const int64_t two = std::count(lengths.begin(), lengths.end(), 2);
  EXPECT_GT(two, lengths.size() * 0.3);                              // most tracks are short ...
  EXPECT_GT(*std::max_element(lengths.begin(), lengths.end()), 50);  // ... a few long
  // Two observations of a point are much closer than two unrelated points.
  double same = 0, other = 0;
  for (int p = 0; p < 1000; ++p) {
    const int64_t o0 = scene.tracks.offsets[p];
    const int64_t o1 = scene.tracks.offsets[p + 1000];
    same += (scene.tracks.descriptor.row(o0).cast<float>() -
             scene.tracks.descriptor.row(o0 + 1).cast<float>())
                .norm();
    other += (scene.tracks.descriptor.row(o0).cast<float>() -
              scene.tracks.descriptor.row(o1).cast<float>())
                 .norm();
  }
  EXPECT_LT(same / 1000, 0.5 * other / 1000);
  EXPECT_NEAR(scene.tracks.descriptor.row(0).cast<float>().norm(), 512, 5);
}

TEST(SyntheticScene, DeterministicAcrossThreadCounts) {
  SyntheticSceneOptions o = SyntheticSceneOptions::Small(2000, 30);
  o.threads = 1;
  const Scene a = GenerateSyntheticScene(o);
  o.threads = 3;
  const Scene b = GenerateSyntheticScene(o);
  EXPECT_EQ(a.tracks.offsets, b.tracks.offsets);
  EXPECT_EQ(a.tracks.descriptor, b.tracks.descriptor);
  EXPECT_EQ(a.tracks.keypoint, b.tracks.keypoint);
  EXPECT_EQ(a.points.xyz, b.points.xyz);
  o.seed = 1;
  // Sizes first: Eigen's != of matrices of different sizes is out of bounds
  // (an assertion in the sanitizer build, which keeps Eigen's asserts).
  const Scene c = GenerateSyntheticScene(o);
  EXPECT_TRUE(c.tracks.descriptor.rows() != a.tracks.descriptor.rows() ||
              c.tracks.descriptor != a.tracks.descriptor);
}

TEST(SyntheticScene, TrackLengthExponentHitsMean) {
  const double alpha = SolveTrackLengthExponent(5.09, 2, 400);
  double num = 0, den = 0;
  for (int L = 2; L <= 400; ++L) {
    num += L * std::pow(L, -alpha);
    den += std::pow(L, -alpha);
  }
  EXPECT_NEAR(num / den, 5.09, 1e-6);
}

TEST(SyntheticScene, OptionsCheck) {
  SyntheticSceneOptions o;
  o.num_images = 1;
  testing::ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"num_images"});
  o = SyntheticSceneOptions();
  o.mean_track_length = 1.0;
  testing::ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"mean_track_length"});
}

TEST(SyntheticQueries, VisibleFeaturesProjectAndLookLikeTheirPoints) {
  SyntheticSceneOptions so = SyntheticSceneOptions::Small(12000, 40);
  so.threads = 2;
  const Scene scene = GenerateSyntheticScene(so);
  SyntheticQueryOptions qo;
  qo.num_queries = 6;
  const SyntheticQueries sq = GenerateSyntheticQueries(scene, so, qo);
  const QuerySet& set = sq.queries;
  ASSERT_EQ(set.size(), 6);
  ASSERT_EQ(sq.ground_truth.size(), 6);
  for (int64_t q = 0; q < set.size(); ++q) {
    const int64_t F = set.NumFeatures(q);
    EXPECT_GE(F, qo.min_features);
    EXPECT_LE(F, qo.max_features);
    const int64_t V = sq.visible_offsets[q + 1] - sq.visible_offsets[q];
    // All candidates are observed when there are fewer than wanted.
    EXPECT_EQ(
        V, std::min<int64_t>(sq.num_candidates[q], std::llround(F * (1.0 - qo.clutter_fraction))));
    EXPECT_GT(V, 200);
    const auto qv = sq.ground_truth.qvec.row(q);
    const Eigen::Matrix3d R = Eigen::Quaterniond(qv(0), qv(1), qv(2), qv(3)).toRotationMatrix();
    const Eigen::Vector3d t = sq.ground_truth.tvec.row(q).transpose();
    const double f = set.camera_params(q, 0), cx = set.camera_params(q, 1),
                 cy = set.camera_params(q, 2);
    // Each visible point has a feature at its projection whose descriptor is as
    // close to the point's observations as two observations are to each other.
    const int64_t begin = set.feature_offsets[q];
    int found = 0;
    double same = 0;
    for (int64_t k = sq.visible_offsets[q]; k < sq.visible_offsets[q] + 20; ++k) {
      const int64_t p = sq.visible_point[k];
      const Eigen::Vector3d x = R * scene.points.xyz.row(p).transpose() + t;
      ASSERT_GT(x.z(), 0);
      const Eigen::Vector2d uv(f * x.x() / x.z() + cx, f * x.y() / x.z() + cy);
      for (int64_t i = begin; i < begin + F; ++i) {
        if ((set.keypoint.row(i).cast<double>().transpose() - uv).norm() > 4 * so.keypoint_noise)
          continue;
        const double d = (set.descriptor.row(i).cast<float>() -
                          scene.tracks.descriptor.row(scene.tracks.offsets[p]).cast<float>())
                             .norm();
        if (d > 300) continue;  // another feature at the same pixel
        ++found;
        same += d;
        break;
      }
    }
    EXPECT_EQ(found, 20);
    EXPECT_LT(same / 20, 250);
    EXPECT_EQ(set.camera_source[q], "exif");
  }
}

TEST(SyntheticQueries, ArcsAreNestedAndHoldTheVisiblePoints) {
  SyntheticSceneOptions so = SyntheticSceneOptions::Small(20000, 80);
  const Scene scene = GenerateSyntheticScene(so);
  SyntheticQueryOptions qo;
  qo.num_queries = 4;
  const SyntheticQueries sq = GenerateSyntheticQueries(scene, so, qo);
  const int centre = so.num_images / 2, half = qo.query_arc + qo.visibility_window + 1;
  const Scene small = SyntheticSceneArc(scene, centre, half);
  const Scene wide = SyntheticSceneArc(scene, centre, half + 10);
  EXPECT_NO_THROW(small.Validate("arc"));
  EXPECT_EQ(small.images.size(), 2 * half + 1);
  EXPECT_EQ(small.points.size(), CountSyntheticSceneArcPoints(scene, centre, half));
  EXPECT_LT(small.points.size(), wide.points.size());
  std::vector<int64_t> small_rows, wide_rows;
  for (int64_t id : small.points.point3D_id) small_rows.push_back(id - 1);
  for (int64_t id : wide.points.point3D_id) wide_rows.push_back(id - 1);
  EXPECT_TRUE(
      std::includes(wide_rows.begin(), wide_rows.end(), small_rows.begin(), small_rows.end()));
  std::vector<int64_t> visible = sq.visible_point;
  std::sort(visible.begin(), visible.end());
  visible.erase(std::unique(visible.begin(), visible.end()), visible.end());
  EXPECT_TRUE(std::includes(small_rows.begin(), small_rows.end(), visible.begin(), visible.end()));
  const Scene all = SyntheticSceneArc(scene, centre, so.num_images / 2);
  EXPECT_EQ(all.points.size(), scene.points.size());
  EXPECT_EQ(all.tracks.descriptor, scene.tracks.descriptor);
}

TEST(SyntheticQueries, OptionsCheck) {
  SyntheticQueryOptions o;
  o.clutter_fraction = 1.5;
  testing::ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"clutter_fraction"});
  o = SyntheticQueryOptions();
  o.max_features = 10;
  testing::ExpectThrowWith<std::invalid_argument>([&] { o.Check(); }, {"max_features"});
  const SyntheticSceneOptions so = SyntheticSceneOptions::Small(500, 20);
  const Scene scene = GenerateSyntheticScene(so);
  testing::ExpectThrowWith<std::invalid_argument>(
      [&] { GenerateSyntheticQueries(scene, so, SyntheticQueryOptions()); },
      {"query_arc", "20 images"});
}

}  // namespace
}  // namespace hybridmap
