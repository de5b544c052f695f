#include "hybridmap/io/hdf5_small.h"

#include <algorithm>
#include <limits>

namespace hybridmap {
namespace h5 {
namespace {

std::string Detail(const std::string& message) { return WithHdf5Detail(message); }

Handle LinkCreateList() {
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  H5Pset_char_encoding(lcpl.get(), H5T_CSET_UTF8);
  return lcpl;
}

// Creates the parent groups of `name` with compact links and no times.
void CreateParents(hid_t file, const std::string& path, const std::string& name) {
  std::string prefix;
  size_t start = 0;
  while (true) {
    const size_t slash = name.find('/', start);
    if (slash == std::string::npos) return;
    prefix = name.substr(0, slash);
    start = slash + 1;
    if (prefix.empty()) continue;
    const htri_t exists = H5Lexists(file, prefix.c_str(), H5P_DEFAULT);
    if (exists > 0) continue;
    LastHdf5Error();
    Handle gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
    H5Pset_obj_track_times(gcpl.get(), 0);
    H5Pset_link_phase_change(gcpl.get(), kMaxCompact, std::min(kMaxCompact, 64u));
    H5Pset_attr_phase_change(gcpl.get(), kMaxCompact, std::min(kMaxCompact, 64u));
    Handle group(H5Gcreate2(file, prefix.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose);
    if (!group.valid()) {
      throw OutputError(Detail("cannot create group '" + prefix + "' in '" + path + "'"));
    }
  }
}

std::string DescribeDtype(hid_t type) {
  const H5T_class_t cls = H5Tget_class(type);
  const size_t size = H5Tget_size(type);
  if (cls == H5T_INTEGER) {
    return std::string(H5Tget_sign(type) == H5T_SGN_NONE ? "uint" : "int") +
           std::to_string(8 * size);
  }
  if (cls == H5T_FLOAT) return "float" + std::to_string(8 * size);
  if (cls == H5T_STRING) return "string";
  return "type class " + std::to_string(static_cast<int>(cls));
}

}  // namespace

void CreateSmallGroup(hid_t file, const std::string& path, const std::string& name,
                      unsigned num_links, unsigned max_name_length) {
  Handle gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
  H5Pset_obj_track_times(gcpl.get(), 0);
  H5Pset_link_phase_change(gcpl.get(), kMaxCompact, std::min(kMaxCompact, 64u));
  H5Pset_attr_phase_change(gcpl.get(), kMaxCompact, std::min(kMaxCompact, 64u));
  H5Pset_est_link_info(gcpl.get(), num_links, max_name_length);
  Handle group(H5Gcreate2(file, name.c_str(), LinkCreateList().get(), gcpl.get(), H5P_DEFAULT),
               H5Gclose);
  if (!group.valid()) {
    throw OutputError(Detail("cannot create group '" + name + "' in '" + path + "'"));
  }
}

Handle CreateSmallFile(const std::string& path, unsigned root_links, unsigned root_name_length) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST);
  H5Pset_meta_block_size(fapl.get(), 0);
  H5Pset_small_data_block_size(fapl.get(), 0);
  Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
  H5Pset_obj_track_times(fcpl.get(), 0);
  H5Pset_link_phase_change(fcpl.get(), kMaxCompact, std::min(kMaxCompact, 64u));
  H5Pset_attr_phase_change(fcpl.get(), kMaxCompact, std::min(kMaxCompact, 64u));
  if (root_links > 0) H5Pset_est_link_info(fcpl.get(), root_links, root_name_length);
  const hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get());
  if (id < 0) throw OutputError(Detail("cannot create HDF5 file '" + path + "'"));
  return Handle(id, H5Fclose);
}

int SmallestUnsignedBytes(uint64_t max_value) {
  if (max_value <= std::numeric_limits<uint8_t>::max()) return 1;
  if (max_value <= std::numeric_limits<uint16_t>::max()) return 2;
  if (max_value <= std::numeric_limits<uint32_t>::max()) return 4;
  return 8;
}

hid_t SmallestUnsigned(uint64_t max_value) {
  switch (SmallestUnsignedBytes(max_value)) {
    case 1:
      return H5T_NATIVE_UINT8;
    case 2:
      return H5T_NATIVE_UINT16;
    case 4:
      return H5T_NATIVE_UINT32;
    default:
      return H5T_NATIVE_UINT64;
  }
}

std::string UnsignedName(int bytes) { return "uint" + std::to_string(8 * bytes); }

void WriteSmallDataset(hid_t file, const std::string& path, const std::string& name,
                       const Shape& shape, hid_t file_type, hid_t mem_type, const void* data) {
  std::vector<hsize_t> dims;
  hsize_t n = 1;
  for (const int64_t d : shape) {
    if (d < 0) throw std::invalid_argument("WriteSmallDataset: negative dimension for " + name);
    dims.push_back(static_cast<hsize_t>(d));
    n *= static_cast<hsize_t>(d);
  }
  CreateParents(file, path, name);
  Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  H5Pset_obj_track_times(dcpl.get(), 0);
  H5Pset_layout(dcpl.get(), H5D_CONTIGUOUS);
  H5Pset_fill_time(dcpl.get(), H5D_FILL_TIME_NEVER);
  H5Pset_alloc_time(dcpl.get(), H5D_ALLOC_TIME_LATE);
  // No room reserved for attributes in the object header (HDF5 reserves
  // 256 bytes per dataset otherwise).
  H5Pset_dset_no_attrs_hint(dcpl.get(), 1);
  Handle dataset(H5Dcreate2(file, name.c_str(), file_type, space.get(), LinkCreateList().get(),
                            dcpl.get(), H5P_DEFAULT),
                 H5Dclose);
  if (!dataset.valid()) {
    throw OutputError(Detail("cannot create dataset '" + name + "' in '" + path + "'"));
  }
  if (n > 0 && H5Dwrite(dataset.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
    throw OutputError(Detail("cannot write dataset '" + name + "' in '" + path + "'"));
  }
}

void WriteFixedStrings(hid_t file, const std::string& path, const std::string& name,
                       const std::vector<std::string>& values) {
  // NULLTERM with room for the terminator: what readers (hdf5.cc) expect.
  size_t width = 1;
  for (const std::string& v : values) width = std::max(width, v.size() + 1);
  std::vector<char> buffer(values.size() * width, '\0');
  for (size_t i = 0; i < values.size(); ++i) {
    std::copy(values[i].begin(), values[i].end(), buffer.begin() + i * width);
  }
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), width);
  H5Tset_strpad(type.get(), H5T_STR_NULLTERM);
  H5Tset_cset(type.get(), H5T_CSET_ASCII);  // readers (hdf5.cc) convert to ASCII; bytes kept as is
  WriteSmallDataset(file, path, name, {static_cast<int64_t>(values.size())}, type.get(), type.get(),
                    buffer.data());
}

void WriteSmallAttribute(hid_t file, const std::string& path, const std::string& name,
                         int64_t value, const std::string& object) {
  WriteScalarAttribute(file, path, object, name, H5T_NATIVE_INT64, &value);
}

void WriteSmallAttribute(hid_t file, const std::string& path, const std::string& name, double value,
                         const std::string& object) {
  WriteScalarAttribute(file, path, object, name, H5T_NATIVE_DOUBLE, &value);
}

void WriteSmallAttribute(hid_t file, const std::string& path, const std::string& name,
                         const std::string& value, const std::string& object) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), value.size() + 1);
  H5Tset_strpad(type.get(), H5T_STR_NULLTERM);
  H5Tset_cset(type.get(), H5T_CSET_ASCII);  // readers (hdf5.cc) convert to ASCII; bytes kept as is
  std::vector<char> buffer(value.size() + 1, '\0');
  std::copy(value.begin(), value.end(), buffer.begin());
  WriteScalarAttribute(file, path, object, name, type.get(), buffer.data());
}

template <typename T>
std::vector<T> ReadUnsigned(const File& file, const std::string& name, const Shape& expected,
                            const std::vector<int>& allowed_bytes, std::vector<int64_t>* shape,
                            int* bytes) {
  file.RequireDataset(name);
  const std::vector<int64_t> actual = file.DatasetShape(name);
  Handle dataset(H5Dopen2(file.id(), name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!dataset.valid()) {
    throw InputError(Detail("'" + file.path() + "': cannot open dataset '" + name + "'"));
  }
  Handle type(H5Dget_type(dataset.get()), H5Tclose);
  const int width = static_cast<int>(H5Tget_size(type.get()));
  const bool ok =
      H5Tget_class(type.get()) == H5T_INTEGER && H5Tget_sign(type.get()) == H5T_SGN_NONE &&
      std::find(allowed_bytes.begin(), allowed_bytes.end(), width) != allowed_bytes.end();
  if (!ok) {
    std::string names;
    for (const int b : allowed_bytes) names += (names.empty() ? "" : " or ") + UnsignedName(b);
    throw InputError("dataset '" + name + "' in '" + file.path() + "' has dtype " +
                     DescribeDtype(type.get()) + ", expected " + names);
  }
  bool shape_ok = actual.size() == expected.size();
  for (size_t i = 0; shape_ok && i < expected.size(); ++i) {
    shape_ok = expected[i] == kAny || expected[i] == actual[i];
  }
  if (!shape_ok) {
    auto format = [](const Shape& s) {
      std::string out = "[";
      for (size_t i = 0; i < s.size(); ++i) {
        out += (i ? ", " : "") + (s[i] == kAny ? std::string("*") : std::to_string(s[i]));
      }
      return out + "]";
    };
    throw InputError("dataset '" + name + "' in '" + file.path() + "' has shape " + format(actual) +
                     ", expected " + format(expected));
  }
  int64_t n = 1;
  for (const int64_t d : actual) n *= d;
  std::vector<T> out(static_cast<size_t>(n));
  if (n > 0 && H5Dread(dataset.get(), TypeTraits<T>::Native(), H5S_ALL, H5S_ALL, H5P_DEFAULT,
                       out.data()) < 0) {
    throw InputError(Detail("cannot read dataset '" + name + "' in '" + file.path() +
                            "': the file is truncated or corrupt"));
  }
  if (shape != nullptr) *shape = actual;
  if (bytes != nullptr) *bytes = width;
  return out;
}

template std::vector<int32_t> ReadUnsigned<int32_t>(const File&, const std::string&, const Shape&,
                                                    const std::vector<int>&, std::vector<int64_t>*,
                                                    int*);
template std::vector<int64_t> ReadUnsigned<int64_t>(const File&, const std::string&, const Shape&,
                                                    const std::vector<int>&, std::vector<int64_t>*,
                                                    int*);
template std::vector<uint8_t> ReadUnsigned<uint8_t>(const File&, const std::string&, const Shape&,
                                                    const std::vector<int>&, std::vector<int64_t>*,
                                                    int*);

int64_t RequireFormatVersion(const File& file, int64_t expected, const std::string& what,
                             const std::string& hint, int64_t oldest) {
  if (!file.HasAttribute("format_version")) {
    throw InputError(what + " '" + file.path() +
                     "' has no root attribute 'format_version' (expected " +
                     std::to_string(expected) + "); " + hint);
  }
  const int64_t version = file.ReadIntAttribute("format_version");
  if (version > expected || version < (oldest < 0 ? expected : oldest)) {
    throw InputError(what + " '" + file.path() + "' has format_version " + std::to_string(version) +
                     ", this reader needs format_version " + std::to_string(expected) + "; " +
                     hint);
  }
  return version;
}

}  // namespace h5
}  // namespace hybridmap
