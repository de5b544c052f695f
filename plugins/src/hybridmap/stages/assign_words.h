// Stage assign_words: descriptors.h5 + vocabulary.h5 -> words.h5
// (schemas/words_h5.md). The tool plugins/tools/assign_words.cc only parses
// arguments and calls RunAssignWords.
#pragma once

#include <string>

#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {

struct AssignWordsOptions {
  // trees / checks / seed / threads of the kd-forest search
  // (config vocabulary.trees, vocabulary.checks, vocabulary.seed).
  WordAssignerOptions assignment;

  // Throws std::invalid_argument naming the field.
  void Check() const { assignment.Check(); }
};

struct AssignWordsInputs {
  std::string descriptors;  // descriptors.h5
  std::string vocabulary;   // vocabulary.h5
};

// Reads the inputs, assigns words (retrieval/word_assigner.h), adds the coarse
// words and the inverted file, writes words.h5 atomically to `output`.
void RunAssignWords(const AssignWordsInputs& inputs, const std::string& output,
                    const AssignWordsOptions& options, const Progress& progress = {});

}  // namespace hybridmap
