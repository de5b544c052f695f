// RunLocalize: the file-level entry of stage `localize` (localize_stage.h).
#include "hybridmap/localization/localize_stage.h"

#include "hybridmap/io/queries_io.h"
#include "hybridmap/localization/localize_vocabulary.h"
#include "hybridmap/map_file.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {

std::vector<QueryResult> RunLocalize(const LocalizeInputs& inputs, const LocalizationOptions& options,
                                     const LocalizeOutputs& outputs) {
  options.Check();
  const HybridMap map = ReadMap(inputs.map);
  if (map.NumFullPoints() == 0)
    throw InputError("map '" + inputs.map + "' has no full points (nothing to match query descriptors against)");
  const QuerySet queries = ReadQueries(inputs.queries);
  const std::string vocabulary_path = inputs.vocabulary.empty() ? map.attributes.vocabulary_path : inputs.vocabulary;
  if (vocabulary_path.empty())
    throw InputError("map '" + inputs.map + "' names no vocabulary (vocabulary_path); pass --vocabulary");
  const Vocabulary vocabulary = ReadLocalizationVocabularyWithTree(vocabulary_path, map, inputs.map);
  const Localizer localizer(map, vocabulary.words, options, &vocabulary.tree);
  const std::vector<QueryResult> results = localizer.LocalizeAll(queries);
  WritePoses(outputs.poses, results);
  WriteLocalizationCsv(outputs.csv, results);
  return results;
}

}  // namespace hybridmap
