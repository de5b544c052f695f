// The vocabulary a localizer needs: the word centres of vocabulary.h5, checked
// against the map that was built with it.
#pragma once

#include <string>

#include "hybridmap/compression/map_file.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

// Reads the word centres (io/vocabulary_io.h ReadVocabulary) and checks them
// against `map`: the file's checksum must equal the map's vocabulary_checksum
// (when the map records one) and the number of words its
// vocabulary_num_words. Throws InputError naming both files.
FloatDescriptorMatrix ReadLocalizationVocabulary(const std::string& vocabulary_path,
                                                 const HybridMap& map, const std::string& map_path);
// The same checks, returning the whole vocabulary (centres and tree; Active
// Search needs the tree's coarse levels).
Vocabulary ReadLocalizationVocabularyWithTree(const std::string& vocabulary_path,
                                              const HybridMap& map, const std::string& map_path);

}  // namespace hybridmap
