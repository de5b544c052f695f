// Reader/writer for words.h5 (schemas/words_h5.md, format_version 1).
#pragma once

#include <string>

#include "hybridmap/retrieval/words.h"

namespace hybridmap {

constexpr int64_t kWordsFormatVersion = 1;

void WriteWords(const std::string& path, const WordAssignment& assignment);
WordAssignment ReadWords(const std::string& path);

}  // namespace hybridmap
