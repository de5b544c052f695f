// End to end at the defaults on a small version of the localization scale
// benchmark (plugins/benchmark/bench_localization_scale.cc): a synthetic
// scene of ~12K points on a ring of 40 images (the point density of the
// Dubrovnik-sized scene), held-out queries with clutter, and the same
// pipeline (localization_scale.h: size-rule vocabulary, hybrid map at 1.5%,
// default localizer on one thread).
#include <gtest/gtest.h>

#include "benchmark/localization_scale.h"

namespace hybridmap {
namespace {

// Registered and correct counts of the small scene's 10 queries with `po`.
ScaleRun RunSmallScene(ScalePipelineOptions po) {
  SyntheticSceneOptions so = SyntheticSceneOptions::Small(12400, 40);
  so.seed = 3;
  so.threads = 2;
  const Scene scene = GenerateSyntheticScene(so);
  SyntheticQueryOptions qo;  // defaults: 2,000-4,000 features, 60% clutter, EXIF focal
  qo.num_queries = 10;
  qo.seed = 3;
  const SyntheticQueries queries = GenerateSyntheticQueries(scene, so, qo);
  po.threads = 2;
  return RunScalePipeline(scene, queries, po);
}

void ExpectCorrectPoses(const ScaleRun& run) {
  EXPECT_GT(run.full_points, 0);
  EXPECT_GT(run.compressed_points, 0);
  ASSERT_EQ(run.results.size(), 10u);
  int64_t wrong = 0;
  for (size_t q = 0; q < run.results.size(); ++q) {
    const QueryResult& r = run.results[q];
    EXPECT_TRUE(r.error.empty()) << r.error;
    if (r.registered && !run.correct[q]) {
      ++wrong;
      ADD_FAILURE() << r.name << ": centre error " << run.centre_error[q] << ", rotation error "
                    << run.rotation_error_deg[q] << " deg";
    }
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_GE(run.NumCorrect(), 9) << run.NumRegistered() << " registered";
}

TEST(SyntheticLocalization, QueriesRegisterWithCorrectPosesAtTheDefaults) {
  // Default compression (hybrid, 1.5%) and localization options.
  const ScaleRun run = RunSmallScene(ScalePipelineOptions());
  EXPECT_EQ(run.words, 250);  // 12,400 / 100 = 124: the size rule's least size
  ExpectCorrectPoses(run);
}

// The parts of the defaults that only large maps reach, on the small scene:
// ratio-test cells (the 1.9M-point map's ~630 full points a cell are ~10 a
// cell here, a harder test for the approximation) and uniform draws (the
// paper's sampling, against the ratio weights of the default).
TEST(SyntheticLocalization, RatioTestCellsAndUniformDrawsStillRegister) {
  ScalePipelineOptions cells;
  cells.localization.matching.ratio_test_cell_points = 8;
  ExpectCorrectPoses(RunSmallScene(cells));
  ScalePipelineOptions uniform;
  uniform.localization.pose.sampling_weights = "uniform";
  ExpectCorrectPoses(RunSmallScene(uniform));
}

}  // namespace
}  // namespace hybridmap
