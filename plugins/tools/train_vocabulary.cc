// train_vocabulary: k-means visual vocabulary + vocabulary tree.
// Thin entry around hybridmap::RunTrainVocabulary (vocabulary.h).
#include "hybridmap/util/cli.h"
#include "hybridmap/vocabulary.h"

int main(int argc, char** argv) {
  using namespace hybridmap;
  const std::string program = "train_vocabulary";
  return RunTool(program, [&] {
    TrainVocabularyOptions options;
    std::vector<std::string> inputs;
    std::string output;
    ArgParser parser(program,
                     "Trains a visual vocabulary (approximate k-means, Lloyd iterations with "
                     "kd-forest assignment) on observation descriptors sampled from one or "
                     "several scene.h5 files, plus a vocabulary tree over the words. Writes "
                     "vocabulary.h5 (schemas/vocabulary_h5.md).");
    parser.Add("input", &inputs, "scene.h5 files to sample training descriptors from",
               /*required=*/true);
    parser.Add("output", &output, "vocabulary.h5 to write", "", /*required=*/true);
    parser.Add("size", &options.size, "number of visual words", "vocabulary.size");
    parser.Add("max-training-descriptors", &options.max_training_descriptors,
               "cap on sampled training descriptors", "vocabulary.max_training_descriptors");
    parser.Add("iterations", &options.iterations, "maximum Lloyd iterations",
               "vocabulary.iterations");
    parser.Add("init", &options.init, "random | kmeans++", "vocabulary.init");
    parser.Add("seed", &options.seed, "random seed", "vocabulary.seed");
    parser.Add("trees", &options.trees, "kd-trees of the assignment step", "vocabulary.trees");
    parser.Add("training-checks", &options.training_checks,
               "word centres compared per descriptor in the assignment step",
               "vocabulary.training_checks");
    parser.Add("tree-branching", &options.tree_branching, "vocabulary tree branching factor",
               "vocabulary.tree_branching");
    parser.Add("tree-levels", &options.tree_levels, "vocabulary tree coarse levels",
               "vocabulary.tree_levels");
    parser.Add("threads", &options.threads, "worker threads (<= 0: all cores)");
    if (!parser.Parse(argc, argv)) return;
    RunTrainVocabulary(inputs, output, options, StderrProgress(program));
  });
}
