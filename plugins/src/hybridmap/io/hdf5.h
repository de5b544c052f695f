// Small RAII layer over the HDF5 C API used by every reader and writer.
//
// Every failure throws InputError (reading) or OutputError (writing) whose
// message names the file, the dataset or attribute, and what is wrong:
// missing group/dataset, wrong dtype, wrong shape, NaN/inf, truncated or
// non-HDF5 file. HDF5's own automatic error printing is switched off; the
// innermost HDF5 error description is appended to messages instead.
//
// Datasets are read whole, or in rows (ReadRowsInto: a hyperslab of
// consecutive rows, for datasets that need not fit in memory). Integer and float datasets must have
// exactly the documented width (an int64 dataset is not accepted where int32 is documented), so a
// mismatch between writer and reader is caught early.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace h5 {

// Owns one hid_t and closes it with the matching H5*close.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  ~Handle() { Reset(); }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& other) noexcept : id_(other.id_), closer_(other.closer_) {
    other.id_ = H5I_INVALID_HID;
  }
  Handle& operator=(Handle&& other) noexcept {
    if (this != &other) {
      Reset();
      id_ = other.id_;
      closer_ = other.closer_;
      other.id_ = H5I_INVALID_HID;
    }
    return *this;
  }
  hid_t get() const { return id_; }
  // Gives up ownership without closing.
  hid_t Release() {
    const hid_t id = id_;
    id_ = H5I_INVALID_HID;
    return id;
  }
  bool valid() const { return id_ >= 0; }
  void Reset() {
    if (id_ >= 0 && closer_ != nullptr) closer_(id_);
    id_ = H5I_INVALID_HID;
  }

 private:
  hid_t id_ = H5I_INVALID_HID;
  Closer closer_ = nullptr;
};

// Innermost message on HDF5's error stack ("" if none), then clears it.
std::string LastHdf5Error();

// `message` plus the pending HDF5 error (and clears it); a write that failed
// for lack of space says so ("writing failed for lack of space").
std::string WithHdf5Detail(const std::string& message);

// Writes (replacing) the scalar attribute `name` of `object` in an open file;
// `path` names the file in the OutputError thrown on failure.
void WriteScalarAttribute(hid_t file, const std::string& path, const std::string& object,
                          const std::string& name, hid_t type, const void* value);

// Maps C++ element types to HDF5 type classes.
template <typename T>
struct TypeTraits;
#define HYBRIDMAP_H5_TYPE(T, NATIVE, CLASS, SIGNED, NAME) \
  template <>                                             \
  struct TypeTraits<T> {                                  \
    static hid_t Native() { return NATIVE; }              \
    static constexpr H5T_class_t kClass = CLASS;          \
    static constexpr bool kSigned = SIGNED;               \
    static constexpr const char* kName = NAME;            \
  };
HYBRIDMAP_H5_TYPE(uint8_t, H5T_NATIVE_UINT8, H5T_INTEGER, false, "uint8")
HYBRIDMAP_H5_TYPE(int32_t, H5T_NATIVE_INT32, H5T_INTEGER, true, "int32")
HYBRIDMAP_H5_TYPE(int64_t, H5T_NATIVE_INT64, H5T_INTEGER, true, "int64")
HYBRIDMAP_H5_TYPE(float, H5T_NATIVE_FLOAT, H5T_FLOAT, true, "float32")
HYBRIDMAP_H5_TYPE(double, H5T_NATIVE_DOUBLE, H5T_FLOAT, true, "float64")
#undef HYBRIDMAP_H5_TYPE

// Expected shape: one entry per dimension, kAny for "any size".
constexpr int64_t kAny = -1;
using Shape = std::vector<int64_t>;

// Whether float datasets may hold NaN / inf.
enum class Finite { kRequired, kAllowNonFinite };

// An open HDF5 file. Read-only files come from Open, new ones from Create.
class File {
 public:
  // Opens an existing file read-only. Throws InputError if it does not
  // exist, is not HDF5, or is truncated/corrupt.
  static File Open(const std::string& path);
  // Creates (truncates) a file for writing. Throws OutputError.
  static File Create(const std::string& path);
  // Opens an existing file for reading and writing (tests, tools that
  // amend files). Throws InputError.
  static File OpenReadWrite(const std::string& path);

  // Removes a dataset or group link (tests build corrupted files with it).
  void Delete(const std::string& name);

  const std::string& path() const { return path_; }
  hid_t id() const { return file_.get(); }
  // Flushes and closes; later calls are no-ops. Writers call it before the
  // atomic rename so that errors on close are not lost.
  void Close();

  // True if the group or dataset `name` ("a/b/c") exists.
  bool Exists(const std::string& name) const;
  // Throws InputError naming the first missing group or the dataset.
  void RequireDataset(const std::string& name) const;
  void RequireGroup(const std::string& name) const;

  // Shape of a dataset (throws if missing).
  std::vector<int64_t> DatasetShape(const std::string& name) const;

  // Reads a numeric dataset whose dtype matches T exactly and whose shape
  // matches `expected` (kAny entries match anything; rank must match).
  // Returns the data in row-major order; `shape` receives the actual shape.
  template <typename T>
  std::vector<T> Read(const std::string& name, const Shape& expected,
                      std::vector<int64_t>* shape = nullptr,
                      Finite finite = Finite::kRequired) const;
  // Same, into caller memory of exactly the dataset's size (checked).
  template <typename T>
  void ReadInto(const std::string& name, const Shape& expected, T* out, int64_t num_elements,
                Finite finite = Finite::kRequired) const;

  // Rows [begin, begin + count) of a dataset of rank >= 1 (a hyperslab along
  // its first dimension), whose dtype and shape are checked as for Read, into
  // `out`: count times the elements of one row. Throws InputError for a row
  // range outside the dataset.
  template <typename T>
  void ReadRowsInto(const std::string& name, const Shape& expected, int64_t begin, int64_t count,
                    T* out, Finite finite = Finite::kRequired) const;

  // Checks dtype and shape of a dataset without reading it.
  template <typename T>
  std::vector<int64_t> RequireShape(const std::string& name, const Shape& expected) const {
    using Traits = TypeTraits<T>;
    Handle dataset = OpenDataset(name);
    std::vector<int64_t> actual;
    CheckDataset(dataset.get(), name, Traits::kClass, sizeof(T), Traits::kSigned, Traits::kName,
                 expected, &actual);
    return actual;
  }

  // Reads a 1-D dataset of (variable- or fixed-length) strings.
  std::vector<std::string> ReadStrings(const std::string& name, int64_t expected_size = kAny) const;

  // Attributes of the root group ("/") or of any object path.
  bool HasAttribute(const std::string& name, const std::string& object = "/") const;
  int64_t ReadIntAttribute(const std::string& name, const std::string& object = "/") const;
  double ReadDoubleAttribute(const std::string& name, const std::string& object = "/") const;
  std::string ReadStringAttribute(const std::string& name, const std::string& object = "/") const;
  // Checks the root `format_version` attribute; throws InputError naming the
  // file, the version found and the one expected.
  void RequireFormatVersion(int64_t expected) const;

  // Writers. Intermediate groups are created as needed.
  template <typename T>
  void Write(const std::string& name, const Shape& shape, const T* data);
  template <typename T>
  void Write(const std::string& name, const std::vector<T>& data) {
    Write<T>(name, {static_cast<int64_t>(data.size())}, data.data());
  }
  void WriteStrings(const std::string& name, const std::vector<std::string>& values);
  void WriteAttribute(const std::string& name, int64_t value, const std::string& object = "/");
  void WriteAttribute(const std::string& name, double value, const std::string& object = "/");
  void WriteAttribute(const std::string& name, const std::string& value,
                      const std::string& object = "/");
  void WriteAttribute(const std::string& name, const char* value, const std::string& object = "/") {
    WriteAttribute(name, std::string(value), object);
  }
  void WriteAttribute(const std::string& name, int value, const std::string& object = "/") {
    WriteAttribute(name, static_cast<int64_t>(value), object);
  }

 private:
  // Opens a scalar attribute whose type class is `class_a` or `class_b`;
  // throws InputError naming the file, the attribute and `expected`.
  Handle OpenScalarAttribute(const std::string& name, const std::string& object,
                             H5T_class_t class_a, H5T_class_t class_b, const char* expected,
                             Handle* type) const;
  File(std::string path, Handle file, bool writable)
      : path_(std::move(path)), file_(std::move(file)), writable_(writable) {}

  // "dataset 'x' in 'file'" prefix for messages.
  std::string Where(const std::string& name) const;
  Handle OpenDataset(const std::string& name) const;
  // Checks dtype class/size/sign and shape; returns the number of elements.
  int64_t CheckDataset(hid_t dataset, const std::string& name, H5T_class_t cls, size_t size,
                       bool is_signed, const char* type_name, const Shape& expected,
                       std::vector<int64_t>* shape) const;
  void ReadRaw(hid_t dataset, const std::string& name, hid_t mem_type, void* out) const;
  // Rows [begin, begin + count) of `dataset` of shape `shape`.
  void ReadRowsRaw(hid_t dataset, const std::string& name, const std::vector<int64_t>& shape,
                   int64_t begin, int64_t count, hid_t mem_type, void* out) const;
  void WriteRaw(const std::string& name, const Shape& shape, hid_t mem_type, const void* data);
  Handle OpenObject(const std::string& object) const;

  std::string path_;
  Handle file_;
  bool writable_ = false;
};

// Throws InputError if any value is NaN or inf.
void CheckFinite(const float* data, int64_t n, const std::string& where);
void CheckFinite(const double* data, int64_t n, const std::string& where);

// ---------------------------------------------------------------- templates

template <typename T>
void File::ReadInto(const std::string& name, const Shape& expected, T* out, int64_t num_elements,
                    Finite finite) const {
  using Traits = TypeTraits<T>;
  Handle dataset = OpenDataset(name);
  const int64_t n = CheckDataset(dataset.get(), name, Traits::kClass, sizeof(T), Traits::kSigned,
                                 Traits::kName, expected, nullptr);
  if (n != num_elements) {
    throw InputError(Where(name) + " has " + std::to_string(n) + " elements, expected " +
                     std::to_string(num_elements));
  }
  if (n > 0) ReadRaw(dataset.get(), name, Traits::Native(), out);
  if constexpr (std::is_floating_point_v<T>) {
    if (finite == Finite::kRequired) CheckFinite(out, n, Where(name));
  }
}

template <typename T>
void File::ReadRowsInto(const std::string& name, const Shape& expected, int64_t begin,
                        int64_t count, T* out, Finite finite) const {
  using Traits = TypeTraits<T>;
  Handle dataset = OpenDataset(name);
  std::vector<int64_t> shape;
  CheckDataset(dataset.get(), name, Traits::kClass, sizeof(T), Traits::kSigned, Traits::kName,
               expected, &shape);
  ReadRowsRaw(dataset.get(), name, shape, begin, count, Traits::Native(), out);
  if constexpr (std::is_floating_point_v<T>) {
    if (finite == Finite::kRequired) {
      int64_t row_size = 1;
      for (size_t d = 1; d < shape.size(); ++d) row_size *= shape[d];
      CheckFinite(out, count * row_size, Where(name));
    }
  }
}

template <typename T>
std::vector<T> File::Read(const std::string& name, const Shape& expected,
                          std::vector<int64_t>* shape, Finite finite) const {
  using Traits = TypeTraits<T>;
  Handle dataset = OpenDataset(name);
  std::vector<int64_t> actual;
  const int64_t n = CheckDataset(dataset.get(), name, Traits::kClass, sizeof(T), Traits::kSigned,
                                 Traits::kName, expected, &actual);
  std::vector<T> data(static_cast<size_t>(n));
  if (n > 0) ReadRaw(dataset.get(), name, Traits::Native(), data.data());
  if constexpr (std::is_floating_point_v<T>) {
    if (finite == Finite::kRequired) CheckFinite(data.data(), n, Where(name));
  }
  if (shape != nullptr) *shape = actual;
  return data;
}

template <typename T>
void File::Write(const std::string& name, const Shape& shape, const T* data) {
  WriteRaw(name, shape, TypeTraits<T>::Native(), data);
}

}  // namespace h5
}  // namespace hybridmap
