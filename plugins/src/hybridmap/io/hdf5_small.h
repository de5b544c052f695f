// HDF5 files whose every byte is accounted for (map.h5, vocabulary.h5):
// helpers on top of io/hdf5.h for writers that want the smallest file.
//
// CreateSmallFile opens a file with
//  - the latest file format (H5Pset_libver_bounds latest/latest: version 2
//    object headers with compact links and attributes, no symbol-table B-tree
//    or local heap per group),
//  - no metadata or small-raw-data aggregation blocks (each object takes
//    exactly its bytes, so the size is the sum of the parts),
//  - no object modification times (also makes files reproducible),
//  - compact attribute and link storage up to kMaxCompact entries (no fractal
//    heap / B-tree for the root group's attributes).
// Strings are fixed-length (null-terminated, the longest value + 1 bytes): variable-length
// strings live in a global heap whose collections take at least 4 KiB.
// Integer datasets are written with the smallest unsigned type that holds
// their largest possible value (SmallestUnsigned), and read back by
// ReadUnsigned, which accepts any of the allowed widths.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/io/hdf5.h"

namespace hybridmap {
namespace h5 {

constexpr unsigned kMaxCompact = 256;

// Creates (truncates) `path` with the properties above; the root group's
// header is sized for `root_links` links of up to `root_name_length`
// characters (0: HDF5's default). Throws OutputError.
Handle CreateSmallFile(const std::string& path, unsigned root_links = 0,
                       unsigned root_name_length = 0);
// Creates group `name` (parents must exist) with a header sized for
// `num_links` links of up to `max_name_length` characters, so that it needs
// no continuation chunks. Throws OutputError.
void CreateSmallGroup(hid_t file, const std::string& path, const std::string& name,
                      unsigned num_links, unsigned max_name_length);

// Native unsigned type of 1, 2, 4 or 8 bytes, the smallest that holds
// `max_value` (H5T_NATIVE_UINT8 ... UINT64; not to be closed).
hid_t SmallestUnsigned(uint64_t max_value);
// Its width in bytes (1, 2, 4 or 8).
int SmallestUnsignedBytes(uint64_t max_value);
// "uint8", "uint16", "uint32", "uint64".
std::string UnsignedName(int bytes);

// Writes a contiguous dataset of `file_type` from memory of `mem_type`
// (HDF5 converts; the caller guarantees the values fit), creating groups.
// `path` is only for messages. Throws OutputError.
void WriteSmallDataset(hid_t file, const std::string& path, const std::string& name,
                       const Shape& shape, hid_t file_type, hid_t mem_type, const void* data);
template <typename T>
void WriteSmallDataset(hid_t file, const std::string& path, const std::string& name,
                       const Shape& shape, hid_t file_type, const T* data) {
  WriteSmallDataset(file, path, name, shape, file_type, TypeTraits<T>::Native(), data);
}
// 1-D dataset of fixed-length (null-terminated) strings; the bytes are kept as
// given (UTF-8 names survive), the character set is labelled ASCII.
void WriteFixedStrings(hid_t file, const std::string& path, const std::string& name,
                       const std::vector<std::string>& values);

// Root (or `object`) attributes: int64, float64, fixed-length string.
void WriteSmallAttribute(hid_t file, const std::string& path, const std::string& name,
                         int64_t value, const std::string& object = "/");
void WriteSmallAttribute(hid_t file, const std::string& path, const std::string& name, double value,
                         const std::string& object = "/");
void WriteSmallAttribute(hid_t file, const std::string& path, const std::string& name,
                         const std::string& value, const std::string& object = "/");

// Reads an unsigned integer dataset of one of `allowed_bytes` widths (e.g.
// {1, 2, 4}) and shape `expected` into T (which must hold every value of
// the widest allowed type). Throws InputError naming the file, the dataset,
// its dtype and the allowed ones. `bytes` receives the width found.
template <typename T>
std::vector<T> ReadUnsigned(const File& file, const std::string& name, const Shape& expected,
                            const std::vector<int>& allowed_bytes,
                            std::vector<int64_t>* shape = nullptr, int* bytes = nullptr);

// Checks the root format_version: `expected`, or from `oldest` on when a
// reader also reads older versions (oldest < 0: `expected` only). Returns the
// version found; throws InputError naming the file, the version found, the
// version expected and `hint` (what to do about it).
int64_t RequireFormatVersion(const File& file, int64_t expected, const std::string& what,
                             const std::string& hint, int64_t oldest = -1);

}  // namespace h5
}  // namespace hybridmap
