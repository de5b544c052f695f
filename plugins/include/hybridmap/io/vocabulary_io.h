// Reader/writer for vocabulary.h5 (schemas/vocabulary_h5.md, format_version 2).
//
// Centres are stored as uint8 (128 bytes a word): every centre value is
// rounded by RoundCentre when written, so every reader (word assignment of
// the map, of the queries, compression) gets the same rounded centres, and
// VocabularyId hashes those bytes. The tree's node centres are stored the
// same way.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>

#include "hybridmap/vocabulary.h"

namespace hybridmap {

constexpr int64_t kVocabularyFormatVersion = 2;

// A centre value as stored: round half up, clamped to [0, 255] (centres are
// validated to lie in [0, 255]; NaN maps to 0).
inline uint8_t RoundCentre(float value) {
  if (!(value > 0.f)) return 0;
  if (value >= 255.f) return 255;
  return static_cast<uint8_t>(std::floor(value + 0.5f));
}

// Validates and writes atomically (temp file + rename); centres are written
// rounded (RoundCentre) and `vocabulary.id` must equal VocabularyId(words).
void WriteVocabulary(const std::string& path, const Vocabulary& vocabulary);
// Reads and validates (shapes, index ranges, id matches centres). An old
// file (format_version 1, float centres) is an InputError naming the file
// and both versions.
Vocabulary ReadVocabulary(const std::string& path);

}  // namespace hybridmap
