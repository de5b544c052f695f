#include "hybridmap/compression/compression.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <sstream>

#include "hybridmap/compression/map_builder.h"
#include "hybridmap/compression/map_file.h"
#include "hybridmap/io/hdf5.h"
#include "hybridmap/io/hdf5_small.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/words.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/stages/assign_words.h"
#include "hybridmap/stages/average_descriptors.h"
#include "hybridmap/stages/compress.h"
#include "hybridmap/stages/train_vocabulary.h"
#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

// One observation: image and pixel position.
struct Obs {
  int32_t image;
  float x, y;
};

// A problem from explicit tracks; every image is 100 x 100 pixels, so with
// q = 4 the cells are [0,50) x [0,50) = 0, [50,100) x [0,50) = 1, ... .
CompressionProblem MakeProblem(const std::vector<std::vector<Obs>>& tracks,
                               const std::vector<int32_t>& words, int32_t num_images,
                               int32_t num_words) {
  CompressionProblem problem;
  std::vector<float> xy;
  problem.tracks.offsets = {0};
  for (const auto& track : tracks) {
    for (const Obs& o : track) {
      problem.tracks.image_index.push_back(o.image);
      xy.push_back(o.x);
      xy.push_back(o.y);
    }
    problem.tracks.offsets.push_back(static_cast<int64_t>(problem.tracks.image_index.size()));
  }
  problem.tracks.keypoint = Eigen::Map<RowMatrix<float, 2>>(xy.data(), xy.size() / 2, 2);
  problem.image_size.assign(num_images, Eigen::Vector2i(100, 100));
  problem.point_word = words;
  problem.num_words = num_words;
  problem.Check();
  return problem;
}

// Random scene: geometric track lengths (mean ~4), random cells and words,
// random descriptors.
CompressionProblem RandomProblem(int num_points, int num_images, int num_words, uint32_t seed) {
  std::mt19937 rng(seed);
  std::geometric_distribution<int> extra(0.35);
  std::uniform_int_distribution<int> image(0, num_images - 1);
  std::uniform_real_distribution<float> pixel(0.f, 100.f);
  std::uniform_int_distribution<int> word(0, num_words - 1);
  std::uniform_int_distribution<int> byte(0, 255);
  CompressionProblem problem;
  std::vector<float> xy;
  problem.tracks.offsets = {0};
  problem.point_descriptor.resize(num_points, kDescriptorDim);
  for (int p = 0; p < num_points; ++p) {
    const int len = std::min(num_images, 2 + extra(rng));
    std::set<int> images;
    while (static_cast<int>(images.size()) < len) images.insert(image(rng));
    for (const int i : images) {
      problem.tracks.image_index.push_back(i);
      xy.push_back(pixel(rng));
      xy.push_back(pixel(rng));
    }
    problem.tracks.offsets.push_back(static_cast<int64_t>(problem.tracks.image_index.size()));
    problem.point_word.push_back(word(rng));
    for (int d = 0; d < kDescriptorDim; ++d) {
      problem.point_descriptor(p, d) = static_cast<uint8_t>(byte(rng));
    }
  }
  problem.tracks.keypoint = Eigen::Map<RowMatrix<float, 2>>(xy.data(), xy.size() / 2, 2);
  problem.image_size.assign(num_images, Eigen::Vector2i(100, 100));
  problem.num_words = num_words;
  problem.Check();
  return problem;
}

// Simple costs that make budgets easy to reason about.
PointCosts UnitCosts() {
  PointCosts costs;
  costs.full_point_bytes = 100;
  costs.image_ref_bytes = 0;
  costs.compressed_point_bytes = 10;
  return costs;
}

PointCosts LayoutLikeCosts() {
  PointCosts costs;
  costs.full_point_bytes = 164;
  costs.image_ref_bytes = 4;
  costs.compressed_point_bytes = 28;
  return costs;
}

int64_t FullCost(const CompressionProblem& problem, const PointCosts& costs, int64_t p) {
  return costs.full_point_bytes + costs.image_ref_bytes * CountObservingImages(problem)[p];
}

std::set<int64_t> AsSet(const std::vector<int64_t>& v) {
  return std::set<int64_t>(v.begin(), v.end());
}

CompressionOptions Options(CompressionMethod method) {
  CompressionOptions options;
  options.method = method;
  return options;
}

TEST(CompressionOptions, CheckNamesField) {
  const auto expect_field = [](CompressionOptions options, const char* field) {
    try {
      options.Check();
      FAIL() << "no exception for " << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  CompressionOptions o;
  EXPECT_NO_THROW(o.Check());
  o.budget = 0;
  expect_field(o, "budget");
  o = {};
  o.budget = 1;
  expect_field(o, "budget");
  o = {};
  o.cells_per_image = 0;
  expect_field(o, "cells_per_image");
  o = {};
  o.min_cell_points = -1;
  expect_field(o, "min_cell_points");
  o = {};
  o.K = -1;
  expect_field(o, "K");
  o = {};
  o.beta = 0;
  expect_field(o, "beta");
  o = {};
  o.full_share = 1.5;
  expect_field(o, "full_share");
  o = {};
  o.kcd_distance = 0;
  expect_field(o, "kcd_distance");
  EXPECT_THROW(CompressionMethodFromName("bogus"), std::invalid_argument);
  EXPECT_EQ(CompressionMethodFromName("kcd"), CompressionMethod::kKCD);
}

// compression.budget: a fraction, a percentage or a size (decimal kB/MB/GB,
// binary KiB/MiB/GiB).
TEST(CompressionBudget, ParsesFractionsPercentagesAndSizes) {
  const auto fraction = [](const std::string& text) { return ParseBudget(text).fraction; };
  const auto bytes = [](const std::string& text) { return ParseBudget(text).bytes; };
  EXPECT_DOUBLE_EQ(fraction("0.015"), 0.015);
  EXPECT_DOUBLE_EQ(fraction(" 1.5e-2 "), 0.015);
  EXPECT_DOUBLE_EQ(fraction(".5"), 0.5);
  EXPECT_DOUBLE_EQ(fraction("1.5%"), 0.015);
  EXPECT_EQ(ParseBudget("0.015").bytes, 0);
  EXPECT_EQ(bytes("200000B"), 200000);
  EXPECT_EQ(bytes("50kB"), 50000);
  EXPECT_EQ(bytes("50KB"), 50000);
  EXPECT_EQ(bytes("50 kB"), 50000);
  EXPECT_EQ(bytes("1.5MB"), 1500000);
  EXPECT_EQ(bytes("2GB"), 2000000000);
  EXPECT_EQ(bytes("64KiB"), 65536);
  EXPECT_EQ(bytes("1.5MiB"), 1572864);
  EXPECT_EQ(bytes("1GiB"), 1073741824);
  EXPECT_EQ(ParseBudget("50kB").fraction, 0);
  CompressionOptions o;
  o.SetBudget("50kB");
  EXPECT_EQ(o.budget_size_bytes, 50000);
  EXPECT_EQ(o.budget, 0);
  o.Check();
  EXPECT_EQ(o.BudgetText(), "50000B");
  o.SetBudget("0.015");
  EXPECT_EQ(o.BudgetText(), "0.015");
  EXPECT_EQ(o.budget_size_bytes, 0);
  o.Check();
}

TEST(CompressionBudget, ErrorsNameTheFieldAndTheText) {
  for (const std::string bad : {"",     "0",    "1",    "1.5",   "200000", "-0.1",      "-5kB",
                                "0%",   "100%", "50kb", "50 mb", "5 bits", "1.5.2MB",   "MB",
                                "0.4B", "1e",   "nan",  "inf",   "1e30GB", "50KB extra"}) {
    try {
      ParseBudget(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const std::invalid_argument& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find("compression.budget = '" + bad + "'"), std::string::npos) << message;
    }
  }
  CompressionOptions o;
  o.budget = 0;
  o.budget_size_bytes = 0;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o.budget = 0.5;
  o.budget_size_bytes = 1000;  // both
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o.budget = 0;
  o.budget_size_bytes = -1;
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

TEST(CompressionProblem, CheckRejectsInconsistentInput) {
  CompressionProblem p = MakeProblem({{{0, 10, 10}}}, {0}, 1, 1);
  p.point_word = {3};
  EXPECT_THROW(p.Check(), std::invalid_argument);
  p.point_word = {0};
  p.tracks.image_index = {5};
  EXPECT_THROW(p.Check(), std::invalid_argument);
}

TEST(CellOfKeypoint, GridLayout) {
  const Eigen::Vector2i size(100, 100);
  EXPECT_EQ(CellOfKeypoint(10, 10, size, 4), 0);
  EXPECT_EQ(CellOfKeypoint(60, 10, size, 4), 1);
  EXPECT_EQ(CellOfKeypoint(10, 60, size, 4), 2);
  EXPECT_EQ(CellOfKeypoint(99.9f, 99.9f, size, 4), 3);
  EXPECT_EQ(CellOfKeypoint(150, -5, size, 4), 1);  // clamped
  EXPECT_EQ(CellOfKeypoint(70, 10, size, 6), 2);   // 2 x 3 grid
  EXPECT_EQ(CellOfKeypoint(70, 90, size, 6), 5);
  EXPECT_EQ(CellOfKeypoint(70, 90, size, 1), 0);
}

// Classic K-cover (K = 1, whole images): the point seen by all images covers
// everything at once, so with room for one point it is the one chosen.
TEST(KCover, PicksTheKnownOptimalCover) {
  const CompressionProblem problem =
      MakeProblem({{{0, 5, 5}}, {{1, 5, 5}}, {{0, 5, 5}, {1, 5, 5}, {2, 5, 5}}, {{2, 5, 5}}},
                  {0, 1, 2, 3}, 3, 4);
  CompressionOptions options = Options(CompressionMethod::kKCover);
  options.K = 1;
  const CompressionResult r = SelectPoints(problem, options, UnitCosts(), 100);
  EXPECT_EQ(r.full_points, std::vector<int64_t>({2}));
  EXPECT_TRUE(r.compressed_points.empty());
}

// Two images, K = 2: points {0,1} see both images, 2 and 3 one image each.
// The optimal 2-cover of both images is {0, 1}.
TEST(KCover, TwoCoverOfTwoImages) {
  const CompressionProblem problem =
      MakeProblem({{{0, 5, 5}, {1, 5, 5}}, {{0, 9, 9}, {1, 9, 9}}, {{0, 1, 1}}, {{1, 1, 1}}},
                  {0, 0, 0, 0}, 2, 1);
  CompressionOptions options = Options(CompressionMethod::kKCover);
  options.K = 2;
  const CompressionResult r = SelectPoints(problem, options, UnitCosts(), 200);
  EXPECT_EQ(AsSet(r.full_points), std::set<int64_t>({0, 1}));
}

// Hybrid with q = 4, K = 4 (one point per cell): point 0 covers cell 0 of
// images 0 and 1; a point covering cells 1..3 of image 0 and one covering
// cells 1..3 of image 1 complete the cover. Three points, every cell covered.
TEST(Hybrid, CoversEveryCellWithTheExpectedPoints) {
  const CompressionProblem problem = MakeProblem(
      {
          {{0, 10, 10}, {1, 10, 10}},  // 0: cell 0 of both
          {{0, 60, 10}},               // 1: image 0 cell 1
          {{0, 10, 60}},               // 2: image 0 cell 2
          {{0, 60, 60}},               // 3: image 0 cell 3
          {{0, 70, 10}, {1, 70, 10}},  // 4: cell 1 of both
          {{0, 10, 70}, {1, 10, 70}},  // 5: cell 2 of both
          {{0, 70, 70}, {1, 70, 70}},  // 6: cell 3 of both
          {{0, 20, 20}},               // 7: image 0 cell 0
      },
      {0, 1, 2, 3, 4, 5, 6, 7}, 2, 8);
  CompressionOptions options;
  options.cells_per_image = 4;
  options.min_cell_points = 0;  // the grid whatever the budget
  options.K = 4;
  options.full_share = 1.0;
  // Room for exactly four full points.
  const CompressionResult r = SelectPoints(problem, options, UnitCosts(), 400);
  EXPECT_EQ(AsSet(r.full_points), std::set<int64_t>({0, 4, 5, 6}));
  EXPECT_EQ(r.num_rounds, 1);
}

// A budget of about one point per image: the 2x2 grid would spend the second
// point on a single-image point in an empty cell; whole images (the cells
// min_cell_points allows) keep the second two-image point.
TEST(Hybrid, BudgetTooSmallForTheGridCoversWholeImages) {
  const CompressionProblem problem = MakeProblem(
      {
          {{0, 10, 10}, {1, 10, 10}},  // 0: cell 0 of both
          {{0, 20, 20}, {1, 20, 20}},  // 1: cell 0 of both
          {{0, 70, 70}},               // 2: image 0 cell 3
          {{1, 70, 70}},               // 3: image 1 cell 3
      },
      {0, 1, 2, 3}, 2, 4);
  CompressionOptions options;
  options.full_share = 1.0;
  // Two full points: 1.5 observations per image, below 4 x min_cell_points.
  const CompressionResult whole = SelectPoints(problem, options, UnitCosts(), 200);
  EXPECT_EQ(whole.cells_per_image, 1);
  EXPECT_EQ(AsSet(whole.full_points), std::set<int64_t>({0, 1}));

  options.min_cell_points = 0;  // always the 2x2 grid
  const CompressionResult grid = SelectPoints(problem, options, UnitCosts(), 200);
  EXPECT_EQ(grid.cells_per_image, 4);
  ASSERT_EQ(grid.full_points.size(), 2u);
  EXPECT_LE(grid.full_points[0], 1);  // 0 and 1 tie
  EXPECT_GE(grid.full_points[1], 2);
}

// The cells follow the budget's observations per image (n t / I) and give
// the same selection as that many cells set directly.
TEST(Hybrid, CellsPerImageFollowTheBudget) {
  const CompressionProblem problem = RandomProblem(4000, 20, 500, 11);
  const double track = static_cast<double>(problem.NumObservations()) / problem.NumPoints();
  CompressionOptions options;
  options.full_share = 1.0;
  for (const int points : {10, 40, 80, 200, 2000}) {
    const double per_image = points * track / 20;
    const int expected = std::clamp(static_cast<int>(std::floor(per_image / 4)), 1, 4);
    const CompressionResult r = SelectPoints(problem, options, UnitCosts(), points * 100);
    EXPECT_EQ(r.cells_per_image, expected) << points << " points";
    CompressionOptions fixed = options;
    fixed.cells_per_image = expected;
    fixed.min_cell_points = 0;
    const CompressionResult same = SelectPoints(problem, fixed, UnitCosts(), points * 100);
    EXPECT_EQ(same.cells_per_image, expected);
    EXPECT_EQ(r.full_points, same.full_points) << points << " points";
  }
  options.method = CompressionMethod::kKCover;
  EXPECT_EQ(SelectPoints(problem, options, UnitCosts(), 4000).cells_per_image, 0);
}

// With a budget that allows it, every cell of a random scene reaches its
// K / q points (or all the points it has).
TEST(Hybrid, EveryCellCoveredWhenBudgetAllows) {
  const CompressionProblem problem = RandomProblem(4000, 20, 500, 7);
  CompressionOptions options;
  options.K = 40;
  options.cells_per_image = 4;
  options.beta = 1000;  // no word cap in this test
  options.full_share = 1.0;
  const PointCosts costs = UnitCosts();
  // First round only: enough for at most 20 * 4 * 10 points, fewer suffice.
  const CompressionResult r = SelectPoints(problem, options, costs, 800 * 100);
  const int need = 10;
  std::map<int, int> selected_in_cell, points_in_cell;
  std::vector<uint8_t> chosen(problem.NumPoints(), 0);
  for (const int64_t p : r.full_points) chosen[p] = 1;
  for (int64_t p = 0; p < problem.NumPoints(); ++p) {
    for (int64_t o = problem.tracks.offsets[p]; o < problem.tracks.offsets[p + 1]; ++o) {
      const int cell = problem.tracks.image_index[o] * 4 +
                       CellOfKeypoint(problem.tracks.keypoint(o, 0), problem.tracks.keypoint(o, 1),
                                      problem.image_size[problem.tracks.image_index[o]], 4);
      ++points_in_cell[cell];
      selected_in_cell[cell] += chosen[p];
    }
  }
  ASSERT_EQ(points_in_cell.size(), 80u);
  for (const auto& [cell, n] : points_in_cell) {
    EXPECT_GE(selected_in_cell[cell], std::min(need, n)) << "cell " << cell;
  }
}

// Alpha penalty: points 1 and 2 cover the same number of uncovered cells, but
// point 1 shares its word with the already selected point 0, so point 2 wins,
// whatever the tie-breaking seed.
TEST(Hybrid, WordOccupancyPenaltyDecidesEqualCoverage) {
  const CompressionProblem problem = MakeProblem(
      {
          {{0, 10, 10}, {1, 10, 10}, {2, 10, 10}},  // 0: word 0, 3 cells
          {{0, 60, 10}, {1, 60, 10}},               // 1: word 0, 2 cells
          {{0, 60, 60}, {1, 60, 60}},               // 2: word 1, 2 cells
      },
      {0, 0, 1}, 3, 2);
  for (uint64_t seed = 0; seed < 10; ++seed) {
    CompressionOptions options;
    options.seed = seed;
    options.full_share = 1.0;
    const CompressionResult r = SelectPoints(problem, options, UnitCosts(), 200);
    EXPECT_EQ(r.full_points, std::vector<int64_t>({0, 2})) << "seed " << seed;
  }
}

// Beta cap: word 0 holds many points with large coverage; at most beta of
// them are ever selected (alpha = 0 afterwards), across all rounds.
TEST(Hybrid, BetaCapsPointsPerWord) {
  std::vector<std::vector<Obs>> tracks;
  std::vector<int32_t> words;
  for (int p = 0; p < 20; ++p) {  // word 0: seen by all 5 images
    std::vector<Obs> t;
    for (int i = 0; i < 5; ++i) t.push_back({i, 10.f + p, 10.f});
    tracks.push_back(t);
    words.push_back(0);
  }
  for (int p = 0; p < 20; ++p) {  // own words: seen by one image
    tracks.push_back({{p % 5, 10.f, 10.f}});
    words.push_back(1 + p);
  }
  const CompressionProblem problem = MakeProblem(tracks, words, 5, 21);
  CompressionOptions options;
  options.beta = 3;
  options.K = 100;
  options.cells_per_image = 1;
  options.full_share = 1.0;
  const CompressionResult r = SelectPoints(problem, options, UnitCosts(), 100 * 40);
  int in_word0 = 0;
  for (const int64_t p : r.full_points) in_word0 += problem.point_word[p] == 0;
  EXPECT_EQ(in_word0, 3);
  EXPECT_EQ(r.full_points.size(), 23u);  // the 20 single-image points too
}

TEST(Hybrid, CompressedPointsPreferLowWordOccupancy) {
  // Point 0 is the only full candidate worth its cost; the others compete for
  // compressed slots: words 1 (1 point), 2 (2 points), 3 (3 points).
  const CompressionProblem problem = MakeProblem({{{0, 5, 5}, {1, 5, 5}},
                                                  {{0, 6, 6}},
                                                  {{0, 7, 7}},
                                                  {{0, 8, 8}},
                                                  {{0, 9, 9}},
                                                  {{0, 9, 9}},
                                                  {{0, 9, 9}}},
                                                 {0, 1, 2, 2, 3, 3, 3}, 2, 4);
  CompressionOptions options;
  options.full_share = 0.77;
  options.K = 1;
  options.cells_per_image = 1;
  options.compressed_order = CompressedOrder::kOccupancy;
  // 130 bytes: floor(0.77 * 130) = 100 for one full point, 30 for three
  // compressed points.
  const CompressionResult r = SelectPoints(problem, options, UnitCosts(), 130);
  EXPECT_EQ(r.full_points, std::vector<int64_t>({0}));
  ASSERT_EQ(r.compressed_points.size(), 3u);
  EXPECT_EQ(r.compressed_points[0], 1);
  EXPECT_EQ(AsSet({r.compressed_points[1], r.compressed_points[2]}), std::set<int64_t>({2, 3}));
}

TEST(Hybrid, CompressedPointsPreferLongTracks) {
  // Point 0 (four images) is the full point; the others compete for two
  // compressed slots. Points 1 and 2 are seen by one image, each alone in its
  // word; points 3 and 4 by three images, in words they share with the
  // one-image points 5 and 6.
  const CompressionProblem problem = MakeProblem({{{0, 5, 5}, {1, 5, 5}, {2, 5, 5}, {3, 5, 5}},
                                                  {{0, 6, 6}},
                                                  {{1, 7, 7}},
                                                  {{0, 8, 8}, {1, 8, 8}, {2, 8, 8}},
                                                  {{0, 9, 9}, {1, 9, 9}, {2, 9, 9}},
                                                  {{2, 9, 9}},
                                                  {{3, 9, 9}}},
                                                 {0, 1, 2, 3, 4, 3, 4}, 4, 5);
  CompressionOptions options;
  options.compressed_order = CompressedOrder::kTrack;
  options.full_share = 0.84;
  options.K = 1;
  options.cells_per_image = 1;
  // 120 bytes: floor(0.84 * 120) = 100 for one full point, 20 for two
  // compressed points.
  const CompressionResult track = SelectPoints(problem, options, UnitCosts(), 120);
  EXPECT_EQ(track.full_points, std::vector<int64_t>({0}));
  EXPECT_EQ(AsSet(track.compressed_points), std::set<int64_t>({3, 4}));
  // Five slots (floor(0.67 * 150) = 100, 50 left): every word's longest
  // track first, 3 and 4 before 1 and 2, then one of 5 and 6.
  CompressionOptions five = options;
  five.full_share = 0.67;
  const CompressionResult more = SelectPoints(problem, five, UnitCosts(), 150);
  ASSERT_EQ(more.compressed_points.size(), 5u);
  EXPECT_EQ(AsSet({more.compressed_points[0], more.compressed_points[1]}),
            std::set<int64_t>({3, 4}));
  EXPECT_EQ(AsSet({more.compressed_points[2], more.compressed_points[3]}),
            std::set<int64_t>({1, 2}));
  EXPECT_GE(more.compressed_points[4], 5);
  options.compressed_order = CompressedOrder::kOccupancy;
  const CompressionResult occupancy = SelectPoints(problem, options, UnitCosts(), 120);
  EXPECT_EQ(occupancy.full_points, std::vector<int64_t>({0}));
  EXPECT_EQ(AsSet(occupancy.compressed_points), std::set<int64_t>({1, 2}));
}

TEST(Hybrid, CompressedCoverReachesEveryImage) {
  // Point 0, seen by all 8 images, is the full point. Points 1-6 are seen by
  // images 0-3 (long tracks), points 7-10 by two of images 4-7 each; every
  // point has a word of its own. Four compressed slots: by track length all
  // go to images 0-3; the cover (need floor(4 * 40 / 11 / 8) = 1 image
  // observation) takes one long track, then two short ones that reach
  // images 4-7, then, in a new round, a long track again.
  std::vector<std::vector<Obs>> tracks = {{}};
  for (int i = 0; i < 8; ++i) tracks[0].push_back({i, 5, 5});
  for (int p = 1; p <= 6; ++p) tracks.push_back({{0, 6, 6}, {1, 6, 6}, {2, 6, 6}, {3, 6, 6}});
  for (const auto& pair : std::vector<std::pair<int, int>>{{4, 5}, {6, 7}, {4, 6}, {5, 7}})
    tracks.push_back({{pair.first, 7, 7}, {pair.second, 7, 7}});
  std::vector<int32_t> words(tracks.size());
  std::iota(words.begin(), words.end(), 0);
  const CompressionProblem problem =
      MakeProblem(tracks, words, 8, static_cast<int32_t>(words.size()));
  CompressionOptions options;
  options.compressed_order = CompressedOrder::kTrack;
  options.K = 1;
  options.cells_per_image = 1;
  options.full_share = 0.72;  // floor(0.72 * 140) = 100: one full point, 40 bytes compressed
  const auto observed = [&](const CompressionResult& r) {
    std::vector<int> count(8, 0);
    for (const int64_t p : r.compressed_points)
      for (const Obs& o : tracks[p]) ++count[o.image];
    return count;
  };
  const CompressionResult track = SelectPoints(problem, options, UnitCosts(), 140);
  EXPECT_EQ(track.full_points, std::vector<int64_t>({0}));
  ASSERT_EQ(track.compressed_points.size(), 4u);
  for (int image = 4; image < 8; ++image) EXPECT_EQ(observed(track)[image], 0) << image;
  options.compressed_order = CompressedOrder::kCover;
  const CompressionResult cover = SelectPoints(problem, options, UnitCosts(), 140);
  EXPECT_EQ(cover.full_points, std::vector<int64_t>({0}));
  ASSERT_EQ(cover.compressed_points.size(), 4u);
  EXPECT_EQ(cover.compressed_bytes_used, 40);
  for (int image = 0; image < 8; ++image) EXPECT_GE(observed(cover)[image], 1) << image;
  EXPECT_LE(cover.compressed_points[0], 6);       // a long track first
  EXPECT_EQ(cover.num_rounds, track.num_rounds);  // the full points' rounds only
}

TEST(CompressedOrder, NamesRoundTrip) {
  for (const CompressedOrder o :
       {CompressedOrder::kTrack, CompressedOrder::kOccupancy, CompressedOrder::kCover}) {
    EXPECT_EQ(CompressedOrderFromName(CompressedOrderName(o)), o);
  }
  EXPECT_THROW(CompressedOrderFromName("coverage"), std::invalid_argument);
}

TEST(Hybrid, CompressedSelectionStopsAtBudget) {
  const CompressionProblem problem = RandomProblem(2000, 10, 300, 3);
  const std::vector<int32_t> num_images = CountObservingImages(problem);
  std::vector<int> occupancy(problem.num_words, 0);
  for (const int32_t w : problem.point_word) ++occupancy[w];
  for (const CompressedOrder order :
       {CompressedOrder::kTrack, CompressedOrder::kOccupancy, CompressedOrder::kCover}) {
    CompressionOptions options;
    options.compressed_order = order;
    const CompressionResult r = SelectPoints(problem, options, UnitCosts(), 10000);
    // 7500 for full points (75 points), 2500 + unspent for compressed.
    EXPECT_EQ(r.full_budget_bytes, 7500);
    EXPECT_EQ(r.full_points.size(), 75u);
    EXPECT_EQ(r.compressed_points.size(), 250u);
    std::set<int64_t> full = AsSet(r.full_points), compressed = AsSet(r.compressed_points);
    if (order == CompressedOrder::kTrack) {
      // Fewer slots (250) than words (300): one point per word, and no word
      // left out has a candidate seen by more images than a point taken.
      std::set<int32_t> words;
      int fewest_taken = std::numeric_limits<int>::max();
      for (const int64_t p : r.compressed_points) {
        EXPECT_TRUE(words.insert(problem.point_word[p]).second) << "word " << problem.point_word[p];
        fewest_taken = std::min(fewest_taken, num_images[p]);
      }
      for (int64_t p = 0; p < problem.NumPoints(); ++p) {
        if (!full.count(p) && !words.count(problem.point_word[p])) {
          EXPECT_LE(num_images[p], fewest_taken) << "point " << p;
        }
      }
    } else if (order == CompressedOrder::kOccupancy) {
      // No point left out is in a word with fewer points than a point taken.
      int most_taken = 0;
      for (const int64_t p : r.compressed_points) {
        most_taken = std::max(most_taken, occupancy[problem.point_word[p]]);
      }
      for (int64_t p = 0; p < problem.NumPoints(); ++p) {
        if (!full.count(p) && !compressed.count(p)) {
          EXPECT_GE(occupancy[problem.point_word[p]], most_taken) << "point " << p;
        }
      }
    }
  }
}

// KCD: equal coverage, but candidate 1 has the descriptor of the selected
// point 0 (distance 0, alpha 0), candidate 2 a distant one: 2 wins.
TEST(KCD, DescriptorDistancePenaltyDecidesEqualCoverage) {
  CompressionProblem problem = MakeProblem(
      {{{0, 5, 5}, {1, 5, 5}, {2, 5, 5}}, {{0, 6, 6}, {1, 6, 6}}, {{1, 7, 7}, {2, 7, 7}}},
      {0, 0, 0}, 3, 1);
  problem.point_descriptor.setConstant(3, kDescriptorDim, 40);
  for (int d = 0; d < kDescriptorDim; ++d) {
    problem.point_descriptor(2, d) = (d % 2) ? 200 : 0;
  }
  for (uint64_t seed = 0; seed < 10; ++seed) {
    CompressionOptions options = Options(CompressionMethod::kKCD);
    options.seed = seed;
    options.K = 2;
    const CompressionResult r = SelectPoints(problem, options, UnitCosts(), 200);
    EXPECT_EQ(r.full_points, std::vector<int64_t>({0, 2})) << "seed " << seed;
  }
  CompressionProblem no_desc = problem;
  no_desc.point_descriptor.resize(0, kDescriptorDim);
  EXPECT_THROW(SelectPoints(no_desc, Options(CompressionMethod::kKCD), UnitCosts(), 200),
               std::invalid_argument);
}

// Covering rounds: once every image is covered, a new round starts and the
// budget keeps being spent.
TEST(KCover, NewRoundsSpendTheWholeBudget) {
  const CompressionProblem problem = RandomProblem(3000, 10, 100, 11);
  CompressionOptions options = Options(CompressionMethod::kKCover);
  options.K = 5;
  const PointCosts costs = LayoutLikeCosts();
  const int64_t budget = 200000;
  const CompressionResult r = SelectPoints(problem, options, costs, budget);
  EXPECT_GT(r.num_rounds, 1);
  EXPECT_LE(r.full_bytes_used, budget);
  // Whatever is left is smaller than the cheapest unselected point.
  const std::set<int64_t> chosen = AsSet(r.full_points);
  int64_t cheapest = std::numeric_limits<int64_t>::max();
  for (int64_t p = 0; p < problem.NumPoints(); ++p) {
    if (!chosen.count(p)) cheapest = std::min(cheapest, FullCost(problem, costs, p));
  }
  EXPECT_LT(budget - r.full_bytes_used, cheapest);
}

class AllMethods : public ::testing::TestWithParam<CompressionMethod> {};

TEST_P(AllMethods, BudgetNeverExceededAndSetsDisjoint) {
  const CompressionProblem problem = RandomProblem(3000, 30, 400, 5);
  const PointCosts costs = LayoutLikeCosts();
  const std::vector<int32_t> num_images = CountObservingImages(problem);
  for (const int64_t budget : {0, 150, 1000, 20000, 150000, 400000}) {
    CompressionOptions options = Options(GetParam());
    const CompressionResult r = SelectPoints(problem, options, costs, budget);
    int64_t full = 0;
    for (const int64_t p : r.full_points) {
      full += costs.full_point_bytes + costs.image_ref_bytes * num_images[p];
    }
    const int64_t compressed =
        static_cast<int64_t>(r.compressed_points.size()) * costs.compressed_point_bytes;
    EXPECT_EQ(full, r.full_bytes_used);
    EXPECT_EQ(compressed, r.compressed_bytes_used);
    if (GetParam() != CompressionMethod::kNone) {
      EXPECT_LE(full, r.full_budget_bytes) << "budget " << budget;
      EXPECT_LE(full + compressed, budget) << "budget " << budget;
    } else {
      EXPECT_EQ(r.full_points.size(), static_cast<size_t>(problem.NumPoints()));
    }
    std::set<int64_t> all = AsSet(r.full_points);
    EXPECT_EQ(all.size(), r.full_points.size()) << "duplicate full point";
    for (const int64_t p : r.compressed_points) {
      EXPECT_TRUE(all.insert(p).second) << "point " << p << " twice";
    }
    if (GetParam() != CompressionMethod::kHybrid) {
      EXPECT_TRUE(r.compressed_points.empty());
    }
  }
}

TEST_P(AllMethods, DeterministicForASeed) {
  const CompressionProblem problem = RandomProblem(2000, 20, 200, 9);
  CompressionOptions options = Options(GetParam());
  options.seed = 42;
  const CompressionResult a = SelectPoints(problem, options, LayoutLikeCosts(), 30000);
  const CompressionResult b = SelectPoints(problem, options, LayoutLikeCosts(), 30000);
  EXPECT_EQ(a.full_points, b.full_points);
  EXPECT_EQ(a.compressed_points, b.compressed_points);
  if (GetParam() == CompressionMethod::kRandom) {
    options.seed = 43;
    const CompressionResult c = SelectPoints(problem, options, LayoutLikeCosts(), 30000);
    EXPECT_NE(a.full_points, c.full_points);
  }
}

INSTANTIATE_TEST_SUITE_P(Methods, AllMethods,
                         ::testing::Values(CompressionMethod::kHybrid, CompressionMethod::kKCover,
                                           CompressionMethod::kKCD, CompressionMethod::kRandom,
                                           CompressionMethod::kNone),
                         [](const ::testing::TestParamInfo<CompressionMethod>& info) {
                           return CompressionMethodName(info.param);
                         });

// ---------------------------------------------------------------- map.h5

struct SceneTables {
  SceneImages images;
  RowMatrix<double, 3> xyz;
};

SceneTables MakeTables(const CompressionProblem& problem) {
  SceneTables t;
  const int n = problem.NumImages();
  for (int i = 0; i < n; ++i) {
    t.images.name.push_back("images/frame_" + std::to_string(i) + ".jpg");
    t.images.image_id.push_back(i + 1);
  }
  t.images.qvec.setZero(n, 4);
  t.images.qvec.col(0).setOnes();
  t.images.tvec.setRandom(n, 3);
  t.xyz.setRandom(problem.NumPoints(), 3);
  return t;
}

// Documented bound of the fixed part (schemas/map_h5.md "Bytes"): 4,096
// bytes plus, per image, qvec + tvec (28), the longest name + 1 and one id of
// the ids width.
int64_t FixedBytesBound(const SceneImages& images) {
  size_t name = 0;
  for (const std::string& n : images.name) name = std::max(name, n.size());
  int64_t max_id = 0;
  for (const int64_t id : images.image_id) max_id = std::max(max_id, id);
  const int64_t per_image = 28 + static_cast<int64_t>(name) + 1 +
                            h5::SmallestUnsignedBytes(static_cast<uint64_t>(max_id));
  return 4096 + per_image * images.size();
}

class MapFile : public ::testing::TestWithParam<CompressionMethod> {};

// The file on disk is within 10% of the declared budget, never above it, and
// matches the bytes the map claims to use.
TEST_P(MapFile, SizeOnDiskMatchesBudget) {
  const CompressionProblem problem = RandomProblem(60000, 300, 2000, 21);
  const SceneTables t = MakeTables(problem);
  for (const double budget : {0.015, 0.05}) {
    CompressionOptions options = Options(GetParam());
    options.budget = budget;
    // Strings as the workflow writes them.
    MapAttributes provenance;
    provenance.scene_name = "synthetic_scene";
    provenance.scene_checksum = provenance.descriptors_checksum = provenance.words_checksum =
        provenance.vocabulary_checksum = "fnv1a64:0123456789abcdef";
    provenance.vocabulary_path = "results/_shared/vocabulary.h5";
    provenance.vocabulary_id = "0123456789abcdef";
    const HybridMap map =
        BuildMap(problem, t.xyz, t.images, options, provenance, ::testing::TempDir());
    const std::string path = testing::ProcessTempFile("map_size.h5");
    WriteMap(map, path);
    const int64_t size = static_cast<int64_t>(std::filesystem::file_size(path));
    const MapAttributes& a = map.attributes;
    EXPECT_LE(size, a.bytes_used) << "budget " << budget;
    EXPECT_GE(size, a.bytes_used - kHdf5AllocationSlack) << "budget " << budget;
    // The fixed part, measured: <= 4 KB plus the documented per-image cost
    // (schemas/map_h5.md "Bytes").
    EXPECT_LE(a.fixed_bytes, FixedBytesBound(t.images));
    EXPECT_EQ(size, a.bytes_used) << "the compact layout is exact";
    if (GetParam() == CompressionMethod::kNone) {
      EXPECT_EQ(a.bytes_used, a.uncompressed_bytes);
      break;
    }
    EXPECT_LE(size, a.budget_bytes) << "budget " << budget;
    EXPECT_GE(size, 0.9 * a.budget_bytes) << "budget " << budget;
    EXPECT_NEAR(static_cast<double>(a.budget_bytes) / a.uncompressed_bytes, budget, 1e-6);
  }
}

INSTANTIATE_TEST_SUITE_P(Methods, MapFile,
                         ::testing::Values(CompressionMethod::kHybrid, CompressionMethod::kKCover,
                                           CompressionMethod::kRandom, CompressionMethod::kNone),
                         [](const ::testing::TestParamInfo<CompressionMethod>& info) {
                           return CompressionMethodName(info.param);
                         });

TEST(MapFileRoundTrip, ReadBackWhatWasWritten) {
  const CompressionProblem problem = RandomProblem(5000, 40, 300, 4);
  const SceneTables t = MakeTables(problem);
  CompressionOptions options;
  options.budget = 0.2;
  MapAttributes provenance;
  provenance.scene_name = "roundtrip";
  provenance.scene_checksum = "fnv1a64:0123456789abcdef";
  provenance.vocabulary_path = "vocabulary.h5";
  CompressionResult selection;
  const HybridMap map =
      BuildMap(problem, t.xyz, t.images, options, provenance, ::testing::TempDir(), &selection);
  ASSERT_GT(map.NumFullPoints(), 0);
  ASSERT_GT(map.NumCompressedPoints(), 0);
  const std::string path = testing::ProcessTempFile("map_roundtrip.h5");
  WriteMap(map, path);
  const HybridMap back = ReadMap(path);
  EXPECT_EQ(back.full_xyz, map.full_xyz);
  EXPECT_EQ(back.full_descriptor, map.full_descriptor);
  EXPECT_EQ(back.full_word, map.full_word);
  EXPECT_EQ(back.full_image_offsets, map.full_image_offsets);
  EXPECT_EQ(back.full_image_index, map.full_image_index);
  EXPECT_EQ(back.compressed_xyz, map.compressed_xyz);
  EXPECT_EQ(back.compressed_word, map.compressed_word);
  EXPECT_EQ(back.images.name, map.images.name);
  EXPECT_EQ(back.images.qvec, map.images.qvec);  // rounded to float32 when built
  EXPECT_EQ(back.images.tvec, map.images.tvec);
  EXPECT_EQ(back.images.image_id, map.images.image_id);
  EXPECT_EQ(back.attributes.options.method, CompressionMethod::kHybrid);
  EXPECT_EQ(back.attributes.bytes_used, map.attributes.bytes_used);
  EXPECT_EQ(back.attributes.scene_checksum, provenance.scene_checksum);
  // Full point k is scene point selection.full_points[k], with its images.
  const int64_t p = selection.full_points[0];
  // Positions on the 16-bit grid of the scene's bounding box (rounding
  // ~2.6e-5 here, ~4e-5 rad at the tables' median depth, within the default
  // tolerance), read back exactly.
  ASSERT_TRUE(map.position_grid.has_value());
  ASSERT_TRUE(back.position_grid.has_value());
  EXPECT_EQ(back.position_grid->origin, map.position_grid->origin);
  EXPECT_EQ(back.position_grid->step, map.position_grid->step);
  EXPECT_EQ(back.full_xyz.row(0), map.position_grid->Round(t.xyz.row(p).transpose()).transpose());
  EXPECT_LE((back.full_xyz.row(0) - t.xyz.row(p)).norm(), map.position_grid->MaxRounding());
  EXPECT_LT(map.position_grid->MaxRounding(), 3e-5);
  // Point ids link every map point back to its scene row.
  EXPECT_EQ(back.attributes.scene_num_points, problem.NumPoints());
  EXPECT_EQ(back.full_point_id, selection.full_points);
  EXPECT_EQ(back.compressed_point_id, selection.compressed_points);
  for (int64_t k = 0; k < back.NumCompressedPoints(); ++k) {
    const int64_t q = back.compressed_point_id[k];
    ASSERT_EQ(back.compressed_xyz.row(k),
              map.position_grid->Round(t.xyz.row(q).transpose()).transpose());
    ASSERT_EQ(back.compressed_word[k], problem.point_word[q]);
  }
  const std::vector<int32_t> images(
      problem.tracks.image_index.begin() + problem.tracks.offsets[p],
      problem.tracks.image_index.begin() + problem.tracks.offsets[p + 1]);
  EXPECT_EQ(std::vector<int32_t>(back.full_image_index.begin(),
                                 back.full_image_index.begin() + back.full_image_offsets[1]),
            images);
}

// A hybrid map at budget 0.2 of 5000 points, 40 images and 300 words,
// written to `path`.
struct WrittenMap {
  CompressionProblem problem = RandomProblem(5000, 40, 300, 4);
  HybridMap map;
};
WrittenMap WriteTestMap(const std::string& path,
                        double position_tolerance = CompressionOptions().position_tolerance) {
  WrittenMap w;
  const SceneTables t = MakeTables(w.problem);
  CompressionOptions options;
  options.budget = 0.2;
  options.position_tolerance = position_tolerance;
  w.map = BuildMap(w.problem, t.xyz, t.images, options, {}, ::testing::TempDir());
  WriteMap(w.map, path);
  return w;
}

// Integer widths follow the counts: 300 words -> uint16 word ids, 40 images
// -> uint8 image references, 5000 points -> uint16 point ids; positions are
// uint16 grid coordinates. An old file names the file and both versions.
TEST(MapFileRoundTrip, SmallestTypesAndOldFormatError) {
  const std::string path = testing::ProcessTempFile("map_types.h5");
  const WrittenMap written = WriteTestMap(path);
  const CompressionProblem& problem = written.problem;
  const HybridMap& map = written.map;
  {
    const h5::File file = h5::File::Open(path);
    const auto width = [&](const std::string& name, int64_t rows) {
      int bytes = 0;
      h5::ReadUnsigned<int64_t>(file, name, {rows}, {1, 2, 4, 8}, nullptr, &bytes);
      return bytes;
    };
    const int64_t f = map.NumFullPoints(), c = map.NumCompressedPoints();
    EXPECT_EQ(width("full/word", f), 2);
    EXPECT_EQ(width("compressed/word", c), 2);
    EXPECT_EQ(width("full/image_index", map.full_image_offsets.back()), 1);
    EXPECT_EQ(width("full/num_images", f), 1);
    EXPECT_EQ(width("full/point_id", f), 2);
    EXPECT_EQ(width("compressed/point_id", c), 2);
    EXPECT_EQ(width("images/image_id", map.images.size()), 1);
    const auto positions_width = [&](const std::string& name, int64_t rows) {
      int bytes = 0;
      h5::ReadUnsigned<int64_t>(file, name, {rows, 3}, {1, 2, 4, 8}, nullptr, &bytes);
      return bytes;
    };
    EXPECT_EQ(positions_width("full/xyz", f), 2);
    EXPECT_EQ(positions_width("compressed/xyz", c), 2);
    file.RequireShape<float>("images/qvec", {map.images.size(), 4});
    file.RequireShape<float>("images/tvec", {map.images.size(), 3});
    // Localization reads no database camera (format 3 keeps none).
    EXPECT_FALSE(file.Exists("images/camera_params"));
    const PointCosts costs = MapPointCosts(problem, /*position_grid=*/true);
    EXPECT_EQ(costs.full_point_bytes, 6 + 128 + 2 + 1 + 2);
    EXPECT_EQ(costs.image_ref_bytes, 1);
    EXPECT_EQ(costs.compressed_point_bytes, 6 + 2 + 2);
    const PointCosts float_costs = MapPointCosts(problem, /*position_grid=*/false);
    EXPECT_EQ(float_costs.full_point_bytes, 12 + 128 + 2 + 1 + 2);
    EXPECT_EQ(float_costs.compressed_point_bytes, 12 + 2 + 2);
  }
  {
    h5::File f = h5::File::OpenReadWrite(path);
    f.WriteAttribute("format_version", int64_t{1});
    f.Close();
  }
  try {
    ReadMap(path);
    ADD_FAILURE() << "old map accepted";
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(path), std::string::npos) << message;
    EXPECT_NE(message.find("format_version 1"), std::string::npos) << message;
    EXPECT_NE(message.find("format_version 4"), std::string::npos) << message;
  }
}

// Tolerance 0 keeps float32 positions (format 3's), 16 bytes a compressed
// point instead of 10, and no position_grid attribute; format 3 files read.
TEST(MapFileRoundTrip, FloatPositionsWithToleranceZeroAndFormat3) {
  const std::string path = testing::ProcessTempFile("map_float_positions.h5");
  const WrittenMap written = WriteTestMap(path, /*position_tolerance=*/0);
  const HybridMap& map = written.map;
  EXPECT_FALSE(map.position_grid.has_value());
  {
    const h5::File file = h5::File::Open(path);
    EXPECT_FALSE(file.HasAttribute("position_grid"));
    file.RequireShape<float>("full/xyz", {map.NumFullPoints(), 3});
    file.RequireShape<float>("compressed/xyz", {map.NumCompressedPoints(), 3});
  }
  const PointCosts costs = MapPointCosts(written.problem, /*position_grid=*/false);
  EXPECT_EQ(map.attributes.compressed_bytes,
            costs.compressed_point_bytes * map.NumCompressedPoints());
  HybridMap back = ReadMap(path);
  EXPECT_FALSE(back.position_grid.has_value());
  EXPECT_EQ(back.full_xyz, map.full_xyz);
  EXPECT_EQ(back.compressed_xyz, map.compressed_xyz);
  EXPECT_EQ(map.compressed_xyz.cast<float>().cast<double>(), map.compressed_xyz);
  EXPECT_EQ(back.attributes.options.position_tolerance, 0);
  {
    h5::File f = h5::File::OpenReadWrite(path);
    f.WriteAttribute("format_version", int64_t{3});
    f.Close();
  }
  back = ReadMap(path);
  EXPECT_EQ(back.full_xyz, map.full_xyz);
  EXPECT_EQ(back.compressed_xyz, map.compressed_xyz);
}

// A grid whose rounding exceeds the tolerance is not used: one far point
// stretches the bounding box 10^4 times, and the positions stay float32.
TEST(ChoosePositionGrid, RoundingAngleAndFallbackToFloat) {
  const CompressionProblem problem = RandomProblem(500, 10, 50, 4);
  SceneTables t = MakeTables(problem);
  double angle = 0;
  const std::optional<PositionGrid> grid =
      ChoosePositionGrid(t.xyz, t.images, problem.tracks, 1e-4, &angle);
  ASSERT_TRUE(grid.has_value());
  EXPECT_GT(angle, 0);
  EXPECT_LE(angle, 1e-4);
  // Median depth: z of the point in each observing camera (identity rotations).
  std::vector<double> depths;
  for (int64_t p = 0; p < problem.NumPoints(); ++p) {
    for (int64_t o = problem.tracks.offsets[p]; o < problem.tracks.offsets[p + 1]; ++o) {
      const double z = t.xyz(p, 2) + t.images.tvec(problem.tracks.image_index[o], 2);
      if (z > 0) depths.push_back(z);
    }
  }
  std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
  EXPECT_DOUBLE_EQ(angle, grid->MaxRounding() / depths[depths.size() / 2]);
  for (int64_t p = 0; p < problem.NumPoints(); ++p) {
    const Eigen::Vector3d x = t.xyz.row(p).transpose();
    ASSERT_LE((grid->Round(x) - x).norm(), grid->MaxRounding() * (1 + 1e-9));
  }
  EXPECT_FALSE(ChoosePositionGrid(t.xyz, t.images, problem.tracks, 0).has_value());
  t.xyz.row(0) *= 1e4;
  EXPECT_FALSE(ChoosePositionGrid(t.xyz, t.images, problem.tracks, 1e-4, &angle).has_value());
  EXPECT_GT(angle, 1e-4);
  EXPECT_TRUE(ChoosePositionGrid(t.xyz, t.images, problem.tracks, 1.0).has_value());
}

// A broken position_grid attribute names the file and the attribute.
TEST(MapFileRoundTrip, BadPositionGridIsAnInputError) {
  const std::string path = testing::ProcessTempFile("map_bad_grid.h5");
  WriteTestMap(path);
  for (const char* text : {"origin=0,0 step=1,1,1", "origin=0,0,0 step=1,0,1",
                           "origin=0,0,nan step=1,1,1", "step=1,1,1"}) {
    {
      h5::File f = h5::File::OpenReadWrite(path);
      f.WriteAttribute("position_grid", std::string(text));
      f.Close();
    }
    try {
      ReadMap(path);
      ADD_FAILURE() << "position_grid '" << text << "' accepted";
    } catch (const InputError& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find(path), std::string::npos) << message;
      EXPECT_NE(message.find("position_grid"), std::string::npos) << message;
    }
  }
}

// Maps of format 2 (float64 poses, images/ids = camera row and COLMAP id, a
// camera table) still read: the same map, its image table rewritten so.
TEST(MapFileRoundTrip, ReadsFormatVersion2) {
  const std::string path = testing::ProcessTempFile("map_format2.h5");
  const HybridMap map = WriteTestMap(path, /*position_tolerance=*/0).map;  // float32, as format 2
  {
    h5::File f = h5::File::OpenReadWrite(path);
    for (const char* name : {"images/qvec", "images/tvec", "images/image_id"}) f.Delete(name);
    const int64_t n = map.images.size();
    f.Write<double>("images/qvec", {n, 4}, map.images.qvec.data());
    f.Write<double>("images/tvec", {n, 3}, map.images.tvec.data());
    std::vector<uint8_t> ids;  // ids 1..40: uint8, as format 2 wrote them
    for (int64_t k = 0; k < n; ++k)
      ids.insert(ids.end(), {0, static_cast<uint8_t>(map.images.image_id[k])});
    f.Write<uint8_t>("images/ids", {n, 2}, ids.data());
    f.WriteStrings("images/camera_model", {"PINHOLE"});
    f.WriteAttribute("format_version", int64_t{2});
    f.Close();
  }
  const HybridMap back = ReadMap(path);
  EXPECT_EQ(back.images.name, map.images.name);
  EXPECT_EQ(back.images.qvec, map.images.qvec);
  EXPECT_EQ(back.images.tvec, map.images.tvec);
  EXPECT_EQ(back.images.image_id, map.images.image_id);
  EXPECT_EQ(back.full_xyz, map.full_xyz);
  EXPECT_EQ(back.compressed_word, map.compressed_word);
}

TEST(MapFileRoundTrip, BudgetBelowFixedBytesIsAnInputError) {
  const CompressionProblem problem = RandomProblem(200, 40, 30, 4);
  const SceneTables t = MakeTables(problem);
  CompressionOptions options;
  options.budget = 0.001;
  EXPECT_THROW(BuildMap(problem, t.xyz, t.images, options, {}, ::testing::TempDir()), InputError);
}

// A budget just above the fixed bytes leaves hybrid's full points (full_share
// of the rest) no room for one: refused, naming the budget, not written as a
// map that localize would refuse.
TEST(MapFileRoundTrip, BudgetWithoutRoomForAFullPointIsAnInputError) {
  const CompressionProblem problem = RandomProblem(200, 40, 30, 4);
  const SceneTables t = MakeTables(problem);
  CompressionOptions options;
  options.budget = 0.2;
  const HybridMap reference = BuildMap(problem, t.xyz, t.images, options, {}, ::testing::TempDir());
  options.budget_size_bytes = reference.attributes.fixed_bytes + 100;  // < 145 B a full point
  options.budget = 0;
  try {
    BuildMap(problem, t.xyz, t.images, options, {}, ::testing::TempDir());
    ADD_FAILURE() << "a map without full points was built";
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("compression.budget"), std::string::npos) << message;
    EXPECT_NE(message.find("without full points cannot localize"), std::string::npos) << message;
  }
}

// ---------------------------------------------------------------- tool

// Inputs of `compress` made by the core stages from a small synthetic scene,
// built once for all tool tests.
class CompressTool : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = testing::ProcessTempFile("compress_tool");
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    WriteInputs(dir_ + "/a", 20000, 60, 1);
    WriteInputs(dir_ + "/b", 3000, 30, 2);  // another scene
  }

  static void WriteInputs(const std::string& prefix, int64_t points, int images, uint64_t seed) {
    SyntheticSceneOptions so = SyntheticSceneOptions::Small(points, images);
    so.seed = seed;
    WriteScene(prefix + "_scene.h5", GenerateSyntheticScene(so));
    TrainVocabularyOptions vo;
    vo.size = 200;
    vo.iterations = 3;
    vo.max_training_descriptors = 20000;
    RunTrainVocabulary({{prefix + "_scene.h5"}}, prefix + "_vocabulary.h5", vo);
    RunAverageDescriptors({prefix + "_scene.h5", ""}, prefix + "_descriptors.h5",
                          AverageDescriptorsOptions());
    RunAssignWords({prefix + "_descriptors.h5", prefix + "_vocabulary.h5"}, prefix + "_words.h5",
                   AssignWordsOptions());
  }

  // Runs the binary; returns its exit code, stderr in *err.
  static int Compress(const std::string& args, std::string* err = nullptr) {
    const std::string err_path = dir_ + "/stderr.txt";
    const std::string cmd =
        std::string(HYBRIDMAP_BIN_DIR) + "/compress " + args + " 2> " + err_path;
    const int status = std::system(cmd.c_str());
    if (err != nullptr) {
      std::ifstream in(err_path);
      std::stringstream text;
      text << in.rdbuf();
      *err = text.str();
    }
    return WEXITSTATUS(status);
  }

  static std::string Inputs(const std::string& scene, const std::string& desc,
                            const std::string& words, const std::string& vocab) {
    return "--scene " + dir_ + "/" + scene + "_scene.h5 --descriptors " + dir_ + "/" + desc +
           "_descriptors.h5 --words " + dir_ + "/" + words + "_words.h5 --vocabulary " + dir_ +
           "/" + vocab + "_vocabulary.h5";
  }

  static std::string dir_;
};
std::string CompressTool::dir_;

TEST_F(CompressTool, WritesAMapWithinBudget) {
  const std::string out = dir_ + "/map.h5";
  std::string err;
  ASSERT_EQ(
      Compress(Inputs("a", "a", "a", "a") + " --compression.budget 0.05 --output " + out, &err), 0)
      << err;
  EXPECT_NE(err.find("budget"), std::string::npos) << "progress on stderr";
  const HybridMap map = ReadMap(out);
  const MapAttributes& a = map.attributes;
  EXPECT_EQ(a.options.method, CompressionMethod::kHybrid);
  EXPECT_DOUBLE_EQ(a.options.budget, 0.05);
  EXPECT_GT(map.NumFullPoints(), 0);
  EXPECT_GT(map.NumCompressedPoints(), map.NumFullPoints());
  const int64_t size = static_cast<int64_t>(std::filesystem::file_size(out));
  EXPECT_LE(size, a.budget_bytes);
  EXPECT_GE(size, 0.9 * a.budget_bytes);
  EXPECT_EQ(a.scene_checksum, FileChecksum(dir_ + "/a_scene.h5"));
  EXPECT_EQ(a.vocabulary_checksum, FileChecksum(dir_ + "/a_vocabulary.h5"));
  EXPECT_EQ(a.vocabulary_num_words, 200);
  EXPECT_EQ(a.vocabulary_bytes,
            static_cast<int64_t>(std::filesystem::file_size(dir_ + "/a_vocabulary.h5")));
  EXPECT_EQ(map.images.size(), 60);
}

// A budget in bytes: the file is at most that size and fills it.
TEST_F(CompressTool, BudgetAsASize) {
  const std::string out = dir_ + "/map_kb.h5";
  std::string err;
  ASSERT_EQ(
      Compress(Inputs("a", "a", "a", "a") + " --compression.budget 60kB --output " + out, &err), 0)
      << err;
  const HybridMap map = ReadMap(out);
  const MapAttributes& a = map.attributes;
  EXPECT_EQ(a.options.budget_size_bytes, 60000);
  EXPECT_EQ(a.budget_bytes, 60000);
  const int64_t size = static_cast<int64_t>(std::filesystem::file_size(out));
  EXPECT_LE(size, 60000);
  EXPECT_GE(size, 0.9 * 60000);
  EXPECT_EQ(size, a.bytes_used);
  EXPECT_GT(map.NumFullPoints(), 0);
  EXPECT_GT(map.NumCompressedPoints(), 0);
}

TEST_F(CompressTool, BadInputFailsAndWritesNothing) {
  const std::string out = dir_ + "/bad_map.h5";
  const auto expect_failure = [&](const std::string& args, const std::string& mention) {
    std::string err;
    EXPECT_NE(Compress(args + " --output " + out, &err), 0) << args;
    EXPECT_NE(err.find(mention), std::string::npos) << "stderr: " << err;
    EXPECT_FALSE(std::filesystem::exists(out)) << args;
  };
  const std::string good = Inputs("a", "a", "a", "a");
  expect_failure(good + " --compression.budget 0", "budget");
  expect_failure(good + " --compression.budget 1", "budget");
  expect_failure(good + " --compression.budget -0.5", "budget");
  expect_failure(good + " --compression.budget 50kb", "compression.budget = '50kb'");
  expect_failure(good + " --compression.budget 20000", "needs a unit");
  expect_failure(good + " --compression.budget 100B", "fixed bytes");
  expect_failure(good + " --compression.cells_per_image 0", "cells_per_image");
  expect_failure(good + " --compression.K 0", "K");
  expect_failure(good + " --compression.method fancy", "method");
  // Point counts that do not match between the files.
  expect_failure(Inputs("a", "b", "b", "b"), "b_descriptors.h5");
  expect_failure(Inputs("a", "a", "b", "a"), "b_words.h5");
  // Words assigned with another vocabulary.
  expect_failure(Inputs("a", "a", "a", "b"), "a_words.h5");
  // No words / no descriptors.
  expect_failure(Inputs("a", "a", "missing", "a"), "missing_words.h5");
  expect_failure(Inputs("a", "missing", "a", "a"), "missing_descriptors.h5");
  // Budget too small for the image table.
  expect_failure(good + " --compression.budget 0.0001", "fixed bytes");
  // No temporary files left behind.
  for (const auto& entry : std::filesystem::directory_iterator(dir_)) {
    EXPECT_EQ(entry.path().string().find(".tmp"), std::string::npos) << entry.path();
  }
}

// --print-defaults agrees with the in-class defaults (the schema's are
// checked against the same output by the Python tests).
TEST_F(CompressTool, PrintDefaults) {
  const std::string path = dir_ + "/defaults.txt";
  ASSERT_EQ(std::system(
                (std::string(HYBRIDMAP_BIN_DIR) + "/compress --print-defaults > " + path).c_str()),
            0);
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  const CompressionOptions defaults;
  for (const std::string key : {"method: hybrid", "cells_per_image: 4", "K: 100", "beta: 10",
                                "full_share: 0.75", "seed: 0"}) {
    EXPECT_NE(text.str().find(key), std::string::npos) << key << " in\n" << text.str();
  }
  EXPECT_EQ(defaults.budget, 0.015);
}

}  // namespace
}  // namespace hybridmap
