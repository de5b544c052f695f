// Benchmark of the compression methods on a synthetic Dubrovnik-sized scene
// (hybridmap/synthetic_scene.h), called by tests/benchmarks/bench_compression.py.
//
// Setup (not timed): generate the scene, average each point's observation
// descriptors, build a vocabulary of `--num_words` centres sampled from the
// point descriptors (a stand-in for train_vocabulary's k-means, same word
// assignment code) and assign words. Timed: BuildMap (budget, selection, map
// assembly; no file writing), single-threaded, once per method. Peak memory
// is the process's peak resident set (VmHWM), reset before each method, so it
// is the problem data plus that method's working memory.
//
// kcd on a large scene can be slow; with --kcd_points N (< points) kcd and a
// second hybrid run use a seeded uniform subsample of N points (all images),
// and kcd_s is extrapolated as kcd_subsample_s * hybrid_full_s /
// hybrid_subsample_s; both measured figures are printed.
//
// Last line: hybrid_s=<s> kcd_s=<s> points=<n> observations=<n> peak_mb=<MB>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "hybridmap/compression/map_builder.h"
#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/util/cli.h"

namespace hybridmap {
namespace {

double PeakMegabytes() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) {
      std::istringstream in(line.substr(6));
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
  }
  return -1;
}

void ResetPeak() {
  std::ofstream clear("/proc/self/clear_refs");
  clear << "5";
}

struct BenchScene {
  CompressionProblem problem;
  RowMatrix<double, 3> xyz;
  SceneCameras cameras;
  SceneImages images;
};

// Per-point mean of the observation descriptors, rounded.
DescriptorMatrix MeanDescriptors(const SceneTracks& tracks) {
  const int64_t n = tracks.num_points();
  DescriptorMatrix mean(n, kDescriptorDim);
  Eigen::Matrix<int32_t, 1, kDescriptorDim> sum;
  for (int64_t p = 0; p < n; ++p) {
    sum.setZero();
    const int64_t begin = tracks.offsets[p], end = tracks.offsets[p + 1];
    for (int64_t o = begin; o < end; ++o) {
      sum += tracks.descriptor.row(o).cast<int32_t>();
    }
    const int64_t len = std::max<int64_t>(1, end - begin);
    for (int d = 0; d < kDescriptorDim; ++d) {
      mean(p, d) = static_cast<uint8_t>((sum[d] + len / 2) / len);
    }
  }
  return mean;
}

BenchScene MakeBenchScene(int64_t num_points, int num_images, int num_words, int threads,
                          const Progress& progress) {
  SyntheticSceneOptions so;
  so.num_points = num_points;
  so.num_images = num_images;
  so.max_track_length = std::min(so.max_track_length, num_images);
  so.num_appearance_clusters =
      static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(20000, num_points / 10)));
  so.threads = threads;
  Scene scene = GenerateSyntheticScene(so, progress);
  BenchScene b;
  b.problem.point_descriptor = MeanDescriptors(scene.tracks);
  scene.tracks.descriptor.resize(0, kDescriptorDim);  // free 128 B / obs
  // Vocabulary: every (P / num_words)-th point descriptor.
  const int64_t words = std::min<int64_t>(num_words, num_points);
  FloatDescriptorMatrix centres(words, kDescriptorDim);
  for (int64_t w = 0; w < words; ++w) {
    centres.row(w) = b.problem.point_descriptor.row(w * num_points / words).cast<float>();
  }
  WordAssignerOptions wo;
  wo.threads = threads;
  const WordAssigner assigner(centres, wo);
  b.problem.point_word = assigner.Assign(b.problem.point_descriptor);
  b.problem.num_words = static_cast<int32_t>(words);
  b.problem.image_size = ImageSizes(scene.cameras, scene.images);
  b.problem.tracks = std::move(scene.tracks);
  b.xyz = std::move(scene.points.xyz);
  b.cameras = std::move(scene.cameras);
  b.images = std::move(scene.images);
  return b;
}

// Seeded uniform subsample of points (all images kept).
BenchScene Subsample(const BenchScene& full, int64_t n, uint64_t seed) {
  const int64_t total = full.problem.NumPoints();
  std::vector<int64_t> keep;
  keep.reserve(n);
  // Selection sampling (Knuth's algorithm S): in order, exactly n points.
  uint64_t state = seed + 0x9E3779B97F4A7C15ull;
  for (int64_t p = 0; p < total && static_cast<int64_t>(keep.size()) < n; ++p) {
    state ^= state << 13, state ^= state >> 7, state ^= state << 17;
    const double u = (state >> 11) * (1.0 / 9007199254740992.0);
    if (u * (total - p) < n - static_cast<int64_t>(keep.size())) keep.push_back(p);
  }
  BenchScene s;
  s.cameras = full.cameras;
  s.images = full.images;
  const CompressionProblem& fp = full.problem;
  CompressionProblem& sp = s.problem;
  sp.image_size = fp.image_size;
  sp.num_words = fp.num_words;
  const int64_t m = static_cast<int64_t>(keep.size());
  s.xyz.resize(m, 3);
  sp.point_descriptor.resize(m, kDescriptorDim);
  sp.point_word.resize(m);
  sp.tracks.offsets.assign(1, 0);
  std::vector<float> xy;
  for (int64_t k = 0; k < m; ++k) {
    const int64_t p = keep[k];
    s.xyz.row(k) = full.xyz.row(p);
    sp.point_descriptor.row(k) = fp.point_descriptor.row(p);
    sp.point_word[k] = fp.point_word[p];
    for (int64_t o = fp.tracks.offsets[p]; o < fp.tracks.offsets[p + 1]; ++o) {
      sp.tracks.image_index.push_back(fp.tracks.image_index[o]);
      xy.push_back(fp.tracks.keypoint(o, 0));
      xy.push_back(fp.tracks.keypoint(o, 1));
    }
    sp.tracks.offsets.push_back(static_cast<int64_t>(sp.tracks.image_index.size()));
  }
  sp.tracks.keypoint = Eigen::Map<RowMatrix<float, 2>>(xy.data(), xy.size() / 2, 2);
  return s;
}

struct Timing {
  double seconds = 0;  // fastest of the repeats
  double peak_mb = 0;
  HybridMap map;
  CompressionResult selection;
};

Timing TimeMethod(const BenchScene& scene, CompressionOptions options, const std::string& scratch,
                  int repeat) {
  Timing t;
  for (int r = 0; r < std::max(1, repeat); ++r) {
    ResetPeak();
    const Timer timer;
    t.map = BuildMap(scene.problem, scene.xyz, scene.images, options, MapAttributes(), scratch,
                     &t.selection);
    const double s = timer.Seconds();
    t.seconds = r == 0 ? s : std::min(t.seconds, s);
    t.peak_mb = std::max(t.peak_mb, PeakMegabytes());
  }
  return t;
}

int Run(int argc, const char* const* argv) {
  int64_t points = 1886884;
  int images = 6044;
  int num_words = 6000;
  int threads = 2;
  int64_t kcd_points = 0;
  int repeat = 3;
  std::string methods_text = "hybrid,kcover,kcd,random";
  std::string scaling_text = "10000,100000,1000000";
  CompressionOptions options;
  std::string scratch = std::filesystem::temp_directory_path().string();
  ArgParser args("bench_compression",
                 "Times compression methods on a synthetic Dubrovnik-sized scene.");
  args.Add("points", &points, "points of the synthetic scene");
  args.Add("images", &images, "images of the synthetic scene");
  args.Add("num_words", &num_words, "vocabulary size (words sampled from point descriptors)");
  args.Add("threads", &threads, "threads for scene generation and word assignment (setup only)");
  args.Add("budget", &options.budget, "compression budget (fraction)");
  args.Add("methods", &methods_text, "comma-separated methods to time");
  args.Add("scaling", &scaling_text,
           "comma-separated point counts for hybrid scaling runs ('' = none)");
  args.Add("kcd_points", &kcd_points, "run kcd on a subsample of this many points (0 = all)");
  args.Add("repeat", &repeat, "runs per method; the fastest is reported");
  args.Add("scratch_dir", &scratch, "folder for the fixed-bytes scratch file");
  if (!args.Parse(argc, argv)) return 0;
  const Progress progress = StderrProgress("bench_compression");

  Timer setup;
  const BenchScene scene = MakeBenchScene(points, images, num_words, threads, progress);
  const int64_t num_obs = scene.problem.NumObservations();
  std::printf("scene points=%lld images=%d observations=%lld words=%d setup_s=%.1f\n",
              static_cast<long long>(scene.problem.NumPoints()), images,
              static_cast<long long>(num_obs), scene.problem.num_words, setup.Seconds());
  std::fflush(stdout);

  double hybrid_s = -1, kcd_s = -1, hybrid_peak = 0;
  std::vector<std::pair<std::string, double>> seconds;
  for (const std::string& name : SplitCommaList(methods_text)) {
    CompressionOptions o = options;
    o.method = CompressionMethodFromName(name);
    const bool sub = o.method == CompressionMethod::kKCD && kcd_points > 0 &&
                     kcd_points < scene.problem.NumPoints();
    double s, peak;
    HybridMap map;
    CompressionResult selection;
    if (sub) {
      const BenchScene small = Subsample(scene, kcd_points, 1);
      o.method = CompressionMethod::kHybrid;
      const Timing h = TimeMethod(small, o, scratch, repeat);
      o.method = CompressionMethod::kKCD;
      Report(progress, "kcd on a subsample of " + std::to_string(kcd_points) + " points");
      Timing k = TimeMethod(small, o, scratch, repeat);
      std::printf("kcd_subsample points=%lld kcd_s=%.3f hybrid_s=%.3f ratio=%.1f\n",
                  static_cast<long long>(kcd_points), k.seconds, h.seconds, k.seconds / h.seconds);
      // Extrapolate by hybrid's own scaling between subsample and full scene.
      s = hybrid_s > 0 ? k.seconds * hybrid_s / h.seconds : -1;
      peak = k.peak_mb;
      map = std::move(k.map);
      selection = std::move(k.selection);
    } else {
      Report(progress, "timing " + name);
      Timing t = TimeMethod(scene, o, scratch, repeat);
      s = t.seconds;
      peak = t.peak_mb;
      map = std::move(t.map);
      selection = std::move(t.selection);
    }
    const MapAttributes& a = map.attributes;
    std::printf(
        "method=%s seconds=%.3f%s peak_mb=%.0f full=%lld compressed=%lld "
        "full_images=%lld rounds=%d gain_evaluations=%lld budget_bytes=%lld "
        "fixed_bytes=%lld bytes_used=%lld\n",
        name.c_str(), s, sub ? " (extrapolated)" : "", peak,
        static_cast<long long>(map.NumFullPoints()),
        static_cast<long long>(map.NumCompressedPoints()),
        static_cast<long long>(map.full_image_index.size()), selection.num_rounds,
        static_cast<long long>(selection.num_gain_evaluations),
        static_cast<long long>(a.budget_bytes), static_cast<long long>(a.fixed_bytes),
        static_cast<long long>(a.bytes_used));
    std::fflush(stdout);
    seconds.emplace_back(name, s);
    if (o.method == CompressionMethod::kHybrid) {
      hybrid_s = s;
      hybrid_peak = peak;
    }
    if (o.method == CompressionMethod::kKCD) kcd_s = s;
  }
  if (kcd_s > 0) {
    for (const auto& [name, s] : seconds) {
      std::printf("ratio_to_kcd method=%s %.3f\n", name.c_str(), s / kcd_s);
    }
  }

  for (const std::string& n_text : SplitCommaList(scaling_text)) {
    const int64_t n = std::stoll(n_text);
    const int imgs = static_cast<int>(
        std::max<int64_t>(30, static_cast<int64_t>(images) * n / std::max<int64_t>(1, points)));
    const BenchScene small = MakeBenchScene(n, imgs, num_words, threads, progress);
    CompressionOptions o = options;
    const Timing t = TimeMethod(small, o, scratch, repeat);
    std::printf("scaling method=hybrid points=%lld images=%d observations=%lld seconds=%.3f\n",
                static_cast<long long>(n), imgs,
                static_cast<long long>(small.problem.NumObservations()), t.seconds);
    std::fflush(stdout);
  }

  std::printf("hybrid_s=%.3f kcd_s=%.3f points=%lld observations=%lld peak_mb=%.0f\n", hybrid_s,
              kcd_s, static_cast<long long>(scene.problem.NumPoints()),
              static_cast<long long>(num_obs), hybrid_peak);
  return 0;
}

}  // namespace
}  // namespace hybridmap

int main(int argc, char** argv) {
  return hybridmap::RunTool("bench_compression", [&] { hybridmap::Run(argc, argv); });
}
