// Word assignment (stage assign_words, stages/assign_words.h): the visual word of every point
// descriptor.
//
// integer_mean descriptors get their nearest word (WordAssigner, kd-forest,
// `trees`/`checks`). integer_mean_per_word descriptors already carry the word
// their observations fell in; that activating word is kept (re-assigning a
// per-word mean could move it to a neighbouring word and merge two of the
// point's rows), and the vocabulary must be the one they were averaged with.
// Coarse words follow by lookup in the vocabulary tree, and an inverted file
// (descriptor rows per word) is stored for matching and compression.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {

struct WordAssignment {
  std::string scene;
  std::string vocabulary_id;
  int64_t num_words = 0;
  int64_t num_points = 0;
  // "nearest" (assigned here) or "activating" (kept from per-word means).
  std::string source = "nearest";
  std::vector<int32_t> word;  // [D] fine word per descriptor row
  Eigen::Matrix<int32_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> coarse;  // [D, L]
  std::vector<int64_t> inverted_offsets;                                           // [K + 1]
  std::vector<int32_t> inverted_descriptor_index;  // [D] rows grouped by word, ascending

  int64_t size() const { return static_cast<int64_t>(word.size()); }
  void Validate(const std::string& source_name) const;
};

// Builds inverted_offsets / inverted_descriptor_index from `word`.
void BuildInvertedFile(WordAssignment* assignment);

}  // namespace hybridmap
