// Reader/writer for vocabulary.h5 (schemas/vocabulary_h5.md, format_version 2).
//
// Centres are stored as uint8 (128 bytes a word): every centre value is
// rounded by RoundCentre (vocabulary.h) when written, so every reader (word assignment of
// the map, of the queries, compression) gets the same rounded centres, and
// VocabularyId hashes those bytes. The tree's node centres are stored the
// same way.
#pragma once

#include <cstdint>
#include <string>

#include "hybridmap/retrieval/vocabulary.h"

namespace hybridmap {

constexpr int64_t kVocabularyFormatVersion = 2;

// Validates and writes atomically (temp file + rename); centres are written
// rounded (RoundCentre) and `vocabulary.id` must equal VocabularyId(words).
void WriteVocabulary(const std::string& path, const Vocabulary& vocabulary);
// Reads and validates (shapes, index ranges, id matches centres). An old
// file (format_version 1, float centres) is an InputError naming the file
// and both versions.
Vocabulary ReadVocabulary(const std::string& path);

}  // namespace hybridmap
