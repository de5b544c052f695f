// assign_words: visual word of every point descriptor.
// Thin entry around hybridmap::RunAssignWords (stages/assign_words.h).
#include "hybridmap/stages/assign_words.h"

#include "hybridmap/util/cli.h"

int main(int argc, char** argv) {
  using namespace hybridmap;
  const std::string program = "assign_words";
  return RunTool(program, [&] {
    AssignWordsInputs inputs;
    AssignWordsOptions options;
    std::string output;
    ArgParser parser(program,
                     "Assigns every descriptor of a descriptors.h5 to its nearest visual word "
                     "(randomized kd-forest; per-word means keep their word), adds the coarse "
                     "words of the vocabulary tree and an inverted file. Writes words.h5 "
                     "(schemas/words_h5.md).");
    parser.Add("input", &inputs.descriptors, "descriptors.h5 to read", /*required=*/true);
    parser.Add("vocabulary", &inputs.vocabulary, "vocabulary.h5 to read", /*required=*/true);
    parser.Add("output", &output, "words.h5 to write", /*required=*/true);
    parser.AddConfig("vocabulary.trees", &options.assignment.trees, "randomized kd-trees");
    parser.AddConfig(
        "vocabulary.checks", &options.assignment.checks,
        "word centres the kd-forest compares per descriptor; vocabularies of up to "
        "(checks + trees) x 48 words (AVX-512; 24 AVX2, 12 otherwise) are scanned exactly");
    parser.AddConfig("vocabulary.seed", &options.assignment.seed,
                     "seed of the kd-tree randomization");
    parser.Add("threads", &options.assignment.threads, "worker threads (<= 0: all cores)");
    if (!parser.Parse(argc, argv)) return;
    RunAssignWords(inputs, output, options, StderrProgress(program));
  });
}
