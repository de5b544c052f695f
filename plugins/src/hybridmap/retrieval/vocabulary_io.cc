#include "hybridmap/retrieval/vocabulary_io.h"

#include <algorithm>
#include <numeric>
#include <stdexcept>

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"
#include "hybridmap/io/hdf5_small.h"

namespace hybridmap {
namespace {

std::string LevelGroup(int level) { return "tree/level_" + std::to_string(level); }

}  // namespace

void WriteVocabulary(const std::string& path, const Vocabulary& v) {
  v.Validate(path);
  if (VocabularyId(v.words) != v.id) {
    throw std::invalid_argument("WriteVocabulary: id " + v.id + " is not VocabularyId(words) " +
                                VocabularyId(v.words));
  }
  AtomicOutput out(path);
  {
    h5::Handle handle = h5::CreateSmallFile(out.temp_path());
    const hid_t file = handle.get();
    const std::string& where = out.temp_path();
    const int64_t K = v.size();
    const int L = v.tree.num_levels();
    const TrainVocabularyOptions& o = v.options;
    const auto attr = [&](const char* name, const auto& value) {
      h5::WriteSmallAttribute(file, where, name, value);
    };
    attr("format_version", kVocabularyFormatVersion);
    attr("num_words", K);
    attr("descriptor_dim", int64_t{kDescriptorDim});
    attr("vocabulary_id", v.id);
    attr("tree_branching", int64_t{v.tree.branching});
    attr("tree_levels", int64_t{L});
    attr("training_source", std::string("observations"));
    attr("num_training_descriptors",
         std::accumulate(v.training_count.begin(), v.training_count.end(), int64_t{0}));
    attr("max_training_descriptors", o.max_training_descriptors);
    attr("iterations", int64_t{o.iterations});
    attr("iterations_run", int64_t{v.iterations_run});
    attr("init", o.init);
    attr("seed", static_cast<int64_t>(o.seed));
    attr("trees", int64_t{o.trees});
    attr("training_checks", int64_t{o.training_checks});
    attr("mean_squared_error", v.mean_squared_error);
    if (!v.training_request.empty()) attr("training_request", v.training_request);

    const auto write_centres = [&](const std::string& name, const FloatDescriptorMatrix& c) {
      DescriptorMatrix rounded(c.rows(), kDescriptorDim);
      for (int64_t i = 0; i < c.size(); ++i) rounded.data()[i] = RoundCentre(c.data()[i]);
      h5::WriteSmallDataset<uint8_t>(file, where, name, {c.rows(), kDescriptorDim},
                                     H5T_NATIVE_UINT8, rounded.data());
    };
    write_centres("words/centre", v.words);
    int64_t max_count = 0;
    for (const int64_t n : v.training_count) max_count = std::max(max_count, n);
    h5::WriteSmallDataset<int64_t>(file, where, "words/num_training_descriptors", {K},
                                   h5::SmallestUnsigned(static_cast<uint64_t>(max_count)),
                                   v.training_count.data());
    h5::WriteSmallDataset<int32_t>(
        file, where, "tree/fine_to_coarse", {K, L},
        h5::SmallestUnsigned(static_cast<uint64_t>(TreeLevelNodes(v.tree.branching, L) - 1)),
        v.tree.fine_to_coarse.data());
    for (int l = 1; l <= L; ++l) {
      write_centres(LevelGroup(l) + "/centre", v.tree.centres[l - 1]);
      h5::WriteSmallDataset<int32_t>(
          file, where, LevelGroup(l) + "/num_words", {TreeLevelNodes(v.tree.branching, l)},
          h5::SmallestUnsigned(static_cast<uint64_t>(K)), v.tree.num_words[l - 1].data());
    }
    h5::WriteFixedStrings(file, where, "training/scene", v.source_scenes);
    h5::WriteSmallDataset<int64_t>(file, where, "training/num_descriptors",
                                   {static_cast<int64_t>(v.source_num_descriptors.size())},
                                   H5T_NATIVE_INT64, v.source_num_descriptors.data());
    if (!v.source_num_observations.empty()) {
      if (v.source_num_observations.size() != v.source_scenes.size()) {
        throw std::invalid_argument("WriteVocabulary: source_num_observations has " +
                                    std::to_string(v.source_num_observations.size()) +
                                    " entries for " + std::to_string(v.source_scenes.size()) +
                                    " scenes");
      }
      h5::WriteSmallDataset<int64_t>(file, where, "training/num_observations",
                                     {static_cast<int64_t>(v.source_num_observations.size())},
                                     H5T_NATIVE_INT64, v.source_num_observations.data());
    }
    if (H5Fflush(file, H5F_SCOPE_GLOBAL) < 0 || H5Fclose(handle.Release()) < 0) {
      throw OutputError(h5::WithHdf5Detail("cannot write '" + where + "'"));
    }
  }
  out.Commit();
}

Vocabulary ReadVocabulary(const std::string& path) {
  const h5::File file = h5::File::Open(path);
  h5::RequireFormatVersion(file, kVocabularyFormatVersion, "vocabulary file",
                           "train it again with this version of `train_vocabulary` "
                           "(format_version 2 stores uint8 centres and a new vocabulary id)");
  Vocabulary v;
  const int64_t K = file.ReadIntAttribute("num_words");
  if (K < 1) throw InputError("'" + path + "': num_words must be >= 1");
  const int64_t dim = file.ReadIntAttribute("descriptor_dim");
  if (dim != kDescriptorDim) {
    throw InputError("'" + path + "': descriptor_dim is " + std::to_string(dim) + ", expected 128");
  }
  const int64_t b = file.ReadIntAttribute("tree_branching");
  const int64_t L = file.ReadIntAttribute("tree_levels");
  // Bounds first, so that the casts below cannot wrap.
  if (b < 2 || b > kMaxTreeLeaves || L < 1 || L > 64 ||
      TreeLevelNodes(static_cast<int>(b), static_cast<int>(L)) > kMaxTreeLeaves) {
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

  const auto read_centres = [&](const std::string& name, int64_t rows) {
    const std::vector<uint8_t> bytes = file.Read<uint8_t>(name, {rows, kDescriptorDim});
    FloatDescriptorMatrix c(rows, kDescriptorDim);
    for (int64_t i = 0; i < c.size(); ++i) c.data()[i] = static_cast<float>(bytes[i]);
    return c;
  };
  v.words = read_centres("words/centre", K);
  v.training_count =
      h5::ReadUnsigned<int64_t>(file, "words/num_training_descriptors", {K}, {1, 2, 4, 8});
  v.tree.branching = static_cast<int>(b);
  const std::vector<int32_t> f2c =
      h5::ReadUnsigned<int32_t>(file, "tree/fine_to_coarse", {K, L}, {1, 2, 4});
  v.tree.fine_to_coarse =
      Eigen::Map<const Eigen::Matrix<int32_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          f2c.data(), K, L);
  for (int l = 1; l <= L; ++l) {
    const int64_t nodes = TreeLevelNodes(static_cast<int>(b), l);
    v.tree.centres.push_back(read_centres(LevelGroup(l) + "/centre", nodes));
    v.tree.num_words.push_back(
        h5::ReadUnsigned<int32_t>(file, LevelGroup(l) + "/num_words", {nodes}, {1, 2, 4}));
  }
  v.source_scenes = file.ReadStrings("training/scene");
  v.source_num_descriptors = file.Read<int64_t>("training/num_descriptors",
                                                {static_cast<int64_t>(v.source_scenes.size())});
  // Recorded since the stage keeps vocabularies on small growth; older files
  // have neither (the stage then retrains).
  if (file.Exists("training/num_observations")) {
    v.source_num_observations = file.Read<int64_t>("training/num_observations",
                                                   {static_cast<int64_t>(v.source_scenes.size())});
  }
  if (file.HasAttribute("training_request")) {
    v.training_request = file.ReadStringAttribute("training_request");
  }
  v.Validate(path);
  if (VocabularyId(v.words) != v.id) {
    throw InputError("'" + path + "': attribute vocabulary_id (" + v.id +
                     ") does not match words/centre (" + VocabularyId(v.words) +
                     "); the file was modified");
  }
  return v;
}

}  // namespace hybridmap
