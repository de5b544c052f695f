// rebuild_vocabulary_tree: rebuilds the vocabulary tree of a vocabulary.h5
// from its stored words with this build's BuildVocabularyTree (same
// branching, levels and seed), so vocabularies trained before the balanced
// tree get it without retraining: the words, hence the vocabulary id and every
// map built on them, are unchanged. Prints the leaf occupancy of the old and
// the new tree; with --queries, also the share of query features for which
// the tree descent finds the exact nearest word, per beam, with either tree.
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <string>

#include "hybridmap/retrieval/tree_word_assigner.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/scene/queries_io.h"
#include "hybridmap/util/cli.h"

namespace {

// Non-empty leaves, largest leaf, and the leaf size a word sees on average
// (word-weighted mean: sum of squared leaf sizes / words).
void PrintLeaves(const char* which, const hybridmap::VocabularyTree& tree) {
  const std::vector<int32_t>& leaves = tree.num_words.back();
  int64_t non_empty = 0, largest = 0, words = 0;
  double squares = 0;
  for (const int32_t n : leaves) {
    non_empty += n > 0;
    largest = std::max<int64_t>(largest, n);
    words += n;
    squares += static_cast<double>(n) * n;
  }
  std::int32_t level1_max = *std::max_element(tree.num_words[0].begin(), tree.num_words[0].end());
  std::printf(
      "%s tree: leaves=%zu non_empty=%lld largest_leaf=%lld word_weighted_mean_leaf=%.1f "
      "largest_level1=%d\n",
      which, leaves.size(), static_cast<long long>(non_empty), static_cast<long long>(largest),
      squares / static_cast<double>(std::max<int64_t>(words, 1)), level1_max);
}

double ThreadMicros() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

// Share of `n` descriptors whose tree word is the exact scan's, per beam,
// and the CPU time per descriptor, one thread.
void PrintExactRates(const char* which, const hybridmap::Vocabulary& vocabulary,
                     const uint8_t* descriptors, int64_t n, const std::vector<int32_t>& exact,
                     const std::vector<int>& beams) {
  using namespace hybridmap;
  for (const int beam : beams) {
    TreeWordAssignerOptions options;
    options.beam = beam;
    const TreeWordAssigner assigner(vocabulary.words, vocabulary.tree, options);
    const double t0 = ThreadMicros();
    const std::vector<int32_t> words = assigner.Assign(descriptors, n);
    const double us = (ThreadMicros() - t0) / static_cast<double>(n);
    int64_t same = 0;
    for (int64_t i = 0; i < n; ++i) same += words[i] == exact[i];
    std::printf("%s tree, beam %d: %.1f%% exact, %.2f us CPU per descriptor\n", which, beam,
                100.0 * static_cast<double>(same) / static_cast<double>(n), us);
  }
}

}  // namespace

int main(int argc, char** argv) {
  using namespace hybridmap;
  const std::string program = "rebuild_vocabulary_tree";
  return RunTool(program, [&] {
    std::string input, output, queries_path;
    int64_t max_features = 30000;
    std::string beams_text = "1,2,3,4";
    int branching = 0, levels = -1;
    ArgParser parser(program,
                     "Rebuilds the vocabulary tree of a vocabulary.h5 from its words (same "
                     "branching, levels and seed unless given) and writes the vocabulary with "
                     "the new tree.");
    parser.Add("input", &input, "vocabulary.h5 to read", /*required=*/true);
    parser.Add("output", &output, "vocabulary.h5 to write", /*required=*/true);
    parser.Add("queries", &queries_path,
               "queries.h5: print the exact-word rate of the tree descent with both trees");
    parser.Add("max-features", &max_features, "--queries: the first this many features");
    parser.Add("beams", &beams_text, "--queries: comma-separated beams");
    parser.Add("branching", &branching, "tree branching of the new tree (0: the input's)");
    parser.Add("levels", &levels,
               "tree levels of the new tree (-1: the input's; 0: AutoTreeLevels)");
    if (!parser.Parse(argc, argv)) return;
    const Vocabulary old_vocabulary = ReadVocabulary(input);
    Vocabulary vocabulary = old_vocabulary;
    PrintLeaves("old", vocabulary.tree);
    if (branching > 0) vocabulary.tree.branching = branching;
    const int new_levels =
        levels < 0 ? vocabulary.tree.num_levels()
                   : (levels == 0 ? AutoTreeLevels(static_cast<int>(vocabulary.words.rows()),
                                                   vocabulary.tree.branching)
                                  : levels);
    vocabulary.tree = BuildVocabularyTree(vocabulary.words, vocabulary.tree.branching, new_levels,
                                          vocabulary.options.seed);
    PrintLeaves("new", vocabulary.tree);
    WriteVocabulary(output, vocabulary);
    if (queries_path.empty()) return;
    std::vector<int> beams;
    for (const std::string& beam : SplitCommaList(beams_text)) beams.push_back(std::stoi(beam));
    const QuerySet queries = ReadQueries(queries_path);
    const int64_t n = std::min<int64_t>(max_features, queries.descriptor.rows());
    const uint8_t* descriptors = queries.descriptor.data();
    const std::vector<int32_t> exact = AssignWordsExact(old_vocabulary.words, descriptors, n, 0);
    std::printf("%lld query features of %s\n", static_cast<long long>(n), queries_path.c_str());
    PrintExactRates("old", old_vocabulary, descriptors, n, exact, beams);
    // As stored (node centres rounded to uint8), as localize reads it.
    PrintExactRates("new", ReadVocabulary(output), descriptors, n, exact, beams);
  });
}
