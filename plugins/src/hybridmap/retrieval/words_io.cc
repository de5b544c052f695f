#include "hybridmap/retrieval/words_io.h"

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"

namespace hybridmap {

void WriteWords(const std::string& path, const WordAssignment& a) {
  a.Validate(path);
  AtomicOutput out(path);
  {
    h5::File file = h5::File::Create(out.temp_path());
    const int64_t D = a.size();
    file.WriteAttribute("format_version", kWordsFormatVersion);
    file.WriteAttribute("scene", a.scene);
    file.WriteAttribute("vocabulary_id", a.vocabulary_id);
    file.WriteAttribute("num_words", a.num_words);
    file.WriteAttribute("num_points", a.num_points);
    file.WriteAttribute("num_descriptors", D);
    file.WriteAttribute("tree_levels", static_cast<int64_t>(a.coarse.cols()));
    file.WriteAttribute("source", a.source);
    file.Write("words/word", a.word);
    file.Write<int32_t>("words/coarse", {D, static_cast<int64_t>(a.coarse.cols())},
                        a.coarse.data());
    file.Write("inverted/offsets", a.inverted_offsets);
    file.Write("inverted/descriptor_index", a.inverted_descriptor_index);
    file.Close();
  }
  out.Commit();
}

WordAssignment ReadWords(const std::string& path) {
  const h5::File file = h5::File::Open(path);
  file.RequireFormatVersion(kWordsFormatVersion);
  WordAssignment a;
  a.scene = file.ReadStringAttribute("scene");
  a.vocabulary_id = file.ReadStringAttribute("vocabulary_id");
  a.num_words = file.ReadIntAttribute("num_words");
  a.num_points = file.ReadIntAttribute("num_points");
  a.source = file.ReadStringAttribute("source");
  const int64_t D = file.ReadIntAttribute("num_descriptors");
  const int64_t L = file.ReadIntAttribute("tree_levels");
  if (D < 0 || L < 1 || a.num_words < 1) {
    throw InputError("'" + path + "': invalid num_descriptors / tree_levels / num_words");
  }
  a.word = file.Read<int32_t>("words/word", {D});
  a.coarse.resize(D, L);
  file.ReadInto<int32_t>("words/coarse", {D, L}, a.coarse.data(), a.coarse.size());
  a.inverted_offsets = file.Read<int64_t>("inverted/offsets", {a.num_words + 1});
  a.inverted_descriptor_index = file.Read<int32_t>("inverted/descriptor_index", {D});
  a.Validate(path);
  return a;
}

}  // namespace hybridmap
