#include "hybridmap/scene/descriptors_io.h"

#include <stdexcept>

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"

namespace hybridmap {

void WriteDescriptorsFile(const std::string& path, const DescriptorsFile& data) {
  const PointDescriptors& d = data.descriptors;
  d.Validate(path);
  AtomicOutput out(path);
  {
    h5::File file = h5::File::Create(out.temp_path());
    file.WriteAttribute("format_version", kDescriptorsFormatVersion);
    file.WriteAttribute("scene", data.scene);
    file.WriteAttribute("mode", ToString(d.mode));
    file.WriteAttribute("num_points", d.num_points());
    file.WriteAttribute("num_descriptors", d.size());
    file.WriteAttribute("vocabulary_id", data.vocabulary_id);
    file.WriteAttribute("num_words", data.num_words);
    file.Write("points/offsets", d.offsets);
    file.Write<uint8_t>("descriptors/descriptor", {d.size(), kDescriptorDim}, d.descriptor.data());
    file.Write("descriptors/point_index", d.point_index);
    file.Write("descriptors/num_observations", d.num_observations);
    file.Write("descriptors/word", d.word);
    file.Close();
  }
  out.Commit();
}

DescriptorsFile ReadDescriptorsFile(const std::string& path) {
  const h5::File file = h5::File::Open(path);
  file.RequireFormatVersion(kDescriptorsFormatVersion);
  DescriptorsFile data;
  PointDescriptors& d = data.descriptors;
  data.scene = file.ReadStringAttribute("scene");
  try {  // a bad value in a file is bad input, not a bad option
    d.mode =
        ParseDescriptorMode(file.ReadStringAttribute("mode"), "attribute 'mode' of '" + path + "'");
  } catch (const std::invalid_argument& e) {
    throw InputError(e.what());
  }
  data.vocabulary_id = file.ReadStringAttribute("vocabulary_id");
  data.num_words = file.ReadIntAttribute("num_words");
  const int64_t P = file.ReadIntAttribute("num_points");
  const int64_t D = file.ReadIntAttribute("num_descriptors");
  if (P < 0 || D < 0) throw InputError("'" + path + "': negative num_points / num_descriptors");
  d.offsets = file.Read<int64_t>("points/offsets", {P + 1});
  d.descriptor.resize(D, kDescriptorDim);
  file.ReadInto<uint8_t>("descriptors/descriptor", {D, kDescriptorDim}, d.descriptor.data(),
                         d.descriptor.size());
  d.point_index = file.Read<int32_t>("descriptors/point_index", {D});
  d.num_observations = file.Read<int32_t>("descriptors/num_observations", {D});
  d.word = file.Read<int32_t>("descriptors/word", {D});
  d.Validate(path);
  if (d.mode == DescriptorMode::kIntegerMeanPerWord) {
    for (int64_t r = 0; r < D; ++r) {
      if (d.word[r] >= data.num_words) {
        throw InputError("'" + path + "': descriptors/word[" + std::to_string(r) +
                         "] >= num_words " + std::to_string(data.num_words));
      }
    }
  }
  return data;
}

}  // namespace hybridmap
