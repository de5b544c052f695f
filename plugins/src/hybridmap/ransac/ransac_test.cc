// RANSAC, samplers, the multi-match support measurer and hybrid pose
// estimation on synthetic matches.
#include "hybridmap/ransac/ransac.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>

#include "benchmark/problem_generator.h"
#include "hybridmap/estimators/absolute_pose.h"
#include "hybridmap/ransac/sampler.h"
#include "hybridmap/ransac/support_measurer.h"

namespace hybridmap {
namespace {

using testing::MakeHybridProblem;
using testing::MakePinhole;

double CenterError(const CameraPose& a, const CameraPose& b) {
  return (a.Center() - b.Center()).norm();
}

TEST(Estimators, ResidualsAreTheScalarFormulasBitForBit) {
  // 4k + 3 matches (the vector kernel's steps and its tail), some behind the
  // camera; the reference is the formula in the same operation order.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const size_t n = 4 * 50 + 3;
  std::vector<Eigen::Vector2d> x(n);
  std::vector<Eigen::Vector3d> X(n);
  for (size_t i = 0; i < n; ++i) {
    x[i] = Eigen::Vector2d(u(rng), u(rng));
    X[i] = Eigen::Vector3d(u(rng), u(rng), i % 7 == 0 ? -2.0 - u(rng) : 3.0 + u(rng));
  }
  CameraPose pose;
  pose.rotation = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  pose.translation = Eigen::Vector3d(0.1, -0.2, 0.5);
  const double focal = 800.0;
  P3PEstimator estimator(x, X, focal);
  std::vector<double> r;
  estimator.Residuals(pose, &r);
  ASSERT_EQ(r.size(), n);
  const Eigen::Matrix3d& R = pose.rotation;
  const Eigen::Vector3d& t = pose.translation;
  for (size_t i = 0; i < n; ++i) {
    const double* w = X[i].data();
    const double pu = R(0, 0) * w[0] + R(0, 1) * w[1] + R(0, 2) * w[2] + t(0);
    const double pv = R(1, 0) * w[0] + R(1, 1) * w[1] + R(1, 2) * w[2] + t(1);
    const double pz = R(2, 0) * w[0] + R(2, 1) * w[1] + R(2, 2) * w[2] + t(2);
    const double du = pu / pz - x[i].x(), dv = pv / pz - x[i].y();
    const double expected =
        pz > 0.0 ? focal * focal * (du * du + dv * dv) : std::numeric_limits<double>::max();
    EXPECT_EQ(r[i], expected) << "match " << i;
  }
  // The same residuals from the data as columns, for P3P and (focal ratio
  // 1: the same projection) P4Pf.
  const CorrespondenceColumns columns(x.data(), X.data(), n);
  std::vector<double> from_columns;
  P3PEstimator(x.data(), X.data(), n, focal, &columns).Residuals(pose, &from_columns);
  EXPECT_EQ(from_columns, r);
  CameraPoseFocal with_focal;
  with_focal.cam_from_world = pose;
  with_focal.focal = 1.0;
  P4PfEstimator(x.data(), X.data(), n, focal, P4PfOptions{}, &columns)
      .Residuals(with_focal, &from_columns);
  EXPECT_EQ(from_columns, r);
  std::vector<double> packed;
  P4PfEstimator(x, X, focal, P4PfOptions{}).Residuals(with_focal, &packed);
  EXPECT_EQ(packed, r);
  EXPECT_THROW(P3PEstimator(x.data(), X.data(), n - 1, focal, &columns), std::invalid_argument);
}

TEST(RANSACNumTrials, MatchesFormula) {
  // log(0.05) / log(1 - 0.2^3) = 372.97
  EXPECT_EQ(RANSACNumTrials(0.2, 3, 0.95, 10000), 373u);
  EXPECT_EQ(RANSACNumTrialsForSampleProbability(0.008, 0.95, 10000), 373u);
  EXPECT_EQ(RANSACNumTrialsForSampleProbability(0.0, 0.95, 10000), 10000u);
  EXPECT_EQ(RANSACNumTrials(1.0, 3, 0.95, 10000), 1u);
  EXPECT_EQ(RANSACNumTrials(0.0, 3, 0.95, 10000), 10000u);
  EXPECT_EQ(RANSACNumTrials(0.01, 4, 0.95, 10000), 10000u);  // capped at T
}

TEST(RANSACOptions, CheckNamesField) {
  RANSACOptions o;
  o.Check();
  o.min_inlier_ratio = 1.5;
  try {
    o.Check();
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("min_inlier_ratio"), std::string::npos);
  }
  AbsolutePoseOptions a;
  a.refinement.loss = "l2";
  EXPECT_THROW(a.Check(), std::invalid_argument);
}

TEST(MultiMatchSupportMeasurer, FeatureCountsOnce) {
  // Feature 0: unique (datum 0) + multi (1, 2); feature 1: multi (3, 4);
  // feature 2: unique (5).
  MultiMatchSupportMeasurer m({0, 0, 0, 1, 1, 2}, {1, 0, 0, 0, 0, 1});
  EXPECT_EQ(m.MaxSupport(), 3u);
  std::vector<char> mask;
  // All within threshold: 3 features, unique matches preferred, best multi for 1.
  auto s = m.Evaluate({0.5, 0.1, 0.2, 0.9, 0.3, 0.4}, 1.0, &mask);
  EXPECT_EQ(s.num_inliers, 3u);
  EXPECT_EQ(mask, (std::vector<char>{1, 0, 0, 0, 1, 1}));
  // Unique match of feature 0 out, one multi-match in: still counts (via datum 2).
  s = m.Evaluate({5.0, 3.0, 0.2, 9.0, 9.0, 9.0}, 1.0, &mask);
  EXPECT_EQ(s.num_inliers, 1u);
  EXPECT_EQ(mask, (std::vector<char>{0, 0, 1, 0, 0, 0}));
  EXPECT_TRUE(m.IsLeftBetter({3, 1.0}, {2, 0.0}));
  EXPECT_TRUE(m.IsLeftBetter({3, 1.0}, {3, 2.0}));
  EXPECT_THROW(m.Evaluate({1.0}, 1.0, &mask), std::invalid_argument);
}

std::vector<int64_t> RandomCovisibility(std::mt19937* gen, int n, int num_images,
                                        std::vector<int32_t>* images) {
  std::uniform_int_distribution<int> img(0, num_images - 1), len(1, 4);
  std::vector<int64_t> offsets = {0};
  images->clear();
  for (int i = 0; i < n; ++i) {
    std::vector<int32_t> im;
    for (int k = len(*gen); k > 0; --k) im.push_back(img(*gen));
    std::sort(im.begin(), im.end());
    im.erase(std::unique(im.begin(), im.end()), im.end());
    images->insert(images->end(), im.begin(), im.end());
    offsets.push_back(static_cast<int64_t>(images->size()));
  }
  return offsets;
}

// Whether every index of `sample` is marked in `mask` (a clean sample).
bool AllMarked(const std::vector<char>& mask, const std::vector<size_t>& sample) {
  return std::all_of(sample.begin(), sample.end(), [&](size_t i) { return mask[i] != 0; });
}

// Shared observing image, by a scan of both sorted lists (the reference).
bool ShareImage(const std::vector<int64_t>& offsets, const std::vector<int32_t>& images, size_t a,
                size_t b) {
  for (int64_t i = offsets[a]; i < offsets[a + 1]; ++i)
    for (int64_t j = offsets[b]; j < offsets[b + 1]; ++j)
      if (images[i] == images[j]) return true;
  return false;
}

TEST(CovisibilitySampler, DrawsOnlyCovisibleSamples) {
  std::mt19937 gen(5);
  std::vector<int32_t> images;
  const int n = 300;
  const std::vector<int64_t> offsets = RandomCovisibility(&gen, n, 60, &images);
  CovisibilitySampler sampler(offsets, images);
  for (size_t a = 0; a < 40; ++a) {
    for (size_t b = 0; b < static_cast<size_t>(n); ++b) {
      if (a != b) {
        EXPECT_EQ(sampler.CoVisible(a, b), ShareImage(offsets, images, a, b));
      }
    }
  }
  std::mt19937_64 rng(1);
  std::vector<size_t> sample;
  int accepted = 0, dropped = 0;
  std::vector<int> first_hits(n, 0);
  for (int t = 0; t < 20000; ++t) {
    if (!sampler.Sample(3, &rng, &sample)) {
      ++dropped;
      continue;
    }
    ++accepted;
    ASSERT_EQ(sample.size(), 3u);
    ++first_hits[sample[0]];
    EXPECT_NE(sample[0], sample[1]);
    EXPECT_NE(sample[1], sample[2]);
    EXPECT_NE(sample[0], sample[2]);
    EXPECT_TRUE(ShareImage(offsets, images, sample[0], sample[1]));
    EXPECT_TRUE(ShareImage(offsets, images, sample[0], sample[2]));
  }
  std::printf("[CovisibilitySampler] %d accepted, %d dropped of 20000\n", accepted, dropped);
  // Every candidate has partners here (300 points over 60 images): no sample
  // is dropped, and every candidate comes first.
  EXPECT_EQ(dropped, 0);
  for (int h : first_hits) EXPECT_GT(h, 0);
  // An isolated point (no shared image) as the only choice: always dropped.
  CovisibilitySampler isolated({0, 1, 2, 3}, {0, 1, 2});
  for (int t = 0; t < 100; ++t) EXPECT_FALSE(isolated.Sample(2, &rng, &sample));
  // Unsorted images are a programmer error.
  EXPECT_THROW(CovisibilitySampler({0, 2}, {3, 1}), std::invalid_argument);
  EXPECT_THROW(CovisibilitySampler({0, 1}, {3, 4}), std::invalid_argument);
}

// AllInlierProbability is the frequency of all-inlier samples (what the
// RANSAC stopping rule needs of it), for both samplers.
TEST(Samplers, AllInlierProbabilityMatchesTheSampleFrequency) {
  std::mt19937 gen(11);
  std::vector<int32_t> images;
  const int n = 120;
  const std::vector<int64_t> offsets = RandomCovisibility(&gen, n, 40, &images);
  std::vector<char> mask(n, 0);
  // Inliers: the candidates seen by images 0-9 (a co-visible cluster), plus
  // a few scattered ones.
  for (int i = 0; i < n; ++i) {
    bool near = false;
    for (int64_t k = offsets[i]; k < offsets[i + 1]; ++k) near = near || images[k] < 10;
    mask[i] = near || i % 17 == 0;
  }
  mask.resize(n + 50, 1);  // data beyond the candidates (multi-matches) do not count
  CovisibilitySampler covis(offsets, images);
  RandomSampler uniform(n);
  std::mt19937_64 rng(2);
  std::vector<size_t> sample;
  for (const size_t size : {size_t{3}, size_t{4}}) {
    const int trials = 200000;
    int covis_hits = 0, uniform_hits = 0;
    for (int t = 0; t < trials; ++t) {
      if (covis.Sample(size, &rng, &sample) && AllMarked(mask, sample)) ++covis_hits;
      if (uniform.Sample(size, &rng, &sample) && AllMarked(mask, sample)) ++uniform_hits;
    }
    const double pc = covis.AllInlierProbability(mask, size);
    const double pu = uniform.AllInlierProbability(mask, size);
    std::printf(
        "[Samplers] n=%zu: co-visibility %.4f (sampled %.4f), uniform %.4f (sampled %.4f)\n", size,
        pc, covis_hits / double(trials), pu, uniform_hits / double(trials));
    EXPECT_NEAR(covis_hits / double(trials), pc, 0.1 * pc + 1e-3);
    EXPECT_NEAR(uniform_hits / double(trials), pu, 0.1 * pu + 1e-3);
    // The clustered inliers make guided samples far likelier to be clean.
    EXPECT_GT(pc, pu);
  }
  EXPECT_DOUBLE_EQ(AllGoodDrawProbability(10, 100, 3), 10.0 / 100 * 9.0 / 99 * 8.0 / 98);
  EXPECT_EQ(AllGoodDrawProbability(2, 100, 3), 0.0);
}

// Weighted co-visibility sampling (match-quality weights): the first match is
// drawn in proportion to its weight, further ones in proportion among the
// remaining partners, and AllInlierProbability is again the sampled
// frequency of clean samples, for sample sizes 3 and 4 and for weights that
// favour the inliers or the outliers.
TEST(CovisibilitySampler, WeightedDrawsFollowTheWeightsAndTheirProbability) {
  std::mt19937 gen(13);
  std::vector<int32_t> images;
  const int n = 100;
  const std::vector<int64_t> offsets = RandomCovisibility(&gen, n, 30, &images);
  std::vector<char> mask(n, 0);
  for (int i = 0; i < n; ++i) mask[i] = i % 5 == 0;  // 20% inliers
  std::uniform_real_distribution<double> noise(0.5, 1.5);
  for (const double inlier_weight : {8.0, 0.25}) {
    std::vector<double> weights(n);
    for (int i = 0; i < n; ++i) weights[i] = (mask[i] ? inlier_weight : 1.0) * noise(gen);
    CovisibilitySampler weighted(offsets, images, weights);
    CovisibilitySampler uniform(offsets, images);
    std::mt19937_64 rng(3);
    std::vector<size_t> sample;
    for (const size_t size : {size_t{3}, size_t{4}}) {
      const int trials = 200000;
      int hits = 0;
      std::vector<int> first(n, 0);
      for (int t = 0; t < trials; ++t) {
        if (!weighted.Sample(size, &rng, &sample)) continue;
        ++first[sample[0]];
        hits += AllMarked(mask, sample);
        for (size_t k = 1; k < sample.size(); ++k)
          ASSERT_TRUE(weighted.CoVisible(sample[0], sample[k]));
      }
      const double p = weighted.AllInlierProbability(mask, size);
      const double pu = uniform.AllInlierProbability(mask, size);
      std::printf(
          "[CovisibilitySampler] inlier weight %.2f, n=%zu: weighted %.4f (sampled %.4f), "
          "uniform %.4f\n",
          inlier_weight, size, p, hits / double(trials), pu);
      EXPECT_NEAR(hits / double(trials), p, 0.1 * p + 1e-3);
      if (inlier_weight > 1.0) {
        EXPECT_GT(p, 2.0 * pu);
      } else {
        EXPECT_LT(p, pu);
      }
      // The first match follows the weights.
      const double total = std::accumulate(weights.begin(), weights.end(), 0.0);
      for (const int i : {0, 1, 50, 99})
        EXPECT_NEAR(first[i] / double(trials), weights[i] / total, 0.2 * weights[i] / total);
    }
  }
  // Equal weights are the uniform sampler.
  CovisibilitySampler equal(offsets, images, std::vector<double>(n, 2.0));
  CovisibilitySampler uniform(offsets, images);
  for (const size_t size : {size_t{3}, size_t{4}})
    EXPECT_NEAR(equal.AllInlierProbability(mask, size), uniform.AllInlierProbability(mask, size),
                1e-12);
  EXPECT_THROW(CovisibilitySampler(offsets, images, std::vector<double>(n - 1, 1.0)),
               std::invalid_argument);
  std::vector<double> bad(n, 1.0);
  bad[7] = 0.0;
  EXPECT_THROW(CovisibilitySampler(offsets, images, bad), std::invalid_argument);
  bad[7] = std::nan("");
  EXPECT_THROW(CovisibilitySampler(offsets, images, bad), std::invalid_argument);
}

// One-datum "models" (the value of the sampled datum), for the stopping rule.
struct ValueEstimator {
  using M_t = double;
  static constexpr int kMinNumSamples = 1;
  std::vector<double> values;
  size_t NumData() const { return values.size(); }
  void Estimate(const std::vector<size_t>& sample, std::vector<double>* models) const {
    models->assign(1, values[sample[0]]);
  }
  void Residuals(const double& model, std::vector<double>* r) const {
    r->resize(values.size());
    for (size_t i = 0; i < values.size(); ++i) (*r)[i] = (values[i] - model) * (values[i] - model);
  }
};

// Uniform draws, and a given probability that a sample is all inliers.
struct FixedProbabilitySampler {
  RandomSampler uniform;
  double p;
  size_t NumCandidates() const { return uniform.NumCandidates(); }
  bool Sample(size_t n, std::mt19937_64* rng, std::vector<size_t>* sample) {
    return uniform.Sample(n, rng, sample);
  }
  double AllInlierProbability(const std::vector<char>&, size_t) const { return p; }
};

// RANSAC stops by the sampler's probability of an all-inlier sample, not by
// eps^n: once the one consistent model is found, it runs exactly the trials
// that probability needs.
TEST(RANSAC, StopsByTheSamplersAllInlierProbability) {
  ValueEstimator estimator;
  for (int i = 0; i < 100; ++i) estimator.values.push_back(i < 60 ? 5.0 : 100.0 + 10.0 * i);
  InlierSupportMeasurer measurer(estimator.NumData());
  RANSACOptions options;
  options.max_error = 0.5;
  options.min_num_inliers = 0;
  for (const double p : {0.05, 0.5}) {
    FixedProbabilitySampler sampler{RandomSampler(estimator.NumData()), p};
    RANSAC<ValueEstimator, InlierSupportMeasurer, FixedProbabilitySampler> ransac(
        options, estimator, measurer, sampler);
    const auto report = ransac.Estimate();
    ASSERT_TRUE(report.success);
    EXPECT_EQ(report.support.num_inliers, 60u);
    // log(0.05) / log(1 - p): 59 at p = 0.05, 5 at p = 0.5 (the first draw
    // is an inlier with probability 0.6, found well before).
    EXPECT_EQ(report.num_trials, RANSACNumTrialsForSampleProbability(p, 0.95, 10000)) << p;
  }
  EXPECT_EQ(RANSACNumTrialsForSampleProbability(0.05, 0.95, 10000), 59u);
}

struct Stats {
  int ok = 0, total = 0;
  double ms = 0.0;
  size_t trials = 0;
};

void RunHybrid(bool focal_known, bool covis, bool multi, int seeds, Stats* stats,
               double rot_tol_deg = 0.5) {
  for (int seed = 0; seed < seeds; ++seed) {
    std::mt19937 rng(1000 + seed);
    auto problem = MakeHybridProblem(&rng, 100, 0.2, 100, 5, 0.5);
    AbsolutePoseOptions options;
    options.ransac.random_seed = seed;
    options.covisibility_sampling = covis;
    options.use_multi_matches = multi;
    // Guessed camera: focal prior off by 25%.
    const QueryCamera camera = MakePinhole(focal_known ? problem.focal : 1.25 * problem.focal);
    const auto t0 = std::chrono::steady_clock::now();
    const auto result = EstimateAbsolutePoseHybrid(options, problem.matches, camera, focal_known);
    stats->ms +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    stats->trials += result.num_trials;
    ++stats->total;
    const double rot =
        RotationErrorRad(result.cam_from_world.rotation, problem.cam_from_world.rotation) * 180 /
        M_PI;
    const double pos = CenterError(result.cam_from_world, problem.cam_from_world);
    const bool focal_ok = std::abs(result.focal_px - problem.focal) < 0.02 * problem.focal;
    if (result.success && rot < rot_tol_deg && pos < 0.1 && focal_ok &&
        result.num_inliers + 3 >= (multi ? problem.num_inlier_features : 20)) {
      ++stats->ok;
    }
  }
}

TEST(HybridRANSAC, RecoversPoseWith80PercentOutliersAnd5xAmbiguity) {
  for (int known = 1; known >= 0; --known) {
    for (int covis = 1; covis >= 0; --covis) {
      Stats s;
      RunHybrid(known, covis, true, (known || covis) ? 30 : 8, &s);
      std::printf(
          "[HybridRANSAC] %s, %s sampling: %d / %d recovered, mean %.1f trials, mean %.2f ms\n",
          known ? "P3P (known focal)" : "P4Pf (focal prior +25%)",
          covis ? "co-visibility" : "uniform", s.ok, s.total,
          static_cast<double>(s.trials) / s.total, s.ms / s.total);
      EXPECT_GE(s.ok, covis ? s.total : (s.total * 8) / 10);
    }
  }
}

TEST(HybridRANSAC, MultiMatchesAddInliers) {
  std::mt19937 rng(77);
  auto problem = MakeHybridProblem(&rng, 100, 0.2, 100, 5, 0.5);
  AbsolutePoseOptions options;
  const QueryCamera camera = MakePinhole(problem.focal);
  const auto hybrid = EstimateAbsolutePoseHybrid(options, problem.matches, camera, true);
  options.use_multi_matches = false;
  const auto unique_only = EstimateAbsolutePoseHybrid(options, problem.matches, camera, true);
  ASSERT_TRUE(hybrid.success);
  ASSERT_TRUE(unique_only.success);
  std::printf(
      "[HybridRANSAC] inliers: hybrid %zu (unique %zu), unique-only %zu; true inlier features "
      "%zu\n",
      hybrid.num_inliers, hybrid.num_unique_inliers, unique_only.num_inliers,
      problem.num_inlier_features);
  EXPECT_GT(hybrid.num_inliers, unique_only.num_inliers + 20);
  // Inlier mask: at most one datum per feature, and only true inliers.
  std::vector<int> per_feature(400, 0);
  size_t wrong = 0;
  for (size_t i = 0; i < hybrid.inlier_mask.size(); ++i) {
    if (!hybrid.inlier_mask[i]) continue;
    ++per_feature[problem.matches.feature_index[i]];
    if (!problem.is_inlier[i]) ++wrong;
  }
  for (int c : per_feature) EXPECT_LE(c, 1);
  EXPECT_LE(wrong, 3u);
}

TEST(HybridRANSAC, DeterministicForASeed) {
  std::mt19937 rng(9);
  auto problem = MakeHybridProblem(&rng, 80, 0.25, 60, 5, 0.5);
  const QueryCamera camera = MakePinhole(problem.focal);
  for (bool known : {true, false}) {
    AbsolutePoseOptions options;
    options.ransac.random_seed = 123;
    const auto a = EstimateAbsolutePoseHybrid(options, problem.matches, camera, known);
    const auto b = EstimateAbsolutePoseHybrid(options, problem.matches, camera, known);
    EXPECT_EQ(a.num_trials, b.num_trials);
    EXPECT_EQ(a.num_inliers, b.num_inliers);
    EXPECT_EQ(a.inlier_mask, b.inlier_mask);
    EXPECT_EQ(a.cam_from_world.rotation, b.cam_from_world.rotation);
    EXPECT_EQ(a.cam_from_world.translation, b.cam_from_world.translation);
    EXPECT_EQ(a.focal_px, b.focal_px);
  }
}

TEST(HybridRANSAC, HopelessQueryStopsFast) {
  std::mt19937 rng(3);
  // 30 unique matches, all wrong: eps floor = max(0.2, 12 / 30) = 0.4.
  auto problem = MakeHybridProblem(&rng, 30, 0.0, 0, 5, 0.0);
  AbsolutePoseOptions options;
  options.covisibility_sampling = false;
  const auto result =
      EstimateAbsolutePoseHybrid(options, problem.matches, MakePinhole(800.0), true);
  EXPECT_LE(result.num_trials, RANSACNumTrials(0.4, 3, 0.95, 10000));
  EXPECT_LT(result.num_inliers, 12u);
  // Too few unique matches: no trial at all.
  HybridMatches two;
  two.points2D = {{1, 2}, {3, 4}};
  two.points3D = {{1, 2, 3}, {4, 5, 6}};
  two.feature_index = {0, 1};
  two.num_unique = 2;
  const auto none = EstimateAbsolutePoseHybrid(options, two, MakePinhole(800.0), true);
  EXPECT_FALSE(none.success);
  EXPECT_EQ(none.num_trials, 0u);
  // Inconsistent matches are a programmer error.
  two.feature_index.resize(1);
  EXPECT_THROW(EstimateAbsolutePoseHybrid(options, two, MakePinhole(800.0), true),
               std::invalid_argument);
}

// Realistic co-visibility (half of the wrong matches share images with the
// inliers) at the low inlier ratios of compressed maps, default options
// (co-visibility sampling, refinement, acceptance). Correct: rotation within
// 1 deg, centre within 0.1 (scene depths 2-10). Before issue #13 the bound
// assumed >= 20% inliers (373 trials): about 57% correct at 10%, 89% at 15%.
struct RealisticStats {
  int correct = 0, wrong = 0, failed = 0;
  double mean_trials = 0.0;
};

RealisticStats RunRealistic(double ratio, int problems, uint32_t seed, int num_matches = 200) {
  RealisticStats s;
  std::mt19937 rng(seed);
  testing::RealisticProblemOptions po;
  po.inlier_ratio = ratio;
  po.num_matches = num_matches;
  AbsolutePoseOptions options;
  for (int k = 0; k < problems; ++k) {
    const auto p = testing::MakeRealisticProblem(&rng, po);
    options.ransac.random_seed = static_cast<uint64_t>(k);
    const auto r = EstimateAbsolutePoseHybrid(options, p.matches, MakePinhole(p.focal), true);
    s.mean_trials += static_cast<double>(r.num_trials) / problems;
    const bool registered =
        r.success && r.num_inliers >= static_cast<size_t>(options.ransac.min_num_inliers);
    const double rot =
        RotationErrorRad(r.cam_from_world.rotation, p.cam_from_world.rotation) * 180.0 / M_PI;
    if (!registered) {
      ++s.failed;
    } else if (rot <= 1.0 && CenterError(r.cam_from_world, p.cam_from_world) <= 0.1) {
      ++s.correct;
    } else {
      ++s.wrong;
    }
  }
  return s;
}

TEST(RealisticRANSAC, GeneratorSharesImagesBetweenInliersAndOutliers) {
  std::mt19937 rng(4);
  testing::RealisticProblemOptions po;
  const auto p = testing::MakeRealisticProblem(&rng, po);
  ASSERT_EQ(p.matches.points2D.size(), 200u);
  CovisibilitySampler sampler(p.matches.covis_offsets, p.matches.covis_images);
  size_t inliers = 0, outliers_covisible = 0, outliers = 0;
  size_t first_inlier = 0;
  while (!p.is_inlier[first_inlier]) ++first_inlier;
  for (size_t i = 0; i < p.is_inlier.size(); ++i) {
    if (p.is_inlier[i]) {
      ++inliers;
      continue;
    }
    ++outliers;
    outliers_covisible += sampler.CoVisible(first_inlier, i) ? 1 : 0;
  }
  EXPECT_EQ(inliers, 20u);
  // No oracle: a good share of the wrong matches passes the co-visibility test.
  EXPECT_GT(outliers_covisible, outliers / 5);
}

TEST(RealisticRANSAC, LowInlierRatiosAtTheDefaults) {
  for (const double ratio : {0.1, 0.15, 0.2, 0.3}) {
    const int problems = 100;
    const auto s = RunRealistic(ratio, problems, 500 + static_cast<uint32_t>(100 * ratio));
    std::printf(
        "[RealisticRANSAC] %.0f%% inliers of 200: %d correct, %d wrong, %d failed of %d; mean %.0f "
        "trials\n",
        100 * ratio, s.correct, s.wrong, s.failed, problems, s.mean_trials);
    EXPECT_GE(s.correct, 99) << "ratio " << ratio;
    EXPECT_EQ(s.wrong, 0) << "ratio " << ratio;
  }
}

TEST(RealisticRANSAC, NeverRegistersAWrongPose) {
  // Too few correct matches to register (0, 6 and 10 of 200 < 12), and 100
  // matches with none correct: every registration would be a wrong pose.
  for (const double ratio : {0.0, 0.03, 0.05}) {
    const auto s = RunRealistic(ratio, 30, 900 + static_cast<uint32_t>(100 * ratio));
    EXPECT_EQ(s.correct + s.wrong, 0) << "ratio " << ratio;
  }
  const auto s = RunRealistic(0.0, 30, 977, 100);
  EXPECT_EQ(s.correct + s.wrong, 0);
  // Hybrid data: 100 unique matches with 6 correct, 200 features with 5
  // multi-matches each, none correct (1,100 data for chance agreements), known
  // and unknown focal.
  int registered = 0;
  for (int k = 0; k < 20; ++k) {
    std::mt19937 rng(3000 + k);
    const auto p = MakeHybridProblem(&rng, 100, 0.06, 200, 5, 0.0, 800.0, 1.0);
    for (const bool known : {true, false}) {
      AbsolutePoseOptions options;
      options.ransac.random_seed = static_cast<uint64_t>(k);
      const auto r = EstimateAbsolutePoseHybrid(options, p.matches, MakePinhole(p.focal), known);
      registered += r.success && r.num_inliers >= 12 ? 1 : 0;
      if (r.success)
        std::printf("[RealisticRANSAC] wrong pose accepted with %zu inliers\n", r.num_inliers);
    }
  }
  EXPECT_EQ(registered, 0);
}

TEST(RealisticRANSAC, UnknownFocalFarFromThePrior) {
  // Guessed camera whose focal is 0.1x-10x off (the closed-form P4Pf has no
  // search range), 30% inliers of 200, realistic co-visibility.
  for (const double factor : {0.1, 0.5, 2.0, 10.0}) {
    std::mt19937 rng(7000 + static_cast<uint32_t>(10 * factor));
    testing::RealisticProblemOptions po;
    po.inlier_ratio = 0.3;
    int correct = 0, wrong = 0;
    const int problems = 20;
    for (int k = 0; k < problems; ++k) {
      const auto p = testing::MakeRealisticProblem(&rng, po);
      AbsolutePoseOptions options;
      options.ransac.random_seed = static_cast<uint64_t>(k);
      const auto r =
          EstimateAbsolutePoseHybrid(options, p.matches, MakePinhole(p.focal / factor), false);
      const bool ok =
          RotationErrorRad(r.cam_from_world.rotation, p.cam_from_world.rotation) < M_PI / 180 &&
          CenterError(r.cam_from_world, p.cam_from_world) < 0.1 &&
          std::abs(r.focal_px - p.focal) < 0.02 * p.focal;
      if (r.success) (ok ? correct : wrong) += 1;
    }
    std::printf(
        "[RealisticRANSAC] unknown focal, prior = true / %.1f: %d correct, %d wrong of %d\n",
        factor, correct, wrong, problems);
    EXPECT_GE(correct, problems - 1) << "factor " << factor;
    EXPECT_EQ(wrong, 0) << "factor " << factor;
  }
}

TEST(PoseAcceptance, SpreadCheiralityAndFocal) {
  std::mt19937 rng(8);
  auto problem = testing::MakePoseProblem(40, &rng, 800.0, 0.0, 0.28);
  std::vector<Eigen::Vector2d> px(problem.points2D.size());
  for (size_t i = 0; i < px.size(); ++i)
    px[i] = problem.points2D[i] + Eigen::Vector2d(320.0, 240.0);
  const QueryCamera camera = MakePinhole(800.0);
  AbsolutePoseOptions options;
  std::vector<char> mask(px.size(), 1);
  EXPECT_EQ(CheckPoseAcceptance(options, camera, px, problem.points3D, mask, 40, 3,
                                problem.cam_from_world, 1.0),
            "");
  // Too few inliers.
  EXPECT_NE(CheckPoseAcceptance(options, camera, px, problem.points3D, mask, 11, 3,
                                problem.cam_from_world, 1.0)
                .find("inliers"),
            std::string::npos);
  // Inliers in one small patch (a line of keypoints 200 px long, 1 px wide).
  std::vector<Eigen::Vector2d> patch = px;
  for (size_t i = 0; i < patch.size(); ++i)
    patch[i] = Eigen::Vector2d(100.0 + 5.0 * i, 200.0 + (i % 2));
  EXPECT_NE(CheckPoseAcceptance(options, camera, patch, problem.points3D, mask, 40, 3,
                                problem.cam_from_world, 1.0)
                .find("spread"),
            std::string::npos);
  options.min_inlier_spread = 0.0;
  options.max_rotation_uncertainty_deg = 0.0;  // the patch is not where the points project
  EXPECT_EQ(CheckPoseAcceptance(options, camera, patch, problem.points3D, mask, 40, 3,
                                problem.cam_from_world, 1.0),
            "");
  options.max_rotation_uncertainty_deg = AbsolutePoseOptions().max_rotation_uncertainty_deg;
  // An inlier behind the camera.
  std::vector<Eigen::Vector3d> behind = problem.points3D;
  behind[3] = problem.cam_from_world.rotation.transpose() *
              (Eigen::Vector3d(0.1, 0.1, -3.0) - problem.cam_from_world.translation);
  EXPECT_NE(
      CheckPoseAcceptance(options, camera, px, behind, mask, 40, 3, problem.cam_from_world, 1.0)
          .find("cheirality"),
      std::string::npos);
  // Focal outside [p4pf.min_focal, p4pf.max_focal] of the prior.
  EXPECT_NE(CheckPoseAcceptance(options, camera, px, problem.points3D, mask, 40, 4,
                                problem.cam_from_world, options.p4pf.max_focal * 1.5)
                .find("focal"),
            std::string::npos);
  options.min_inlier_spread = 1.5;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

// A pose resting on one inlier: 11 inliers on a small planar patch (about 40 px
// across at 1,500 px focal, like the front of templeRing's temple at 0.6 m)
// leave the rotation nearly free, and one more point pins it.
TEST(PoseAcceptance, DeterminacyRejectsAPosePinnedByOneInlier) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> on_patch(-0.008, 0.008);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 11; ++i) points.emplace_back(on_patch(rng), on_patch(rng), 0.6);
  CameraPose pose;  // identity: the camera looks down +z at the patch
  std::vector<Eigen::Vector3d> pinned = points;
  pinned.emplace_back(0.03, -0.04, 0.66);
  std::vector<Eigen::Vector3d> braced = pinned;
  braced.emplace_back(-0.04, 0.03, 0.55);
  braced.emplace_back(0.04, 0.04, 0.7);
  const double focal = 1500.0;
  const auto all = [](const std::vector<Eigen::Vector3d>& x) {
    return std::vector<char>(x.size(), 1);
  };
  const double patch_only = LeaveOneOutRotationStdDeg(pose, focal, points, all(points));
  const double one_pin = LeaveOneOutRotationStdDeg(pose, focal, pinned, all(pinned));
  const double three_pins = LeaveOneOutRotationStdDeg(pose, focal, braced, all(braced));
  std::printf("[Determinacy] patch %.2f, patch + 1 point %.2f, patch + 3 points %.2f deg\n",
              patch_only, one_pin, three_pins);
  AbsolutePoseOptions options;
  // The largest deviation at 1 px that a pose fitting its inliers exactly may have.
  const double tight = options.max_rotation_uncertainty_deg / kMinReprojectionNoisePx;
  EXPECT_GT(patch_only, tight);
  EXPECT_GT(one_pin, tight);
  EXPECT_LT(three_pins, tight);
  // Outliers of the mask and points behind the camera do not count.
  std::vector<char> mask = all(braced);
  mask[12] = mask[13] = 0;
  EXPECT_DOUBLE_EQ(LeaveOneOutRotationStdDeg(pose, focal, braced, mask), one_pin);
  EXPECT_EQ(LeaveOneOutRotationStdDeg(pose, focal, {braced.begin(), braced.begin() + 3},
                                      std::vector<char>(3, 1)),
            std::numeric_limits<double>::infinity());

  const QueryCamera camera = MakePinhole(focal);
  std::vector<Eigen::Vector2d> px;
  for (const Eigen::Vector3d& x : pinned)
    px.push_back(focal * x.hnormalized() + Eigen::Vector2d(320.0, 240.0));
  options.ransac.min_num_inliers = 12;
  options.min_inlier_spread = 0.0;
  EXPECT_NE(CheckPoseAcceptance(options, camera, px, pinned, all(pinned), 12, 3, pose, 1.0)
                .find("determinacy"),
            std::string::npos);
  options.max_rotation_uncertainty_deg = 0.0;  // disabled
  EXPECT_EQ(CheckPoseAcceptance(options, camera, px, pinned, all(pinned), 12, 3, pose, 1.0), "");
  options.max_rotation_uncertainty_deg = -1.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

// The determinacy check scales the deviation by the noise the inliers show:
// the braced patch passes when the pose fits it exactly and is refused when
// its keypoints sit 2 px off the pose's projections.
TEST(PoseAcceptance, DeterminacyScalesWithTheInliersReprojectionNoise) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> on_patch(-0.008, 0.008);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 11; ++i) points.emplace_back(on_patch(rng), on_patch(rng), 0.6);
  points.emplace_back(0.03, -0.04, 0.66);
  points.emplace_back(-0.04, 0.03, 0.55);
  points.emplace_back(0.04, 0.04, 0.7);
  const double focal = 1500.0;
  const QueryCamera camera = MakePinhole(focal);
  const CameraPose pose;
  const std::vector<char> mask(points.size(), 1);
  std::vector<Eigen::Vector2d> exact, off;
  for (size_t i = 0; i < points.size(); ++i) {
    exact.push_back(focal * points[i].hnormalized() + Eigen::Vector2d(320.0, 240.0));
    off.push_back(exact.back() + Eigen::Vector2d(i % 2 ? 2.0 : -2.0, 0.0));
  }
  const double n = static_cast<double>(points.size());
  EXPECT_NEAR(InlierReprojectionNoisePx(camera, exact, points, mask, pose, 1.0), 0.0, 1e-9);
  EXPECT_NEAR(InlierReprojectionNoisePx(camera, off, points, mask, pose, 1.0),
              2.0 * std::sqrt(n / (2.0 * n - 6.0)), 1e-9);
  // Outliers of the mask do not count, nor do 3 inliers or fewer (no redundancy).
  std::vector<char> first_four(points.size(), 0);
  std::fill(first_four.begin(), first_four.begin() + 4, 1);
  EXPECT_NEAR(InlierReprojectionNoisePx(camera, off, points, first_four, pose, 1.0),
              2.0 * std::sqrt(4.0 / 2.0), 1e-9);
  EXPECT_EQ(InlierReprojectionNoisePx(camera, off, points, {1, 1, 1}, pose, 1.0), 0.0);

  AbsolutePoseOptions options;
  options.ransac.min_num_inliers = 12;
  options.min_inlier_spread = 0.0;
  EXPECT_EQ(CheckPoseAcceptance(options, camera, exact, points, mask, 14, 3, pose, 1.0), "");
  const std::string loose =
      CheckPoseAcceptance(options, camera, off, points, mask, 14, 3, pose, 1.0);
  EXPECT_NE(loose.find("determinacy"), std::string::npos) << loose;
  EXPECT_NE(loose.find("px reprojection noise"), std::string::npos) << loose;
}

TEST(RefineAndRecount, KeepsTheBetterModelAndRecountsForeignSupport) {
  std::mt19937 rng(12);
  auto problem = MakeHybridProblem(&rng, 100, 0.3, 0, 1, 0.0, 800.0, 1.0);
  const QueryCamera camera = MakePinhole(800.0);
  const auto& m = problem.matches;
  std::vector<Eigen::Vector2d> x(m.points2D.size());
  for (size_t i = 0; i < x.size(); ++i) x[i] = camera.ImageToNormalized(m.points2D[i]);
  P3PEstimator estimator(x, m.points3D, 800.0);
  InlierSupportMeasurer measurer(x.size());
  const double max_sq = 10.0;
  // A perturbed pose: RANSAC-like support on the true inliers, then refined.
  CameraPose model = problem.cam_from_world;
  model.translation += Eigen::Vector3d(0.01, -0.01, 0.02);
  std::vector<double> residuals;
  estimator.Residuals(model, &residuals);
  std::vector<char> mask;
  InlierSupport support = measurer.Evaluate(residuals, max_sq, &mask);
  const size_t before = support.num_inliers;
  PoseRefinementOptions refinement;
  EXPECT_TRUE(RefineAndRecount(refinement, max_sq, x, m.points3D, estimator, measurer, 800.0, false,
                               true, &model, &support, &mask));
  EXPECT_GE(support.num_inliers, before);
  EXPECT_GE(support.num_inliers, 28u);
  EXPECT_LT(CenterError(model, problem.cam_from_world), 0.05);
  // Foreign support (support_is_current = false) with a mask too small to
  // refine on: the model is recounted.
  std::vector<char> tiny(x.size(), 0);
  tiny[0] = 1;
  InlierSupport foreign;
  foreign.num_inliers = 99;
  CameraPose same = model;
  EXPECT_FALSE(RefineAndRecount(refinement, max_sq, x, m.points3D, estimator, measurer, 800.0,
                                false, false, &same, &foreign, &tiny));
  EXPECT_EQ(foreign.num_inliers, support.num_inliers);
}

TEST(HybridRANSAC, GenericDLTEstimatorWithInlierSupport) {
  std::mt19937 rng(21);
  auto problem = testing::MakePoseProblem(60, &rng, 700.0, 0.3);
  std::vector<Eigen::Vector2d> x = problem.points2D;
  std::uniform_real_distribution<double> u(-300.0, 300.0);
  for (int i = 30; i < 60; ++i) x[i] = Eigen::Vector2d(u(rng), u(rng));  // 50% outliers
  P6PDLTEstimator estimator(x, problem.points3D);
  InlierSupportMeasurer measurer(x.size());
  RandomSampler sampler(x.size());
  RANSACOptions options;
  options.min_inlier_ratio = 0.0;
  RANSAC<P6PDLTEstimator, InlierSupportMeasurer, RandomSampler> ransac(options, estimator, measurer,
                                                                       sampler);
  const auto report = ransac.Estimate();
  ASSERT_TRUE(report.success);
  EXPECT_GE(report.support.num_inliers, 28u);
  Eigen::Matrix3d K;
  CameraPose pose;
  ASSERT_TRUE(DecomposeProjectionMatrix(report.model, &K, &pose));
  EXPECT_NEAR(K(0, 0), 700.0, 20.0);
  EXPECT_LT(RotationErrorRad(pose.rotation, problem.cam_from_world.rotation), 0.02);
}

}  // namespace
}  // namespace hybridmap
