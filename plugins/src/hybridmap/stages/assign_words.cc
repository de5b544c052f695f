#include "hybridmap/stages/assign_words.h"

#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/retrieval/words.h"
#include "hybridmap/retrieval/words_io.h"
#include "hybridmap/scene/descriptors_io.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {

void RunAssignWords(const AssignWordsInputs& inputs, const std::string& output_path,
                    const AssignWordsOptions& options, const Progress& progress) {
  const std::string& descriptors_path = inputs.descriptors;
  const std::string& vocabulary_path = inputs.vocabulary;
  options.Check();
  const DescriptorsFile descriptors = ReadDescriptorsFile(descriptors_path);
  const Vocabulary vocabulary = ReadVocabulary(vocabulary_path);
  const PointDescriptors& d = descriptors.descriptors;
  if (d.size() == 0) {
    throw InputError("'" + descriptors_path + "': no descriptors to assign (empty scene)");
  }
  Report(progress, "read " + std::to_string(d.size()) + " descriptors of " +
                       std::to_string(d.num_points()) + " points, " +
                       std::to_string(vocabulary.size()) + " words");
  WordAssignment out;
  out.scene = descriptors.scene;
  out.vocabulary_id = vocabulary.id;
  out.num_words = vocabulary.size();
  out.num_points = d.num_points();
  if (d.mode == DescriptorMode::kIntegerMeanPerWord) {
    if (descriptors.vocabulary_id != vocabulary.id) {
      throw InputError("'" + descriptors_path + "' was averaged per word of vocabulary " +
                       descriptors.vocabulary_id + ", but '" + vocabulary_path + "' is " +
                       vocabulary.id + "; use the same vocabulary");
    }
    out.source = "activating";
    out.word = d.word;
  } else {
    out.source = "nearest";
    const WordAssigner assigner(vocabulary.words, options.assignment);
    Timer timer;
    out.word = assigner.Assign(d.descriptor);
    Report(progress, "assigned " + std::to_string(d.size()) + " descriptors to " +
                         std::to_string(vocabulary.size()) + " words in " +
                         std::to_string(timer.Seconds()) + " s by " +
                         (assigner.exhaustive() ? "the exact scan" : "the kd-forest") + " (" +
                         assigner.kernel_name() + " scores)");
  }
  const int L = vocabulary.tree.num_levels();
  out.coarse.resize(out.size(), L);
  for (int64_t r = 0; r < out.size(); ++r) {
    out.coarse.row(r) = vocabulary.tree.fine_to_coarse.row(out.word[r]);
  }
  BuildInvertedFile(&out);
  WriteWords(output_path, out);
  Report(progress, "wrote " + output_path);
}

}  // namespace hybridmap
