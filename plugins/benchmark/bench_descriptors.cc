// bench_descriptors: times the descriptor stages on a Dubrovnik-sized
// synthetic scene (synthetic_scene.h), in memory:
//   1. integer-mean averaging of all observation descriptors,
//   2. a vocabulary (k-means on sampled observations; short, reported apart),
//   3. assignment of every point's mean descriptor to its word (WordAssigner),
//   4. agreement of that assignment with brute force on a sample, and the
//      speed of two baselines on that sample: the float brute force and the
//      kd-forest at the same trees/checks.
// Prints the data and settings, then as the last line exactly
//   average_s=<s> assign_s=<s> points=<n> words=<n> peak_mb=<MB>
// (assign_s includes building the search structures; peak_mb is the process's peak
// resident memory, the scene included).
#include <sys/resource.h>

#include <cstdio>

#include "hybridmap/retrieval/quantized_words.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/util/cli.h"
#include "hybridmap/util/progress.h"

namespace {

double Agreement(const std::vector<int32_t>& a, const std::vector<int32_t>& b) {
  int64_t same = 0;
  for (size_t i = 0; i < a.size(); ++i) same += a[i] == b[i];
  return static_cast<double>(same) / std::max<size_t>(a.size(), 1);
}

double PeakMb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // kB on Linux
}

}  // namespace

int main(int argc, char** argv) {
  using namespace hybridmap;
  const std::string program = "bench_descriptors";
  return RunTool(program, [&] {
    SyntheticSceneOptions scene_options;  // Dubrovnik-sized defaults
    int threads = 2;
    int num_words = 6000;
    int64_t training_descriptors = 100000;
    int training_iterations = 3;
    int64_t accuracy_sample = 2000;
    WordAssignerOptions assign;
    ArgParser parser(program,
                     "Benchmark of average_descriptors / assign_words on a synthetic "
                     "Dubrovnik-sized scene (in memory).");
    parser.Add("num-points", &scene_options.num_points, "3D points");
    parser.Add("num-images", &scene_options.num_images, "images");
    parser.Add("mean-track-length", &scene_options.mean_track_length, "mean track length");
    parser.Add("seed", &scene_options.seed, "scene seed");
    parser.Add("words", &num_words, "vocabulary size");
    parser.Add("training-descriptors", &training_descriptors,
               "observation descriptors the bench vocabulary is trained on");
    parser.Add("training-iterations", &training_iterations,
               "k-means iterations of the bench vocabulary");
    parser.Add("trees", &assign.trees, "kd-trees of the assignment");
    parser.Add("checks", &assign.checks, "checks of the assignment");
    parser.Add("leaf-size", &assign.leaf_size, "words per kd-tree leaf of the assignment");
    std::string kernel = "auto";
    parser.Add("kernel", &kernel, "score kernel: auto, portable, avx2 or avx512-vnni");
    parser.Add("accuracy-sample", &accuracy_sample,
               "descriptors compared with brute force and timed for the baselines");
    parser.Add("threads", &threads, "worker threads");
    if (!parser.Parse(argc, argv)) return;
    assign.kernel = ParseScoreKernel(kernel);
    scene_options.threads = threads;
    scene_options.max_track_length =
        std::min(scene_options.max_track_length, scene_options.num_images);
    const Progress progress = StderrProgress(program);

    Timer timer;
    const Scene scene = GenerateSyntheticScene(scene_options, progress);
    const double generate_s = timer.Seconds();
    const int64_t P = scene.points.size();
    const int64_t O = scene.tracks.num_observations();
    int64_t max_len = 0;
    for (int64_t p = 0; p < P; ++p) {
      max_len = std::max(max_len, scene.tracks.offsets[p + 1] - scene.tracks.offsets[p]);
    }
    std::printf(
        "data: synthetic scene, %lld points, %d images, %lld observations "
        "(mean track %.2f, max %lld), %d appearance clusters, seed %llu; "
        "generated in %.1f s\n",
        static_cast<long long>(P), scene_options.num_images, static_cast<long long>(O),
        static_cast<double>(O) / std::max<int64_t>(P, 1), static_cast<long long>(max_len),
        scene_options.num_appearance_clusters, static_cast<unsigned long long>(scene_options.seed),
        generate_s);
    std::printf(
        "settings: threads %d, words %d, assignment trees %d checks %d leaf_size %d "
        "kernel %s\n",
        threads, num_words, assign.trees, assign.checks, assign.leaf_size,
        ScoreKernelName(assign.kernel).c_str());

    // 1. averaging
    timer.Restart();
    const PointDescriptors means =
        ComputeIntegerMeans(scene.tracks.offsets, scene.tracks.descriptor, threads);
    const double average_s = timer.Seconds();
    std::printf("average: %lld integer means in %.3f s\n", static_cast<long long>(means.size()),
                average_s);

    // 2. vocabulary (not part of the targets)
    timer.Restart();
    const int64_t stride = std::max<int64_t>(1, O / std::max<int64_t>(training_descriptors, 1));
    DescriptorMatrix training(std::min(training_descriptors, (O + stride - 1) / stride),
                              kDescriptorDim);
    for (int64_t i = 0; i < training.rows(); ++i)
      training.row(i) = scene.tracks.descriptor.row(i * stride);
    TrainVocabularyOptions vo;
    vo.size = num_words;
    vo.iterations = training_iterations;
    vo.max_training_descriptors = std::max<int64_t>(training.rows(), num_words);
    vo.tree_levels = 1;
    vo.threads = threads;
    const KMeansResult kmeans = KMeans(training, vo, progress);
    std::printf(
        "vocabulary: k-means %d words on %lld observation descriptors, %d iterations "
        "(training_checks %d) in %.1f s\n",
        num_words, static_cast<long long>(training.rows()), kmeans.iterations_run,
        vo.training_checks, timer.Seconds());

    // 3. assignment
    assign.threads = threads;
    timer.Restart();
    const WordAssigner assigner(kmeans.centres, assign);
    const double build_s = timer.Seconds();
    const std::vector<int32_t> words = assigner.Assign(means.descriptor);
    const double assign_s = timer.Seconds();
    std::printf(
        "assign: %lld descriptors to %d words in %.3f s by the %s (build %.3f s, "
        "%.1f us per descriptor per thread)\n",
        static_cast<long long>(words.size()), num_words, assign_s,
        assigner.exhaustive() ? "exact scan" : "kd-forest", build_s,
        1e6 * (assign_s - build_s) * threads / std::max<size_t>(words.size(), 1));

    // 4. accuracy on a sample
    const int64_t n = std::min<int64_t>(accuracy_sample, means.size());
    if (n > 0) {
      const int64_t step = means.size() / n;
      DescriptorMatrix sample(n, kDescriptorDim);
      std::vector<int32_t> approx(n);
      for (int64_t i = 0; i < n; ++i) {
        sample.row(i) = means.descriptor.row(i * step);
        approx[i] = words[i * step];
      }
      timer.Restart();
      const std::vector<int32_t> exact =
          AssignWordsExact(kmeans.centres, sample.data(), n, threads);
      const double brute_us = 1e6 * timer.Seconds() * threads / n;
      std::printf(
          "accuracy: %.2f%% of %lld sampled point descriptors get the brute-force "
          "nearest word\n",
          100.0 * Agreement(approx, exact), static_cast<long long>(n));

      // Baselines on the same sample, same threads: the float brute force
      // (AssignWordsExact) and the kd-forest forced at the same trees/checks.
      WordAssignerOptions forest_options = assign;
      forest_options.search = SearchMethod::kForest;
      const WordAssigner forest(kmeans.centres, forest_options);
      timer.Restart();
      const std::vector<int32_t> by_forest = forest.Assign(sample);
      const double forest_us = 1e6 * timer.Seconds() * threads / n;
      std::printf(
          "baselines on the %lld sampled descriptors (us per descriptor per thread): "
          "float brute force %.1f (100%% exact), kd-forest trees %d checks %d %.1f "
          "(%.2f%% exact); this run's assignment %.1f\n",
          static_cast<long long>(n), brute_us, assign.trees, assign.checks, forest_us,
          100.0 * Agreement(by_forest, exact),
          1e6 * (assign_s - build_s) * threads / std::max<size_t>(words.size(), 1));
    }
    std::printf("average_s=%.3f assign_s=%.3f points=%lld words=%d peak_mb=%.0f\n", average_s,
                assign_s, static_cast<long long>(P), num_words, PeakMb());
    std::fflush(stdout);
  });
}
