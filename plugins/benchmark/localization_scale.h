// The map-building and localization pipeline of the localization scale
// benchmark (bench_localization_scale.cc), shared with its test
// (src/hybridmap/localization/synthetic_localization_test.cc), on a synthetic
// scene and its queries (scene/synthetic_scene.h), in memory.
//
// Each stage runs the algorithm its workflow stage runs, with that stage's
// default options (the config schema's defaults):
//   descriptors  average_descriptors, integer_mean (ComputeIntegerMeans);
//   vocabulary   train_vocabulary with vocabulary.size 0: the size rule
//                points / 100 clamped to [250, 6000] (VocabularySizeForPoints),
//                k-means on up to 500,000 sampled observation descriptors,
//                the vocabulary tree; written to and read back from a scratch
//                vocabulary.h5, so the centres are the stored uint8 ones;
//   words        assign_words (WordAssigner, default trees / checks);
//   compress     BuildMap at the default CompressionOptions (hybrid, 1.5%);
//                the observation descriptors are dropped first, as the
//                compress stage reads the scene without them;
//   localize     Localizer at the default LocalizationOptions (one thread,
//                query words by the vocabulary tree, VPS with the global
//                ratio test, multi-matches, P3P for known / EXIF focals).
// `threads` applies to the setup stages only (descriptors, vocabulary,
// words); compression is single-threaded and localization runs one query at a
// time on one thread (LocalizationOptions::threads = 1).
//
// RunScalePipeline runs them all; its parts (PrepareScaleSetup: descriptors,
// vocabulary, words; CompressScaleMap; LocalizeScaleQueries) let the B90 mode
// of the benchmark build maps of several methods and budgets from one
// vocabulary.
//
// Memory: before each stage the process's peak resident set is reset to its
// current size (/proc/self/clear_refs, "5"), and VmHWM read after it, so a
// stage's peak is what the process held at its start plus the stage's own
// working memory at its highest; both are reported.
#pragma once

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "hybridmap/compression/map_builder.h"
#include "hybridmap/localization/localizer.h"
#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/scene/descriptors.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/stages/train_vocabulary.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {

// A field of /proc/self/status in MB ("VmHWM", "VmRSS"); -1 if unavailable.
inline double ProcStatusMegabytes(const std::string& field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(field + ":", 0) == 0) {
      std::istringstream in(line.substr(field.size() + 1));
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
  }
  return -1;
}

// Resets VmHWM to the current resident set (Linux >= 4.0).
inline void ResetPeakResidentSet() {
  std::ofstream clear("/proc/self/clear_refs");
  clear << "5";
}

struct StageMeasure {
  std::string name;
  double seconds = 0;
  double start_mb = 0;  // resident set at the stage's start
  double peak_mb = 0;   // peak resident set during the stage
};

struct ScalePipelineOptions {
  // Threads of the setup stages (descriptors, vocabulary, words).
  int threads = 1;
  // Words of every size's vocabulary; 0: the workflow's size rule
  // (VocabularySizeForPoints: ~3,340 words at 100K points, 6,000 from 180K),
  // so that a fixed size separates the search's growth from the vocabulary's.
  int vocabulary_size = 0;
  // Folder for the scratch vocabulary.h5 and the map's fixed-bytes file.
  std::string scratch_dir = std::filesystem::temp_directory_path().string();
  // A registered pose is correct within these errors of the ground truth:
  // camera centre (scene units, ~metres; the ring has radius 100) and rotation.
  double max_centre_error = 0.5;
  double max_rotation_error_deg = 1.0;
  // If not empty: map.h5, vocabulary.h5 and queries.h5 of the run are
  // written there (names prefixed by the point count), for the `localize`
  // tool.
  std::string save_dir;
  // Localization options (defaults: the workflow's).
  LocalizationOptions localization;
  CompressionOptions compression;
};

struct ScaleRun {
  int64_t points = 0, observations = 0, images = 0;
  int64_t words = 0, training_descriptors = 0;
  int64_t full_points = 0, compressed_points = 0, map_bytes = 0;
  int64_t fixed_bytes = 0, uncompressed_bytes = 0;  // of the map's layout (map_file.h)
  std::vector<StageMeasure> stages;
  std::vector<QueryResult> results;
  // Per query; NaN when not registered.
  std::vector<double> centre_error, rotation_error_deg;
  std::vector<char> correct;

  int64_t NumRegistered() const {
    int64_t n = 0;
    for (const QueryResult& r : results) n += r.registered;
    return n;
  }
  int64_t NumCorrect() const { return std::count(correct.begin(), correct.end(), 1); }
};

// Pose errors of a result against ground-truth row q.
inline void PoseErrors(const QueryResult& r, const SceneImages& truth, int64_t q,
                       double* centre_error, double* rotation_error_deg) {
  const auto qv = truth.qvec.row(q);
  const Eigen::Matrix3d R =
      Eigen::Quaterniond(qv(0), qv(1), qv(2), qv(3)).normalized().toRotationMatrix();
  const Eigen::Vector3d t = truth.tvec.row(q).transpose();
  const Eigen::Vector3d centre = -R.transpose() * t;
  *centre_error = (r.cam_from_world.Center() - centre).norm();
  *rotation_error_deg = RotationErrorRad(r.cam_from_world.rotation, R) * 180.0 / M_PI;
}

inline std::string SavePath(const ScalePipelineOptions& options, int64_t points,
                            const std::string& name) {
  return (std::filesystem::path(options.save_dir) / (std::to_string(points) + "_" + name)).string();
}

// A map's inputs after the setup stages (descriptors, vocabulary, words):
// what the compress stage reads, so that maps of several methods and budgets
// can be built from one vocabulary and one word assignment.
struct ScaleSetup {
  CompressionProblem problem;
  RowMatrix<double, 3> xyz;
  SceneCameras cameras;
  SceneImages images;
  MapAttributes provenance;
  Vocabulary vocabulary;
};

// Runs `body` as stage `name` of `run`: seconds and peak memory (see above).
inline void MeasureStage(ScaleRun* run, const Progress& progress, const std::string& name,
                         const std::function<void()>& body) {
  ResetPeakResidentSet();
  StageMeasure m;
  m.name = name;
  m.start_mb = ProcStatusMegabytes("VmRSS");
  const Timer timer;
  body();
  m.seconds = timer.Seconds();
  m.peak_mb = ProcStatusMegabytes("VmHWM");
  run->stages.push_back(m);
  Report(progress, name + ": " + std::to_string(m.seconds) + " s");
}

inline std::string ScratchVocabularyPath(const ScalePipelineOptions& options, int64_t points) {
  return (std::filesystem::path(options.scratch_dir) /
          ("bench_localization_scale_vocabulary_" + std::to_string(points) + ".h5"))
      .string();
}

// The setup stages on `scene` (consumed): descriptors, vocabulary, words,
// measured into `run` (sizes, stages). With options.save_dir, the vocabulary
// is kept there (SavePath); otherwise its scratch file is removed.
inline ScaleSetup PrepareScaleSetup(Scene scene, const ScalePipelineOptions& options, ScaleRun* run,
                                    const Progress& progress = {}) {
  run->points = scene.points.size();
  run->observations = scene.tracks.num_observations();
  run->images = scene.images.size();
  ScaleSetup setup;
  PointDescriptors means;
  MeasureStage(run, progress, "descriptors", [&] {
    means = ComputeIntegerMeans(scene.tracks.offsets, scene.tracks.descriptor, options.threads);
  });
  MeasureStage(run, progress, "vocabulary", [&] {
    TrainVocabularyOptions vo;
    vo.threads = options.threads;
    const DescriptorMatrix training =
        SampleTrainingRows(scene.tracks.descriptor, vo.max_training_descriptors, vo.seed);
    vo.size = options.vocabulary_size > 0
                  ? options.vocabulary_size
                  : VocabularySizeForPoints(run->points, training.rows(), vo);
    run->training_descriptors = training.rows();
    const Vocabulary trained = TrainVocabulary(training, vo);
    const std::string path = ScratchVocabularyPath(options, run->points);
    WriteVocabulary(path, trained);
    setup.vocabulary = ReadVocabulary(path);
    if (options.save_dir.empty()) {
      std::filesystem::remove(path);
    } else {
      std::filesystem::rename(path, SavePath(options, run->points, "vocabulary.h5"));
    }
  });
  run->words = setup.vocabulary.size();
  scene.tracks.descriptor.resize(0, kDescriptorDim);  // compress reads the scene without them
  std::vector<int32_t> point_word;
  MeasureStage(run, progress, "words", [&] {
    WordAssignerOptions wo;
    wo.threads = options.threads;
    point_word = WordAssigner(setup.vocabulary.words, wo).Assign(means.descriptor);
  });
  CompressionProblem& problem = setup.problem;
  problem.num_words = static_cast<int32_t>(setup.vocabulary.size());
  problem.point_descriptor = std::move(means.descriptor);
  problem.point_word = std::move(point_word);
  problem.image_size = ImageSizes(scene.cameras, scene.images);
  problem.tracks = std::move(scene.tracks);
  setup.provenance.scene_name = scene.name;
  setup.provenance.vocabulary_id = setup.vocabulary.id;
  setup.xyz = std::move(scene.points.xyz);
  setup.cameras = std::move(scene.cameras);
  setup.images = std::move(scene.images);
  return setup;
}

// The compress stage (BuildMap) on `setup` with `compression`, measured
// into `run` (stage "compress", map sizes).
inline HybridMap CompressScaleMap(const ScaleSetup& setup, const CompressionOptions& compression,
                                  const ScalePipelineOptions& options, ScaleRun* run,
                                  const Progress& progress = {}) {
  HybridMap map;
  MeasureStage(run, progress, "compress", [&] {
    map = BuildMap(setup.problem, setup.xyz, setup.images, compression, setup.provenance,
                   options.scratch_dir);
  });
  run->full_points = map.NumFullPoints();
  run->compressed_points = map.NumCompressedPoints();
  run->map_bytes = map.attributes.bytes_used;
  run->fixed_bytes = map.attributes.fixed_bytes;
  run->uncompressed_bytes = map.attributes.uncompressed_bytes;
  return map;
}

// The localize stage: every query against `map`, with pose errors and
// correctness against the ground truth, into `run`.
inline void LocalizeScaleQueries(const HybridMap& map, const Vocabulary& vocabulary,
                                 const SyntheticQueries& queries,
                                 const ScalePipelineOptions& options, ScaleRun* run,
                                 const Progress& progress = {}) {
  run->results.clear();
  run->centre_error.clear();
  run->rotation_error_deg.clear();
  run->correct.clear();
  MeasureStage(run, progress, "localize", [&] {
    const Localizer localizer(map, vocabulary.words, options.localization, &vocabulary.tree);
    run->results.reserve(queries.queries.size());
    for (int64_t q = 0; q < queries.queries.size(); ++q)
      run->results.push_back(localizer.Localize(queries.queries, q));
  });
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int64_t q = 0; q < static_cast<int64_t>(run->results.size()); ++q) {
    const QueryResult& r = run->results[q];
    double ce = nan, re = nan;
    if (r.registered) PoseErrors(r, queries.ground_truth, q, &ce, &re);
    run->centre_error.push_back(ce);
    run->rotation_error_deg.push_back(re);
    run->correct.push_back(r.registered && ce <= options.max_centre_error &&
                           re <= options.max_rotation_error_deg);
  }
}

// Runs the pipeline on `scene` (consumed) and localizes every query.
inline ScaleRun RunScalePipeline(Scene scene, const SyntheticQueries& queries,
                                 const ScalePipelineOptions& options,
                                 const Progress& progress = {}) {
  ScaleRun run;
  HybridMap map;
  Vocabulary vocabulary;
  {
    ScaleSetup setup = PrepareScaleSetup(std::move(scene), options, &run, progress);
    map = CompressScaleMap(setup, options.compression, options, &run, progress);
    vocabulary = std::move(setup.vocabulary);
  }  // the localize stage holds the map, the vocabulary and the queries
  if (!options.save_dir.empty()) {
    map.attributes.vocabulary_path = SavePath(options, run.points, "vocabulary.h5");
    map.attributes.vocabulary_checksum = FileChecksum(map.attributes.vocabulary_path);
    WriteMap(map, SavePath(options, run.points, "map.h5"));
    WriteQueries(SavePath(options, run.points, "queries.h5"), queries.queries);
    // Ground truth as the localize tool's poses.txt: name qw qx qy qz tx ty tz.
    std::ofstream truth(SavePath(options, run.points, "ground_truth.txt"));
    truth.precision(12);
    const SceneImages& gt = queries.ground_truth;
    for (int64_t q = 0; q < gt.size(); ++q) {
      truth << gt.name[q];
      for (int k = 0; k < 4; ++k) truth << ' ' << gt.qvec(q, k);
      for (int k = 0; k < 3; ++k) truth << ' ' << gt.tvec(q, k);
      truth << '\n';
    }
  }
  LocalizeScaleQueries(map, vocabulary, queries, options, &run, progress);
  return run;
}

// The q-quantile (0..1, linear interpolation) of `values`; NaN if empty.
inline double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values.begin(), values.end());
  const double pos = q * static_cast<double>(values.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (pos - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

}  // namespace hybridmap
