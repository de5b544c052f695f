// Reader/writer for vocabulary.h5 (schemas/vocabulary_h5.md, format_version 1).
#pragma once

#include <string>

#include "hybridmap/retrieval/vocabulary.h"

namespace hybridmap {

constexpr int64_t kVocabularyFormatVersion = 1;

// Validates and writes atomically (temp file + rename).
void WriteVocabulary(const std::string& path, const Vocabulary& vocabulary);
// Reads and validates (shapes, NaN/inf, index ranges, id matches centres).
Vocabulary ReadVocabulary(const std::string& path);

}  // namespace hybridmap
