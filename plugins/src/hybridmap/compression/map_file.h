// The compressed localization map, `map.h5` (layout: schemas/map_h5.md).
//
// Byte accounting. The map's size on disk is
//   fixed_bytes + sum(full point costs) + sum(compressed point costs)
// where the point costs come from the layout (MapPointCosts: every point
// dataset is contiguous and uncompressed, so each point adds exactly its raw
// bytes) and fixed_bytes is everything else (image table, attributes, HDF5
// metadata), measured by writing the same map without points
// (MeasureFixedMapBytes). HDF5 places small raw data in 2 KiB aggregation
// blocks, so the size is linear in the points only up to a few KiB; the
// fixed bytes therefore include a reserve of kHdf5AllocationSlack, which
// makes `bytes_used` an upper bound of the size on disk: the file is at most
// bytes_used and at least bytes_used - 2 * kHdf5AllocationSlack. The
// uncompressed reference map
// stores every scene point as a full point; the budget is a fraction of its
// size.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/compression/compression.h"
#include "hybridmap/scene/scene.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

constexpr int64_t kMapFormatVersion = 1;

// Reserve for HDF5's small-data and metadata aggregation blocks (2 x 2 KiB).
constexpr int64_t kHdf5AllocationSlack = 4096;

// Per-point bytes of map.h5 (format_version 1): a full point stores
// full/xyz (3 x float64) + full/descriptor (128 x uint8) + full/word (int32)
// + one full/image_offsets entry (int64) = 164 bytes, plus one
// full/image_index entry (int32, 4 bytes) per observing image; a compressed
// point stores compressed/xyz (3 x float64) + compressed/word (int32) = 28.
PointCosts MapPointCosts();

// Provenance and accounting, stored as root attributes.
struct MapAttributes {
  CompressionOptions options;
  int64_t budget_bytes = 0;        // floor(budget * uncompressed_bytes)
  int64_t uncompressed_bytes = 0;  // this map with every point full
  int64_t fixed_bytes = 0;         // map without points
  int64_t full_bytes = 0;          // raw bytes of the full points
  int64_t compressed_bytes = 0;    // raw bytes of the compressed points
  int64_t bytes_used = 0;          // fixed + full + compressed
  std::string scene_name;
  std::string scene_checksum;        // FileChecksum of scene.h5
  std::string descriptors_checksum;  // FileChecksum of descriptors.h5
  std::string words_checksum;        // FileChecksum of words.h5
  std::string vocabulary_path;       // as given to compress
  std::string vocabulary_checksum;   // FileChecksum of vocabulary.h5
  std::string vocabulary_id;         // VocabularyId of its centres
  int64_t vocabulary_num_words = 0;
  int64_t vocabulary_bytes = 0;  // size of vocabulary.h5, not in budget
};

struct HybridMap {
  // Full points: position, mean descriptor, word, observing images (CSR).
  RowMatrix<double, 3> full_xyz;
  DescriptorMatrix full_descriptor;
  std::vector<int32_t> full_word;
  std::vector<int64_t> full_image_offsets = {0};  // [F + 1]
  std::vector<int32_t> full_image_index;          // rows of images
  // Compressed points: position and word.
  RowMatrix<double, 3> compressed_xyz;
  std::vector<int32_t> compressed_word;

  // Image table, copied from scene.h5 (same datasets and meaning).
  SceneCameras cameras;
  SceneImages images;

  MapAttributes attributes;

  int64_t NumFullPoints() const { return full_xyz.rows(); }
  int64_t NumCompressedPoints() const { return compressed_xyz.rows(); }
};

// Writes `map` to `path` atomically (a temporary sibling, renamed on
// success; nothing is left at `path` on failure). Throws OutputError.
void WriteMap(const HybridMap& map, const std::string& path);

// Reads and validates a map (format_version, dtypes, shapes, CSR offsets,
// indices in range). Throws InputError naming the file and the field.
HybridMap ReadMap(const std::string& path);

// Bytes on disk of `map` written without its points (point datasets empty),
// plus kHdf5AllocationSlack: the part of the size that does not depend on
// the selection. Writes a temporary file in `scratch_dir`, measures and
// removes it.
int64_t MeasureFixedMapBytes(const HybridMap& map, const std::string& scratch_dir);

// Content checksum of a file ("fnv1a64:<16 hex digits>" over all its bytes).
// Throws InputError if the file cannot be read.
std::string FileChecksum(const std::string& path);

}  // namespace hybridmap
