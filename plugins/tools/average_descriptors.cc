// average_descriptors: per-point (integer) mean SIFT descriptors.
// Thin entry around hybridmap::RunAverageDescriptors (stages/average_descriptors.h).
#include "hybridmap/stages/average_descriptors.h"

#include "hybridmap/util/cli.h"

int main(int argc, char** argv) {
  using namespace hybridmap;
  const std::string program = "average_descriptors";
  return RunTool(program, [&] {
    AverageDescriptorsInputs inputs;
    AverageDescriptorsOptions options;
    std::string output;
    ArgParser parser(program,
                     "Mean SIFT descriptor of every 3D point of a scene.h5, rounded to "
                     "integers (mode integer_mean), or one integer mean per visual word of "
                     "the point's observations (mode integer_mean_per_word, needs "
                     "--vocabulary). Writes descriptors.h5 (schemas/descriptors_h5.md).");
    parser.Add("input", &inputs.scene, "scene.h5 to read", /*required=*/true);
    parser.Add("output", &output, "descriptors.h5 to write", /*required=*/true);
    parser.Add("vocabulary", &inputs.vocabulary, "vocabulary.h5 (integer_mean_per_word only)");
    parser.AddConfig("descriptors.mode", &options.mode, "integer_mean | integer_mean_per_word");
    parser.AddConfig("vocabulary.trees", &options.assignment.trees,
                     "kd-trees for assigning observations to words (per-word mode)");
    parser.AddConfig("vocabulary.checks", &options.assignment.checks,
                     "word centres compared per descriptor (per-word mode; >= words: exact)");
    parser.AddConfig("vocabulary.seed", &options.assignment.seed,
                     "seed of the kd-tree randomization");
    parser.Add("threads", &options.threads, "worker threads (<= 0: all cores)");
    parser.Add("read-chunk-rows", &options.read_chunk_rows,
               "observation descriptors read and averaged at once (whole points; memory, "
               "not output)");
    if (!parser.Parse(argc, argv)) return;
    RunAverageDescriptors(inputs, output, options, StderrProgress(program));
  });
}
