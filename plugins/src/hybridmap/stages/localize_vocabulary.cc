#include "hybridmap/stages/localize_vocabulary.h"

#include "hybridmap/retrieval/vocabulary_io.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {

Vocabulary ReadLocalizationVocabularyWithTree(const std::string& vocabulary_path,
                                              const HybridMap& map, const std::string& map_path) {
  const std::string& expected = map.attributes.vocabulary_checksum;
  if (!expected.empty()) {
    const std::string actual = FileChecksum(vocabulary_path);
    if (actual != expected)
      throw InputError("vocabulary '" + vocabulary_path + "' (checksum " + actual +
                       ") is not the one map '" + map_path +
                       "' was built with (vocabulary_checksum " + expected + ")");
  }
  Vocabulary vocabulary = ReadVocabulary(vocabulary_path);
  if (vocabulary.size() != map.attributes.vocabulary_num_words)
    throw InputError(
        "vocabulary '" + vocabulary_path + "' has " + std::to_string(vocabulary.size()) +
        " words but map '" + map_path +
        "' records vocabulary_num_words = " + std::to_string(map.attributes.vocabulary_num_words));
  return vocabulary;
}

FloatDescriptorMatrix ReadLocalizationVocabulary(const std::string& vocabulary_path,
                                                 const HybridMap& map,
                                                 const std::string& map_path) {
  return std::move(ReadLocalizationVocabularyWithTree(vocabulary_path, map, map_path).words);
}

}  // namespace hybridmap
