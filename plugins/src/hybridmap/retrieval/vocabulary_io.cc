#include "hybridmap/retrieval/vocabulary_io.h"

#include <numeric>

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"

namespace hybridmap {
namespace {

std::string LevelGroup(int level) { return "tree/level_" + std::to_string(level); }

int64_t Power(int base, int exp) {
  int64_t r = 1;
  for (int i = 0; i < exp; ++i) r *= base;
  return r;
}

}  // namespace

void WriteVocabulary(const std::string& path, const Vocabulary& v) {
  v.Validate(path);
  AtomicOutput out(path);
  {
    h5::File file = h5::File::Create(out.temp_path());
    const int64_t K = v.size();
    const int L = v.tree.num_levels();
    const TrainVocabularyOptions& o = v.options;
    file.WriteAttribute("format_version", kVocabularyFormatVersion);
    file.WriteAttribute("num_words", K);
    file.WriteAttribute("descriptor_dim", int64_t{kDescriptorDim});
    file.WriteAttribute("vocabulary_id", v.id);
    file.WriteAttribute("tree_branching", int64_t{v.tree.branching});
    file.WriteAttribute("tree_levels", int64_t{L});
    file.WriteAttribute("training_source", "observations");
    file.WriteAttribute(
        "num_training_descriptors",
        std::accumulate(v.training_count.begin(), v.training_count.end(), int64_t{0}));
    file.WriteAttribute("max_training_descriptors", o.max_training_descriptors);
    file.WriteAttribute("iterations", int64_t{o.iterations});
    file.WriteAttribute("iterations_run", int64_t{v.iterations_run});
    file.WriteAttribute("init", o.init);
    file.WriteAttribute("seed", static_cast<int64_t>(o.seed));
    file.WriteAttribute("trees", int64_t{o.trees});
    file.WriteAttribute("training_checks", int64_t{o.training_checks});
    file.WriteAttribute("mean_squared_error", v.mean_squared_error);

    file.Write<float>("words/centre", {K, kDescriptorDim}, v.words.data());
    file.Write("words/num_training_descriptors", v.training_count);
    file.Write<int32_t>("tree/fine_to_coarse", {K, L}, v.tree.fine_to_coarse.data());
    for (int l = 1; l <= L; ++l) {
      const FloatDescriptorMatrix& c = v.tree.centres[l - 1];
      file.Write<float>(LevelGroup(l) + "/centre", {c.rows(), kDescriptorDim}, c.data());
      file.Write(LevelGroup(l) + "/num_words", v.tree.num_words[l - 1]);
    }
    file.WriteStrings("training/scene", v.source_scenes);
    file.Write("training/num_descriptors", v.source_num_descriptors);
    file.Close();
  }
  out.Commit();
}

Vocabulary ReadVocabulary(const std::string& path) {
  const h5::File file = h5::File::Open(path);
  file.RequireFormatVersion(kVocabularyFormatVersion);
  Vocabulary v;
  const int64_t K = file.ReadIntAttribute("num_words");
  if (K < 1) throw InputError("'" + path + "': num_words must be >= 1");
  const int64_t dim = file.ReadIntAttribute("descriptor_dim");
  if (dim != kDescriptorDim) {
    throw InputError("'" + path + "': descriptor_dim is " + std::to_string(dim) + ", expected 128");
  }
  const int64_t b = file.ReadIntAttribute("tree_branching");
  const int64_t L = file.ReadIntAttribute("tree_levels");
  if (b < 2 || L < 1 || Power(static_cast<int>(b), static_cast<int>(L)) > 1000000) {
    throw InputError("'" + path + "': invalid tree_branching / tree_levels");
  }
  v.id = file.ReadStringAttribute("vocabulary_id");
  TrainVocabularyOptions& o = v.options;
  o.size = static_cast<int>(K);
  o.max_training_descriptors = file.ReadIntAttribute("max_training_descriptors");
  o.iterations = static_cast<int>(file.ReadIntAttribute("iterations"));
  o.init = file.ReadStringAttribute("init");
  o.seed = static_cast<uint64_t>(file.ReadIntAttribute("seed"));
  o.trees = static_cast<int>(file.ReadIntAttribute("trees"));
  o.training_checks = static_cast<int>(file.ReadIntAttribute("training_checks"));
  o.tree_branching = static_cast<int>(b);
  o.tree_levels = static_cast<int>(L);
  v.iterations_run = static_cast<int>(file.ReadIntAttribute("iterations_run"));
  v.mean_squared_error = file.ReadDoubleAttribute("mean_squared_error");

  v.words.resize(K, kDescriptorDim);
  file.ReadInto<float>("words/centre", {K, kDescriptorDim}, v.words.data(), v.words.size());
  v.training_count = file.Read<int64_t>("words/num_training_descriptors", {K});
  v.tree.branching = static_cast<int>(b);
  v.tree.fine_to_coarse.resize(K, L);
  file.ReadInto<int32_t>("tree/fine_to_coarse", {K, L}, v.tree.fine_to_coarse.data(),
                         v.tree.fine_to_coarse.size());
  for (int l = 1; l <= L; ++l) {
    const int64_t nodes = Power(static_cast<int>(b), l);
    FloatDescriptorMatrix c(nodes, kDescriptorDim);
    file.ReadInto<float>(LevelGroup(l) + "/centre", {nodes, kDescriptorDim}, c.data(), c.size());
    v.tree.centres.push_back(std::move(c));
    v.tree.num_words.push_back(file.Read<int32_t>(LevelGroup(l) + "/num_words", {nodes}));
  }
  v.source_scenes = file.ReadStrings("training/scene");
  v.source_num_descriptors = file.Read<int64_t>("training/num_descriptors",
                                                {static_cast<int64_t>(v.source_scenes.size())});
  v.Validate(path);
  if (VocabularyId(v.words) != v.id) {
    throw InputError("'" + path + "': attribute vocabulary_id (" + v.id +
                     ") does not match words/centre (" + VocabularyId(v.words) +
                     "); the file was modified");
  }
  return v;
}

}  // namespace hybridmap
