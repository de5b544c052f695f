// Localization against maps of growing size with the same queries, called by
// tests/benchmarks/bench_localization_scale.py.
//
// Setup: a Dubrovnik-sized synthetic scene (scene/synthetic_scene.h; 1.9M
// points, 6,044 ring images by default) and held-out query images
// (GenerateSyntheticQueries: ground-truth poses, features of visible points
// with the map's descriptor noise model, clutter features that match
// nothing). Map sizes: for each requested point count, the smallest arc of
// ring images around the queries holding at least that many points
// (SyntheticSceneArc; the whole ring for the full size). Arcs are nested and
// all contain every query's visible points, so every map serves the same
// queries and only the distractors grow.
//
// Per size: the pipeline of localization_scale.h at the workflow's defaults
// (integer-mean descriptors, vocabulary by the size rule, hybrid compression
// at 1.5%, the default localizer on one thread), then per query: registered,
// ms per query (from descriptors to pose: word assignment, matching, RANSAC,
// refinement; feature extraction is not part of it), CPU ms of the thread,
// and the pose error against the ground truth. Peak memory per stage.
//
// Last line: points=<n> registered_pct=<%> median_ms=<ms> p90_ms=<ms>
// ms_ratio_1.9M_vs_100K=<ratio> (the largest map; medians and p90 of the
// queries' thread CPU ms; the ratio of the largest map's median to that of
// the size nearest 100K points).
//
// B90 mode (--methods, one size): the setup stages (descriptors, vocabulary,
// words) run once; then the uncompressed reference (method none) and, per
// method and budget (--budgets, fractions of the uncompressed map's bytes),
// BuildMap at the default compression options with that method and budget,
// and the same queries localized. Printed per map: registered, correct, median
// CPU ms, full / compressed points and bytes; per method its B90, the smallest
// budget at which it registers >= 90% of what the reference registers (as
// tests/benchmarks/bench_operating_point.py on the real scenes). Last line:
// points=<n> hybrid_b90_pct=<%> best_baseline=<method> best_baseline_b90_pct=<%>
// ratio=<hybrid / best baseline B90> ('-' where no budget reaches 90%).
#include <cstdio>
#include <map>
#include <numeric>

#include "benchmark/localization_scale.h"
#include "hybridmap/util/cli.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

std::vector<int64_t> SplitSizes(const std::string& text) {
  std::vector<int64_t> out;
  for (const std::string& item : SplitCommaList(text)) out.push_back(std::stoll(item));
  return out;
}

std::string PercentText(double fraction) {
  if (!(fraction >= 0)) return "-";
  char text[32];
  std::snprintf(text, sizeof(text), "%g", 100.0 * fraction);
  return text;
}

// One map of the B90 sweep.
struct SweepRow {
  std::string method;
  double budget = 0;   // fraction; 1 for the reference
  bool built = false;  // false: the budget does not cover the fixed bytes
  int64_t registered = 0, correct = 0;
  double median_ms = 0, p90_ms = 0, mean_ms = 0, compress_s = 0;
  int64_t point_bytes = 0;  // map bytes minus fixed bytes
};

void PrintSweepRow(int64_t points, const SweepRow& row, const ScaleRun& run) {
  if (!row.built) {
    std::printf("sweep points=%lld method=%s budget_pct=%s status=below_fixed_bytes\n",
                static_cast<long long>(points), row.method.c_str(),
                PercentText(row.budget).c_str());
    std::fflush(stdout);
    return;
  }
  std::printf(
      "sweep points=%lld method=%s budget_pct=%s status=ok registered=%lld correct=%lld "
      "queries=%lld median_ms=%.2f p90_ms=%.2f mean_ms=%.2f full=%lld compressed=%lld "
      "map_bytes=%lld fixed_bytes=%lld uncompressed_bytes=%lld compress_s=%.2f\n",
      static_cast<long long>(points), row.method.c_str(), PercentText(row.budget).c_str(),
      static_cast<long long>(row.registered), static_cast<long long>(row.correct),
      static_cast<long long>(run.results.size()), row.median_ms, row.p90_ms, row.mean_ms,
      static_cast<long long>(run.full_points), static_cast<long long>(run.compressed_points),
      static_cast<long long>(run.map_bytes), static_cast<long long>(run.fixed_bytes),
      static_cast<long long>(run.uncompressed_bytes), row.compress_s);
  std::fflush(stdout);
}

// B90 mode: one setup, then the reference and every method x budget.
void RunB90(Scene subset, const SyntheticQueries& queries, const ScalePipelineOptions& po,
            const std::vector<std::string>& methods, std::vector<double> budgets,
            const Progress& progress) {
  ScaleRun setup_run;
  const ScaleSetup setup = PrepareScaleSetup(std::move(subset), po, &setup_run, progress);
  const int64_t points = setup_run.points;
  std::printf(
      "map points=%lld images=%lld observations=%lld words=%lld training_descriptors=%lld\n",
      static_cast<long long>(points), static_cast<long long>(setup_run.images),
      static_cast<long long>(setup_run.observations), static_cast<long long>(setup_run.words),
      static_cast<long long>(setup_run.training_descriptors));
  for (const StageMeasure& m : setup_run.stages) {
    std::printf("stage points=%lld name=%s seconds=%.2f start_mb=%.0f peak_mb=%.0f\n",
                static_cast<long long>(points), m.name.c_str(), m.seconds, m.start_mb, m.peak_mb);
  }
  std::fflush(stdout);

  auto localize = [&](const std::string& method, double budget) {
    CompressionOptions compression = po.compression;
    compression.method = CompressionMethodFromName(method);
    if (compression.method != CompressionMethod::kNone) {  // kNone ignores the budget
      compression.budget = budget;
      compression.budget_size_bytes = 0;
    }
    SweepRow row;
    row.method = method;
    row.budget = budget;
    ScaleRun run;
    HybridMap map;
    try {
      map = CompressScaleMap(setup, compression, po, &run, progress);
    } catch (const InputError& e) {  // the budget does not cover the fixed bytes
      Report(progress, method + " at " + PercentText(budget) + "%: " + e.what());
      PrintSweepRow(points, row, run);
      return row;
    }
    row.compress_s = run.stages.back().seconds;
    row.point_bytes = run.map_bytes - run.fixed_bytes;
    LocalizeScaleQueries(map, setup.vocabulary, queries, po, &run, progress);
    row.built = true;
    row.registered = run.NumRegistered();
    row.correct = run.NumCorrect();
    std::vector<double> cpu;
    for (const QueryResult& r : run.results) cpu.push_back(r.cpu_ms_total);
    row.median_ms = Quantile(cpu, 0.5);
    row.p90_ms = Quantile(cpu, 0.9);
    row.mean_ms = cpu.empty() ? 0.0 : std::accumulate(cpu.begin(), cpu.end(), 0.0) / cpu.size();
    PrintSweepRow(points, row, run);
    return row;
  };

  const SweepRow reference = localize("none", 1.0);
  std::sort(budgets.begin(), budgets.end());
  std::map<std::string, double> b90;  // -1: no budget reaches 90%
  // The point bytes (map minus fixed bytes) of the map at the B90: the
  // fixed bytes (image table, attributes) are ~0.27% of the uncompressed map
  // here, a floor under every method's B90.
  std::map<std::string, int64_t> b90_point_bytes;
  for (const std::string& method : methods) {
    b90[method] = -1;
    b90_point_bytes[method] = -1;
    for (const double budget : budgets) {
      const SweepRow row = localize(method, budget);
      if (b90[method] < 0 && row.built &&
          static_cast<double>(row.registered) >= 0.9 * static_cast<double>(reference.registered)) {
        b90[method] = budget;
        b90_point_bytes[method] = row.point_bytes;
      }
    }
  }
  std::string best;
  for (const std::string& method : methods) {
    std::printf(
        "b90 points=%lld method=%s b90_pct=%s point_bytes_at_b90=%lld reference_registered=%lld\n",
        static_cast<long long>(points), method.c_str(), PercentText(b90[method]).c_str(),
        static_cast<long long>(b90_point_bytes[method]),
        static_cast<long long>(reference.registered));
    if (method == "hybrid" || method == "none" || b90[method] < 0) continue;
    if (best.empty() || b90[method] < b90[best]) best = method;
  }
  const double hybrid = b90.count("hybrid") ? b90["hybrid"] : -1;
  const double best_b90 = best.empty() ? -1 : b90[best];
  if (!best.empty() && b90_point_bytes["hybrid"] > 0)
    std::printf("b90 points=%lld point_bytes_ratio=%.3f (hybrid / %s, bytes beyond the fixed)\n",
                static_cast<long long>(points),
                static_cast<double>(b90_point_bytes["hybrid"]) / b90_point_bytes[best],
                best.c_str());
  std::string ratio = "-";
  if (hybrid > 0 && best_b90 > 0) {
    char text[32];
    std::snprintf(text, sizeof(text), "%.3f", hybrid / best_b90);
    ratio = text;
  }
  std::printf("points=%lld hybrid_b90_pct=%s best_baseline=%s best_baseline_b90_pct=%s ratio=%s\n",
              static_cast<long long>(points), PercentText(hybrid).c_str(),
              best.empty() ? "-" : best.c_str(), PercentText(best_b90).c_str(), ratio.c_str());
}

// The smallest half-width >= min_half_width whose arc holds >= n points.
int HalfWidthForPoints(const Scene& scene, int centre, int64_t n, int min_half_width) {
  const int max_half = static_cast<int>(scene.images.size()) / 2;
  int lo = min_half_width, hi = max_half;
  if (CountSyntheticSceneArcPoints(scene, centre, hi) < n) return hi;
  while (lo < hi) {
    const int mid = (lo + hi) / 2;
    if (CountSyntheticSceneArcPoints(scene, centre, mid) >= n) {
      hi = mid;
    } else {
      lo = mid + 1;
    }
  }
  return lo;
}

int Run(int argc, const char* const* argv) {
  SyntheticSceneOptions so;
  SyntheticQueryOptions qo;
  ScalePipelineOptions po;
  std::string sizes_text = "10000,100000,1000000,0";
  std::string methods_text, budgets_text = "0.0025,0.005,0.0075,0.01,0.015,0.02,0.03,0.05";
  int threads = 2;
  ArgParser args("bench_localization_scale",
                 "Localizes the same synthetic queries against hybrid maps (1.5%) of growing "
                 "size.");
  args.Add("points", &so.num_points, "points of the full synthetic scene");
  args.Add("images", &so.num_images, "ring images of the full scene");
  args.Add("sizes", &sizes_text,
           "comma-separated map sizes in points (0 or >= points: the full scene)");
  args.Add("num_queries", &qo.num_queries, "query images");
  args.Add("min_features", &qo.min_features, "fewest features of a query");
  args.Add("max_features", &qo.max_features, "most features of a query");
  args.Add("clutter_fraction", &qo.clutter_fraction, "share of query features matching nothing");
  args.Add("camera_source", &qo.camera_source, "camera_source of the queries (exif / guessed)");
  args.Add("seed", &so.seed, "seed of the scene and the queries");
  args.Add("threads", &threads,
           "threads of scene generation, descriptors, vocabulary, words (localization: 1)");
  args.Add("vocabulary_size", &po.vocabulary_size,
           "words of every size's vocabulary (0: the size rule, points / 100 in [250, 6000])");
  args.Add("max_centre_error", &po.max_centre_error, "correct pose: camera centre error (m)");
  args.Add("max_rotation_error_deg", &po.max_rotation_error_deg,
           "correct pose: rotation error (degrees)");
  args.Add("scratch_dir", &po.scratch_dir, "folder for scratch files");
  args.Add("save_dir", &po.save_dir,
           "write each size's map.h5, vocabulary.h5, queries.h5 here ('' = none)");
  args.Add("methods", &methods_text,
           "B90 mode: comma-separated compression methods (hybrid, kcover, kcd, random) swept "
           "over --budgets on one size ('' = the scale mode)");
  args.Add("budgets", &budgets_text,
           "B90 mode: comma-separated budgets, fractions of the uncompressed map's bytes");
  args.Add("cells_per_image", &po.compression.cells_per_image,
           "compression.cells_per_image of every map (the workflow's default)");
  args.Add("min_cell_points", &po.compression.min_cell_points,
           "compression.min_cell_points of the hybrid maps (the workflow's default)");
  args.Add("budget_cover", &po.compression.budget_cover,
           "compression.budget_cover of every map (the workflow's default)");
  args.Add("full_share", &po.compression.full_share,
           "compression.full_share of the hybrid maps (the workflow's default)");
  args.Add("ratio_test_cell_points", &po.localization.matching.ratio_test_cell_points,
           "localization.ratio_test_cell_points of every localization (the workflow's default)");
  args.Add("max_num_matches", &po.localization.matching.max_num_matches,
           "localization.max_num_matches (N_t) of every localization (the workflow's default)");
  args.Add("retry_without_limit", &po.localization.retry_without_limit,
           "localization.retry_without_limit of every localization (the workflow's default; "
           "--retry_without_limit=false: off)");
  std::string compressed_order = CompressedOrderName(po.compression.compressed_order);
  args.Add("compressed_order", &compressed_order,
           "compression.compressed_order of the hybrid maps (the workflow's default)");
  if (!args.Parse(argc, argv)) return 0;
  po.compression.compressed_order = CompressedOrderFromName(compressed_order);
  const std::vector<std::string> methods = SplitCommaList(methods_text);
  std::vector<double> budgets;
  for (const std::string& item : SplitCommaList(budgets_text)) budgets.push_back(std::stod(item));
  for (const std::string& method : methods) {
    if (CompressionMethodFromName(method) == CompressionMethod::kNone)
      throw std::invalid_argument("--methods: 'none' is the reference, always run");
  }
  for (const double b : budgets) {
    if (!(b > 0 && b < 1))
      throw std::invalid_argument("--budgets: " + std::to_string(b) + " is not in (0, 1)");
  }
  if (!methods.empty() && (SplitSizes(sizes_text).size() != 1 || budgets.empty()))
    throw std::invalid_argument("--methods needs exactly one --sizes and at least one --budgets");
  const Progress progress = StderrProgress("bench_localization_scale");
  so.max_track_length = std::min(so.max_track_length, so.num_images);
  so.num_appearance_clusters = static_cast<int>(
      std::max<int64_t>(1, std::min<int64_t>(so.num_appearance_clusters, so.num_points / 10)));
  so.threads = threads;
  qo.seed = so.seed;
  qo.threads = threads;
  po.threads = threads;

  ResetPeakResidentSet();
  Timer timer;
  Scene scene = GenerateSyntheticScene(so, progress);
  const double generate_s = timer.Seconds();
  const double generate_mb = ProcStatusMegabytes("VmHWM");
  timer.Restart();
  const SyntheticQueries queries = GenerateSyntheticQueries(scene, so, qo);
  const double queries_s = timer.Seconds();
  std::vector<double> visible, candidates, features;
  for (int64_t q = 0; q < queries.queries.size(); ++q) {
    visible.push_back(queries.visible_offsets[q + 1] - queries.visible_offsets[q]);
    candidates.push_back(queries.num_candidates[q]);
    features.push_back(queries.queries.NumFeatures(q));
  }
  std::printf(
      "scene points=%lld images=%d observations=%lld appearance_clusters=%d generate_s=%.1f "
      "peak_mb=%.0f\n",
      static_cast<long long>(scene.points.size()), so.num_images,
      static_cast<long long>(scene.tracks.num_observations()), so.num_appearance_clusters,
      generate_s, generate_mb);
  std::printf(
      "queries n=%lld camera_source=%s clutter_fraction=%.2f median_features=%.0f "
      "median_visible=%.0f median_candidates=%.0f generate_s=%.1f\n",
      static_cast<long long>(queries.queries.size()), qo.camera_source.c_str(), qo.clutter_fraction,
      Quantile(features, 0.5), Quantile(visible, 0.5), Quantile(candidates, 0.5), queries_s);
  std::fflush(stdout);

  const int centre = so.num_images / 2;
  const int min_half = qo.query_arc + qo.visibility_window + 1;
  std::vector<int64_t> sizes = SplitSizes(sizes_text);
  for (int64_t& n : sizes)
    if (n <= 0 || n > scene.points.size()) n = scene.points.size();
  std::sort(sizes.begin(), sizes.end());
  sizes.erase(std::unique(sizes.begin(), sizes.end()), sizes.end());

  if (!methods.empty()) {
    const int64_t n = sizes[0];
    const bool full = n >= scene.points.size();
    const int half = full ? so.num_images / 2 : HalfWidthForPoints(scene, centre, n, min_half);
    Report(progress,
           "map of " + std::to_string(n) + " points: arc of +-" + std::to_string(half) + " images");
    Scene subset = full ? std::move(scene) : SyntheticSceneArc(scene, centre, half);
    scene = Scene();
    RunB90(std::move(subset), queries, po, methods, budgets, progress);
    return 0;
  }

  struct Row {
    int64_t points;
    double median_ms, p90_ms, median_wall_ms;
  };
  std::vector<Row> rows;
  ScaleRun last;
  double process_peak_mb = generate_mb;
  for (size_t s = 0; s < sizes.size(); ++s) {
    const int64_t n = sizes[s];
    const bool full = n >= scene.points.size();
    const int half = full ? so.num_images / 2 : HalfWidthForPoints(scene, centre, n, min_half);
    Report(progress,
           "map of " + std::to_string(n) + " points: arc of +-" + std::to_string(half) + " images");
    // The full size comes last and consumes the scene.
    Scene subset = full ? std::move(scene) : SyntheticSceneArc(scene, centre, half);
    ScaleRun run = RunScalePipeline(std::move(subset), queries, po, progress);
    std::vector<double> cpu, wall, words, matching, ransac, refine, unique, multi, inliers, iters;
    std::vector<double> ce, re;
    for (size_t q = 0; q < run.results.size(); ++q) {
      const QueryResult& r = run.results[q];
      cpu.push_back(r.cpu_ms_total);
      wall.push_back(r.ms_total);
      words.push_back(r.ms_words);
      matching.push_back(r.ms_matching);
      ransac.push_back(r.ms_ransac);
      refine.push_back(r.ms_refinement);
      unique.push_back(r.num_unique_matches);
      multi.push_back(r.num_multi_matches);
      inliers.push_back(r.num_inliers);
      iters.push_back(r.num_ransac_iterations);
      if (r.registered) {
        ce.push_back(run.centre_error[q]);
        re.push_back(run.rotation_error_deg[q]);
      }
    }
    const double nq = std::max<double>(1, run.results.size());
    const double registered_pct = 100.0 * run.NumRegistered() / nq;
    const double correct_pct = 100.0 * run.NumCorrect() / nq;
    std::printf(
        "map points=%lld images=%lld observations=%lld words=%lld training_descriptors=%lld "
        "full=%lld compressed=%lld map_bytes=%lld\n",
        static_cast<long long>(run.points), static_cast<long long>(run.images),
        static_cast<long long>(run.observations), static_cast<long long>(run.words),
        static_cast<long long>(run.training_descriptors), static_cast<long long>(run.full_points),
        static_cast<long long>(run.compressed_points), static_cast<long long>(run.map_bytes));
    for (const StageMeasure& m : run.stages) {
      std::printf("stage points=%lld name=%s seconds=%.2f start_mb=%.0f peak_mb=%.0f\n",
                  static_cast<long long>(run.points), m.name.c_str(), m.seconds, m.start_mb,
                  m.peak_mb);
    }
    std::printf(
        "queries points=%lld median: unique=%.0f multi=%.0f inliers=%.0f ransac_iterations=%.0f "
        "ms_words=%.2f ms_matching=%.2f ms_ransac=%.2f ms_refinement=%.2f; registered median "
        "centre_error=%.3f rotation_error_deg=%.3f\n",
        static_cast<long long>(run.points), Quantile(unique, 0.5), Quantile(multi, 0.5),
        Quantile(inliers, 0.5), Quantile(iters, 0.5), Quantile(words, 0.5), Quantile(matching, 0.5),
        Quantile(ransac, 0.5), Quantile(refine, 0.5), Quantile(ce, 0.5), Quantile(re, 0.5));
    const Row row{run.points, Quantile(cpu, 0.5), Quantile(cpu, 0.9), Quantile(wall, 0.5)};
    std::printf(
        "size points=%lld registered_pct=%.1f correct_pct=%.1f median_ms=%.2f p90_ms=%.2f "
        "median_wall_ms=%.2f p90_wall_ms=%.2f compress_peak_mb=%.0f localize_peak_mb=%.0f\n",
        static_cast<long long>(run.points), registered_pct, correct_pct, row.median_ms, row.p90_ms,
        row.median_wall_ms, Quantile(wall, 0.9), run.stages[3].peak_mb, run.stages[4].peak_mb);
    std::fflush(stdout);
    rows.push_back(row);
    for (const StageMeasure& m : run.stages) process_peak_mb = std::max(process_peak_mb, m.peak_mb);
    if (s + 1 == sizes.size()) last = std::move(run);
  }
  // Baseline: the size nearest 100K points.
  double ratio = -1;
  if (rows.size() >= 2) {
    const Row* base = &rows[0];
    for (const Row& r : rows)
      if (std::abs(std::log(r.points / 1e5)) < std::abs(std::log(base->points / 1e5))) base = &r;
    if (base != &rows.back()) ratio = rows.back().median_ms / base->median_ms;
  }
  // getrusage's ru_maxrss follows the per-stage resets (clear_refs), so the
  // process peak is the largest stage peak.
  std::printf("process peak_mb=%.0f\n", process_peak_mb);
  const double nq = std::max<double>(1, last.results.size());
  std::printf(
      "points=%lld registered_pct=%.1f median_ms=%.2f p90_ms=%.2f ms_ratio_1.9M_vs_100K=%.3f\n",
      static_cast<long long>(rows.back().points), 100.0 * last.NumRegistered() / nq,
      rows.back().median_ms, rows.back().p90_ms, ratio);
  return 0;
}

}  // namespace
}  // namespace hybridmap

int main(int argc, char** argv) {
  return hybridmap::RunTool("bench_localization_scale", [&] { hybridmap::Run(argc, argv); });
}
