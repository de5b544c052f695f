// generate_synthetic_scene: writes a synthetic scene.h5 (synthetic_scene.h),
// Dubrovnik-sized by default, for benchmarks and tests.
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/util/cli.h"

int main(int argc, char** argv) {
  using namespace hybridmap;
  const std::string program = "generate_synthetic_scene";
  return RunTool(program, [&] {
    SyntheticSceneOptions options;
    std::string output;
    ArgParser parser(program,
                     "Generates a synthetic SfM scene with SIFT-like clustered descriptors "
                     "(defaults: Dubrovnik-sized, 1.9M points, 6K images, 9.6M observations) "
                     "and writes it as scene.h5 (schemas/scene_h5.md).");
    parser.Add("output", &output, "scene.h5 to write", /*required=*/true);
    parser.Add("num-points", &options.num_points, "3D points");
    parser.Add("num-images", &options.num_images, "images (one camera each)");
    parser.Add("mean-track-length", &options.mean_track_length, "mean observations per point");
    parser.Add("max-track-length", &options.max_track_length, "longest track (<= num-images)");
    parser.Add("num-appearance-clusters", &options.num_appearance_clusters,
               "descriptor prototypes");
    parser.Add("point-noise", &options.point_noise, "descriptor noise of points (per entry)");
    parser.Add("observation-noise", &options.observation_noise,
               "descriptor noise of observations (per entry)");
    parser.Add("keypoint-noise", &options.keypoint_noise, "keypoint noise, pixels");
    parser.Add("name", &options.name, "scene name attribute");
    parser.Add("seed", &options.seed, "random seed");
    parser.Add("threads", &options.threads, "worker threads (<= 0: all cores)");
    if (!parser.Parse(argc, argv)) return;
    options.max_track_length = std::min(options.max_track_length, options.num_images);
    const Progress progress = StderrProgress(program);
    const Scene scene = GenerateSyntheticScene(options, progress);
    WriteScene(output, scene);
    progress("wrote " + output);
  });
}
