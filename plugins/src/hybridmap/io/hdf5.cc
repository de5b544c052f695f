#include "hybridmap/io/hdf5.h"

#include <cmath>
#include <filesystem>
#include <sstream>

namespace hybridmap {
namespace h5 {
namespace {

void DisableAutoPrint() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

herr_t WalkCallback(unsigned n, const H5E_error2_t* err, void* data) {
  auto* out = static_cast<std::string*>(data);
  if (n == 0 && err != nullptr && err->desc != nullptr) *out = err->desc;
  return 0;
}

// Every message of the error stack, for the system error under HDF5's own
// (a full disk surfaces as "slist already enabled?" or "unable to flush").
herr_t WalkAllCallback(unsigned, const H5E_error2_t* err, void* data) {
  if (err != nullptr && err->desc != nullptr)
    *static_cast<std::string*>(data) += std::string(err->desc) + "\n";
  return 0;
}

std::string FormatShape(const std::vector<int64_t>& shape) {
  std::ostringstream s;
  s << "[";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) s << ", ";
    if (shape[i] == kAny) {
      s << "*";
    } else {
      s << shape[i];
    }
  }
  s << "]";
  return s.str();
}

std::string DescribeType(hid_t type) {
  const H5T_class_t cls = H5Tget_class(type);
  const size_t size = H5Tget_size(type);
  switch (cls) {
    case H5T_INTEGER:
      return std::string(H5Tget_sign(type) == H5T_SGN_NONE ? "uint" : "int") +
             std::to_string(8 * size);
    case H5T_FLOAT:
      return "float" + std::to_string(8 * size);
    case H5T_STRING:
      return "string";
    case H5T_COMPOUND:
      return "compound";
    case H5T_ENUM:
      return "enum";
    default:
      return "type class " + std::to_string(static_cast<int>(cls));
  }
}

std::vector<std::string> SplitPath(const std::string& name) {
  std::vector<std::string> parts;
  std::string current;
  for (char c : name) {
    if (c == '/') {
      if (!current.empty()) parts.push_back(current);
      current.clear();
    } else {
      current += c;
    }
  }
  if (!current.empty()) parts.push_back(current);
  return parts;
}

template <typename T>
void CheckFiniteImpl(const T* data, int64_t n, const std::string& where) {
  for (int64_t i = 0; i < n; ++i) {
    if (!std::isfinite(data[i])) {
      std::ostringstream s;
      s << where << " contains a non-finite value (" << data[i] << ") at flat index " << i;
      throw InputError(s.str());
    }
  }
}

}  // namespace

std::string LastHdf5Error() {
  std::string message;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, WalkCallback, &message);
  H5Eclear2(H5E_DEFAULT);
  return message;
}

std::string WithHdf5Detail(const std::string& message) {
  std::string all;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, WalkAllCallback, &all);
  if (all.find("errno = 28") != std::string::npos ||
      all.find("No space left on device") != std::string::npos) {
    H5Eclear2(H5E_DEFAULT);
    return message + ": writing failed for lack of space (no space left on the device)";
  }
  if (all.find("Disk quota exceeded") != std::string::npos) {
    H5Eclear2(H5E_DEFAULT);
    return message + ": writing failed for lack of space (disk quota exceeded)";
  }
  const std::string detail = LastHdf5Error();
  return detail.empty() ? message : message + " (HDF5: " + detail + ")";
}

void CheckFinite(const float* data, int64_t n, const std::string& where) {
  CheckFiniteImpl(data, n, where);
}
void CheckFinite(const double* data, int64_t n, const std::string& where) {
  CheckFiniteImpl(data, n, where);
}

File File::Open(const std::string& path) {
  DisableAutoPrint();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw InputError("'" + path + "': file not found");
  }
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InputError("'" + path + "': not a regular file");
  }
  const htri_t is_hdf5 = H5Fis_hdf5(path.c_str());
  if (is_hdf5 <= 0) {
    LastHdf5Error();
    throw InputError("'" + path +
                     "' is not an HDF5 file (no HDF5 signature; wrong format or "
                     "truncated)");
  }
  const hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (id < 0) {
    throw InputError(
        WithHdf5Detail("cannot open '" + path + "' as HDF5: the file is truncated or corrupt"));
  }
  return File(path, Handle(id, H5Fclose), /*writable=*/false);
}

File File::Create(const std::string& path) {
  DisableAutoPrint();
  // No object times (HDF5 stamps every object by default), so that equal
  // content gives equal bytes: the checksums map.h5 records of its inputs
  // then change only with the content.
  Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
  H5Pset_obj_track_times(fcpl.get(), 0);
  const hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl.get(), H5P_DEFAULT);
  if (id < 0) {
    throw OutputError(WithHdf5Detail("cannot create HDF5 file '" + path + "'"));
  }
  return File(path, Handle(id, H5Fclose), /*writable=*/true);
}

File File::OpenReadWrite(const std::string& path) {
  DisableAutoPrint();
  const hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  if (id < 0) {
    throw InputError(WithHdf5Detail("cannot open '" + path + "' for writing"));
  }
  return File(path, Handle(id, H5Fclose), /*writable=*/true);
}

void File::Delete(const std::string& name) {
  if (H5Ldelete(file_.get(), name.c_str(), H5P_DEFAULT) < 0) {
    throw OutputError(WithHdf5Detail("cannot delete '" + name + "' in '" + path_ + "'"));
  }
}

void File::Close() {
  if (!file_.valid()) return;
  if (writable_ && H5Fflush(file_.get(), H5F_SCOPE_GLOBAL) < 0) {
    const std::string message =
        WithHdf5Detail("cannot flush '" + path_ + "'");  // before close adds errors
    file_.Reset();
    LastHdf5Error();
    throw OutputError(message);
  }
  const hid_t id = file_.Release();  // close explicitly to see errors
  if (H5Fclose(id) < 0 && writable_) {
    throw OutputError(WithHdf5Detail("cannot close '" + path_ + "'"));
  }
}

std::string File::Where(const std::string& name) const {
  return "dataset '" + name + "' in '" + path_ + "'";
}

bool File::Exists(const std::string& name) const {
  std::string prefix;
  for (const std::string& part : SplitPath(name)) {
    prefix += (prefix.empty() ? "" : "/") + part;
    const htri_t exists = H5Lexists(id(), prefix.c_str(), H5P_DEFAULT);
    if (exists <= 0) {
      LastHdf5Error();
      return false;
    }
  }
  return true;
}

void File::RequireGroup(const std::string& name) const {
  std::string prefix;
  for (const std::string& part : SplitPath(name)) {
    prefix += (prefix.empty() ? "" : "/") + part;
    if (!Exists(prefix)) {
      throw InputError("'" + path_ + "': missing group '" + prefix + "'");
    }
  }
}

void File::RequireDataset(const std::string& name) const {
  const std::vector<std::string> parts = SplitPath(name);
  std::string prefix;
  for (size_t i = 0; i + 1 < parts.size(); ++i) {
    prefix += (prefix.empty() ? "" : "/") + parts[i];
    if (!Exists(prefix)) {
      throw InputError("'" + path_ + "': missing group '" + prefix + "' (needed for dataset '" +
                       name + "')");
    }
  }
  if (!Exists(name)) {
    throw InputError("'" + path_ + "': missing dataset '" + name + "'");
  }
}

Handle File::OpenDataset(const std::string& name) const {
  RequireDataset(name);
  const hid_t id = H5Dopen2(file_.get(), name.c_str(), H5P_DEFAULT);
  if (id < 0) {
    throw InputError(
        WithHdf5Detail("'" + path_ + "': '" + name + "' is not a dataset or cannot be opened"));
  }
  return Handle(id, H5Dclose);
}

std::vector<int64_t> File::DatasetShape(const std::string& name) const {
  Handle dataset = OpenDataset(name);
  Handle space(H5Dget_space(dataset.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) throw InputError(WithHdf5Detail(Where(name) + ": cannot read its shape"));
  std::vector<hsize_t> dims(static_cast<size_t>(rank));
  if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  return std::vector<int64_t>(dims.begin(), dims.end());
}

int64_t File::CheckDataset(hid_t dataset, const std::string& name, H5T_class_t cls, size_t size,
                           bool is_signed, const char* type_name, const Shape& expected,
                           std::vector<int64_t>* shape) const {
  Handle type(H5Dget_type(dataset), H5Tclose);
  const H5T_class_t actual_class = H5Tget_class(type.get());
  const size_t actual_size = H5Tget_size(type.get());
  bool ok = actual_class == cls && actual_size == size;
  if (ok && cls == H5T_INTEGER) {
    ok = (H5Tget_sign(type.get()) != H5T_SGN_NONE) == is_signed;
  }
  if (!ok) {
    throw InputError(Where(name) + " has dtype " + DescribeType(type.get()) + ", expected " +
                     type_name);
  }
  Handle space(H5Dget_space(dataset), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  std::vector<hsize_t> dims(static_cast<size_t>(std::max(rank, 0)));
  if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  std::vector<int64_t> actual(dims.begin(), dims.end());
  bool shape_ok = actual.size() == expected.size();
  for (size_t i = 0; shape_ok && i < expected.size(); ++i) {
    shape_ok = expected[i] == kAny || expected[i] == actual[i];
  }
  if (!shape_ok) {
    throw InputError(Where(name) + " has shape " + FormatShape(actual) + ", expected " +
                     FormatShape(expected));
  }
  int64_t n = 1;
  for (int64_t d : actual) n *= d;
  if (shape != nullptr) *shape = actual;
  return n;
}

void File::ReadRaw(hid_t dataset, const std::string& name, hid_t mem_type, void* out) const {
  if (H5Dread(dataset, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out) < 0) {
    throw InputError(
        WithHdf5Detail("cannot read " + Where(name) + ": the file is truncated or corrupt"));
  }
}

void File::ReadRowsRaw(hid_t dataset, const std::string& name, const std::vector<int64_t>& shape,
                       int64_t begin, int64_t count, hid_t mem_type, void* out) const {
  if (shape.empty()) throw InputError(Where(name) + " is a scalar; rows cannot be read");
  if (begin < 0 || count < 0 || begin > shape[0] - count) {
    throw InputError(Where(name) + " has " + std::to_string(shape[0]) + " rows; cannot read rows " +
                     std::to_string(begin) + " .. " + std::to_string(begin + count - 1));
  }
  if (count == 0) return;
  std::vector<hsize_t> start(shape.size(), 0), size(shape.begin(), shape.end());
  start[0] = static_cast<hsize_t>(begin);
  size[0] = static_cast<hsize_t>(count);
  Handle file_space(H5Dget_space(dataset), H5Sclose);
  Handle mem_space(H5Screate_simple(static_cast<int>(size.size()), size.data(), nullptr), H5Sclose);
  if (!file_space.valid() || !mem_space.valid() ||
      H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, size.data(),
                          nullptr) < 0 ||
      H5Dread(dataset, mem_type, mem_space.get(), file_space.get(), H5P_DEFAULT, out) < 0) {
    throw InputError(WithHdf5Detail("cannot read rows " + std::to_string(begin) + " .. " +
                                    std::to_string(begin + count - 1) + " of " + Where(name) +
                                    ": the file is truncated or corrupt"));
  }
}

std::vector<std::string> File::ReadStrings(const std::string& name, int64_t expected_size) const {
  Handle dataset = OpenDataset(name);
  Handle type(H5Dget_type(dataset.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING) {
    throw InputError(Where(name) + " has dtype " + DescribeType(type.get()) + ", expected string");
  }
  Handle space(H5Dget_space(dataset.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  hsize_t n = 0;
  if (rank == 1) H5Sget_simple_extent_dims(space.get(), &n, nullptr);
  if (rank != 1 || (expected_size != kAny && static_cast<int64_t>(n) != expected_size)) {
    std::vector<int64_t> actual;
    if (rank == 1) actual.push_back(static_cast<int64_t>(n));
    throw InputError(Where(name) + " has shape " + FormatShape(actual) + ", expected " +
                     FormatShape({expected_size}));
  }
  std::vector<std::string> out(n);
  if (n == 0) return out;
  if (H5Tis_variable_str(type.get()) > 0) {
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem.get(), H5T_VARIABLE);
    H5Tset_cset(mem.get(), H5Tget_cset(type.get()));
    std::vector<char*> buffer(n, nullptr);
    if (H5Dread(dataset.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()) < 0) {
      throw InputError(
          WithHdf5Detail("cannot read " + Where(name) + ": the file is truncated or corrupt"));
    }
    for (hsize_t i = 0; i < n; ++i) out[i] = buffer[i] != nullptr ? buffer[i] : "";
    H5Dvlen_reclaim(mem.get(), space.get(), H5P_DEFAULT, buffer.data());
  } else {
    const size_t size = H5Tget_size(type.get());
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem.get(), size);
    std::vector<char> buffer(n * size);
    if (H5Dread(dataset.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()) < 0) {
      throw InputError(
          WithHdf5Detail("cannot read " + Where(name) + ": the file is truncated or corrupt"));
    }
    for (hsize_t i = 0; i < n; ++i) {
      const char* s = buffer.data() + i * size;
      size_t len = 0;
      while (len < size && s[len] != '\0') ++len;
      out[i].assign(s, len);
    }
  }
  return out;
}

Handle File::OpenObject(const std::string& object) const {
  const hid_t id = H5Oopen(file_.get(), object.c_str(), H5P_DEFAULT);
  if (id < 0) {
    throw InputError(WithHdf5Detail("'" + path_ + "': missing object '" + object + "'"));
  }
  return Handle(id, H5Oclose);
}

bool File::HasAttribute(const std::string& name, const std::string& object) const {
  if (object != "/" && !Exists(object)) return false;
  const htri_t exists = H5Aexists_by_name(file_.get(), object.c_str(), name.c_str(), H5P_DEFAULT);
  if (exists < 0) LastHdf5Error();
  return exists > 0;
}

namespace {

std::string AttrWhere(const std::string& name, const std::string& object, const std::string& path) {
  return "attribute '" + name + "' of '" + object + "' in '" + path + "'";
}

// Offset of the first byte of `text` that is not valid UTF-8 or is a control
// character, or npos. String attributes end up in messages and outputs.
size_t FirstNonTextByte(const std::string& text) {
  const auto* b = reinterpret_cast<const unsigned char*>(text.data());
  const size_t n = text.size();
  for (size_t i = 0; i < n;) {
    const unsigned char c = b[i];
    if (c < 0x80) {
      if (c < 0x20 || c == 0x7f) return i;
      ++i;
      continue;
    }
    size_t len = 0;
    unsigned char lo = 0x80, hi = 0xbf;  // allowed range of the second byte
    if (c >= 0xc2 && c <= 0xdf) {
      len = 2;
    } else if (c >= 0xe0 && c <= 0xef) {
      len = 3;
      if (c == 0xe0) lo = 0xa0;  // overlong
      if (c == 0xed) hi = 0x9f;  // surrogates
    } else if (c >= 0xf0 && c <= 0xf4) {
      len = 4;
      if (c == 0xf0) lo = 0x90;  // overlong
      if (c == 0xf4) hi = 0x8f;  // above U+10FFFF
    } else {
      return i;
    }
    if (i + len > n || b[i + 1] < lo || b[i + 1] > hi) return i;
    for (size_t k = 2; k < len; ++k) {
      if (b[i + k] < 0x80 || b[i + k] > 0xbf) return i;
    }
    i += len;
  }
  return std::string::npos;
}

// `text` with bytes outside printable ASCII as \xNN, at most 64 bytes.
std::string EscapedBytes(const std::string& text) {
  static const char* kHex = "0123456789abcdef";
  std::string out;
  for (size_t i = 0; i < text.size() && i < 64; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x20 && c < 0x7f && c != '\\') {
      out += static_cast<char>(c);
    } else {
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    }
  }
  return text.size() > 64 ? out + "..." : out;
}

// `text`, or an InputError naming the attribute when it is not UTF-8 text.
std::string CheckedText(std::string text, const std::string& where) {
  const size_t bad = FirstNonTextByte(text);
  if (bad != std::string::npos) {
    throw InputError(where + " is not UTF-8 text without control characters (byte " +
                     std::to_string(bad) + "): \"" + EscapedBytes(text) + "\"");
  }
  return text;
}

}  // namespace

Handle File::OpenScalarAttribute(const std::string& name, const std::string& object,
                                 H5T_class_t class_a, H5T_class_t class_b, const char* expected,
                                 Handle* type) const {
  if (!HasAttribute(name, object)) {
    throw InputError("'" + path_ + "': missing attribute '" + name + "' of '" + object + "'");
  }
  Handle attr(H5Aopen_by_name(file_.get(), object.c_str(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT),
              H5Aclose);
  *type = Handle(H5Aget_type(attr.get()), H5Tclose);
  Handle space(H5Aget_space(attr.get()), H5Sclose);
  const H5T_class_t cls = H5Tget_class(type->get());
  if ((cls != class_a && cls != class_b) || H5Sget_simple_extent_npoints(space.get()) != 1) {
    throw InputError(AttrWhere(name, object, path_) + " has dtype " + DescribeType(type->get()) +
                     ", expected " + expected);
  }
  return attr;
}

int64_t File::ReadIntAttribute(const std::string& name, const std::string& object) const {
  Handle type;
  const Handle attr =
      OpenScalarAttribute(name, object, H5T_INTEGER, H5T_INTEGER, "a scalar integer", &type);
  int64_t value = 0;
  if (H5Aread(attr.get(), H5T_NATIVE_INT64, &value) < 0) {
    throw InputError(WithHdf5Detail("cannot read " + AttrWhere(name, object, path_)));
  }
  return value;
}

double File::ReadDoubleAttribute(const std::string& name, const std::string& object) const {
  Handle type;
  const Handle attr =
      OpenScalarAttribute(name, object, H5T_INTEGER, H5T_FLOAT, "a scalar number", &type);
  double value = 0;
  if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0) {
    throw InputError(WithHdf5Detail("cannot read " + AttrWhere(name, object, path_)));
  }
  return value;
}

std::string File::ReadStringAttribute(const std::string& name, const std::string& object) const {
  Handle type;
  const Handle attr =
      OpenScalarAttribute(name, object, H5T_STRING, H5T_STRING, "a scalar string", &type);
  if (H5Tis_variable_str(type.get()) > 0) {
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem.get(), H5T_VARIABLE);
    H5Tset_cset(mem.get(), H5Tget_cset(type.get()));
    char* value = nullptr;
    if (H5Aread(attr.get(), mem.get(), &value) < 0) {
      throw InputError(WithHdf5Detail("cannot read " + AttrWhere(name, object, path_)));
    }
    std::string out = value != nullptr ? value : "";
    H5free_memory(value);
    return CheckedText(std::move(out), AttrWhere(name, object, path_));
  }
  const size_t size = H5Tget_size(type.get());
  std::vector<char> buffer(size + 1, '\0');
  Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(mem.get(), size);
  if (H5Aread(attr.get(), mem.get(), buffer.data()) < 0) {
    throw InputError(WithHdf5Detail("cannot read " + AttrWhere(name, object, path_)));
  }
  return CheckedText(std::string(buffer.data()), AttrWhere(name, object, path_));
}

void File::RequireFormatVersion(int64_t expected) const {
  if (!HasAttribute("format_version")) {
    throw InputError("'" + path_ + "': missing root attribute 'format_version' (expected " +
                     std::to_string(expected) + ")");
  }
  const int64_t version = ReadIntAttribute("format_version");
  if (version != expected) {
    throw InputError("'" + path_ + "': unsupported format_version " + std::to_string(version) +
                     ", expected " + std::to_string(expected));
  }
}

void File::WriteRaw(const std::string& name, const Shape& shape, hid_t mem_type, const void* data) {
  std::vector<hsize_t> dims;
  hsize_t n = 1;
  for (int64_t d : shape) {
    if (d < 0) throw std::invalid_argument("h5::File::Write: negative dimension for " + name);
    dims.push_back(static_cast<hsize_t>(d));
    n *= static_cast<hsize_t>(d);
  }
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  H5Pset_obj_track_times(dcpl.get(), 0);
  Handle dataset(H5Dcreate2(file_.get(), name.c_str(), mem_type, space.get(), lcpl.get(),
                            dcpl.get(), H5P_DEFAULT),
                 H5Dclose);
  if (!dataset.valid()) {
    throw OutputError(WithHdf5Detail("cannot create " + Where(name)));
  }
  if (n > 0 && H5Dwrite(dataset.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
    throw OutputError(WithHdf5Detail("cannot write " + Where(name)));
  }
}

void File::WriteStrings(const std::string& name, const std::vector<std::string>& values) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  std::vector<const char*> pointers;
  pointers.reserve(values.size());
  for (const std::string& v : values) pointers.push_back(v.c_str());
  WriteRaw(name, {static_cast<int64_t>(values.size())}, type.get(), pointers.data());
}

void WriteScalarAttribute(hid_t file, const std::string& path, const std::string& object,
                          const std::string& name, hid_t type, const void* value) {
  if (H5Aexists_by_name(file, object.c_str(), name.c_str(), H5P_DEFAULT) > 0) {
    H5Adelete_by_name(file, object.c_str(), name.c_str(), H5P_DEFAULT);
  }
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate_by_name(file, object.c_str(), name.c_str(), type, space.get(), H5P_DEFAULT,
                                H5P_DEFAULT, H5P_DEFAULT),
              H5Aclose);
  if (!attr.valid() || H5Awrite(attr.get(), type, value) < 0) {
    throw OutputError(WithHdf5Detail("cannot write attribute '" + name + "' of '" + object +
                                     "' in '" + path + "'"));
  }
}

void File::WriteAttribute(const std::string& name, int64_t value, const std::string& object) {
  WriteScalarAttribute(file_.get(), path_, object, name, H5T_NATIVE_INT64, &value);
}

void File::WriteAttribute(const std::string& name, double value, const std::string& object) {
  WriteScalarAttribute(file_.get(), path_, object, name, H5T_NATIVE_DOUBLE, &value);
}

void File::WriteAttribute(const std::string& name, const std::string& value,
                          const std::string& object) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  const char* pointer = value.c_str();
  WriteScalarAttribute(file_.get(), path_, object, name, type.get(), &pointer);
}

}  // namespace h5
}  // namespace hybridmap
