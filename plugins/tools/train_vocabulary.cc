// train_vocabulary: k-means visual vocabulary + vocabulary tree.
// Thin entry around hybridmap::RunTrainVocabulary (stages/train_vocabulary.h).
#include "hybridmap/stages/train_vocabulary.h"

#include "hybridmap/util/cli.h"

int main(int argc, char** argv) {
  using namespace hybridmap;
  const std::string program = "train_vocabulary";
  return RunTool(program, [&] {
    TrainVocabularyOptions options;
    TrainVocabularyInputs inputs;
    std::string output;
    ArgParser parser(program,
                     "Trains a visual vocabulary (approximate k-means, Lloyd iterations with "
                     "kd-forest assignment) on observation descriptors sampled from one or "
                     "several scene.h5 files, plus a vocabulary tree over the words. Writes "
                     "vocabulary.h5 (schemas/vocabulary_h5.md).");
    parser.Add("input", &inputs.scenes, "scene.h5 files to sample training descriptors from",
               /*required=*/true);
    parser.Add("output", &output, "vocabulary.h5 to write", /*required=*/true);
    parser.AddConfig("vocabulary.size", &options.size,
                     "number of visual words (0: round(points / points_per_word) clamped to "
                     "[min_size, max_size])");
    parser.AddConfig("vocabulary.points_per_word", &options.points_per_word,
                     "size rule: training scene points per word");
    parser.AddConfig("vocabulary.min_size", &options.min_size, "size rule: fewest words");
    parser.AddConfig("vocabulary.max_size", &options.max_size, "size rule: most words");
    parser.AddConfig("vocabulary.max_training_descriptors", &options.max_training_descriptors,
                     "cap on sampled training descriptors");
    parser.AddConfig("vocabulary.iterations", &options.iterations, "maximum Lloyd iterations");
    parser.AddConfig("vocabulary.init", &options.init, "random | kmeans++");
    parser.AddConfig("vocabulary.seed", &options.seed, "random seed");
    parser.AddConfig("vocabulary.trees", &options.trees, "kd-trees of the assignment step");
    parser.AddConfig("vocabulary.training_checks", &options.training_checks,
                     "word centres compared per descriptor in the assignment step");
    parser.AddConfig("vocabulary.tree_branching", &options.tree_branching,
                     "vocabulary tree branching factor (0: 10 or 16, whichever the query "
                     "descent scores in fewer 8-lane blocks)");
    parser.AddConfig("vocabulary.tree_levels", &options.tree_levels,
                     "vocabulary tree coarse levels (0: deepest with branching^levels <= "
                     "words / 4)");
    parser.AddConfig("vocabulary.retrain_growth", &inputs.retrain_growth,
                     "with --previous: keep that vocabulary while the scenes' observations "
                     "grew by less than this fraction since it was trained (0: always train)");
    parser.Add("previous", &inputs.previous,
               "vocabulary kept from an earlier run: copied to --output instead of training "
               "when the scenes and options are the same and grew little; a newly trained "
               "vocabulary is copied there");
    parser.Add("threads", &options.threads, "worker threads (<= 0: all cores)");
    parser.Add("read-chunk-rows", &inputs.read_chunk_rows,
               "observation descriptors read at once while sampling (memory, not output)");
    if (!parser.Parse(argc, argv)) return;
    RunTrainVocabulary(inputs, output, options, StderrProgress(program));
  });
}
