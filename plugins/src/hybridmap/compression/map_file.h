// The compressed localization map, `map.h5` (layout: schemas/map_h5.md).
//
// Byte accounting. The map's size on disk is
//   fixed_bytes + sum(full point costs) + sum(compressed point costs)
// where the point costs come from the layout (MapPointCosts: every point
// dataset is contiguous and uncompressed, its integer widths are fixed by the
// counts known before selection, so each point adds exactly its raw bytes)
// and fixed_bytes is everything else (image table, attributes, HDF5
// metadata), measured by writing the same map without points
// (MeasureFixedMapBytes). The file is written without HDF5's metadata and
// small-data aggregation blocks (io/hdf5_small.h), so its size is exactly the
// sum of its parts and equals `bytes_used` (the tests check it);
// kHdf5AllocationSlack, a reserve added to the measured fixed bytes, is 0. The uncompressed
// reference map stores every scene point as a full point; a fractional budget is a fraction of its
// size.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "hybridmap/compression/compression.h"
#include "hybridmap/scene/scene.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

// 4: positions on a 16-bit grid (attribute position_grid) or float32.
// 3: the image table without the database cameras, poses as float32.
// ReadMap also reads versions 3 (float32 positions) and 2 (float64 poses, a
// camera table it ignores).
constexpr int64_t kMapFormatVersion = 4;
constexpr int64_t kOldestReadableMapFormatVersion = 2;

// Reserve on top of the measured fixed bytes: 0, because with the writer's
// settings (no aggregation blocks, widths fixed before selection) the file
// size is exactly fixed + point bytes. Raise it if an HDF5 version ever
// places objects differently (compression_test checks size == bytes_used).
constexpr int64_t kHdf5AllocationSlack = 0;

// Stored positions of a grid map: origin + step * q per axis, q the uint16
// of full/xyz and compressed/xyz (root attribute position_grid).
struct PositionGrid {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d step = Eigen::Vector3d::Ones();  // > 0 per axis
  static constexpr int kLevels = 65536;            // uint16

  // The grid point nearest `xyz`, in [0, kLevels) per axis; throws
  // std::invalid_argument outside the grid.
  Eigen::Vector3i Quantize(const Eigen::Vector3d& xyz) const;
  Eigen::Vector3d Position(const Eigen::Vector3i& q) const {
    return origin + step.cwiseProduct(q.cast<double>());
  }
  // The grid position nearest `xyz` (what a map stores).
  Eigen::Vector3d Round(const Eigen::Vector3d& xyz) const { return Position(Quantize(xyz)); }
  // Worst rounding of a position: half the step's diagonal.
  double MaxRounding() const { return 0.5 * step.norm(); }
};

// Integer widths (bytes) of map.h5 (format_version 2-4), the smallest unsigned
// type holding the largest possible value, chosen per file from counts known
// before the selection: word ids from vocabulary_num_words, image references
// from num_images, point ids from scene_num_points (0 when the map is not
// linked to a scene); positions 2 bytes an axis on a grid, 4 as float32.
struct MapLayout {
  int word_bytes = 4;         // full/word, compressed/word: max num_words - 1
  int image_bytes = 4;        // full/image_index: max num_images - 1
  int image_count_bytes = 4;  // full/num_images: max num_images
  int point_id_bytes = 4;     // */point_id: max scene_num_points - 1; 0 = none
  int position_bytes = 4;     // per axis of */xyz: 2 (uint16 grid) or 4 (float32)
};
MapLayout ChooseMapLayout(int64_t num_words, int64_t num_images, int64_t scene_num_points,
                          bool position_grid);

// Per-point bytes of map.h5 for a layout: a full point stores full/xyz (3
// positions) + full/descriptor (128 x uint8) + full/word + full/num_images +
// full/point_id, plus one full/image_index entry per observing image; a
// compressed point stores compressed/xyz + compressed/word +
// compressed/point_id. With 6K words, <= 255 images, <= 65,536 scene points
// and grid positions: 139 + 1 per image, and 10 (float32 positions: 145 and
// 16).
PointCosts MapPointCosts(const MapLayout& layout);
// The costs for a compression problem (its words, images and points) with
// grid or float32 positions.
PointCosts MapPointCosts(const CompressionProblem& problem, bool position_grid);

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
  // Points of scene.h5 (point ids are rows in [0, scene_num_points)); 0 for
  // a map not linked to a scene (hand-made maps in tests: no point ids).
  int64_t scene_num_points = 0;
};

// The image table of a map: scene.h5's images, row for row (full/image_index
// refers to these rows), without their cameras: localization reads only the
// rows; names and poses serve the map's top-down view and the service.
struct MapImages {
  std::vector<std::string> name;
  RowMatrix<double, 4> qvec;      // cam_from_world rotation (w, x, y, z), float32 on disk
  RowMatrix<double, 3> tvec;      // cam_from_world translation, float32 on disk
  std::vector<int64_t> image_id;  // COLMAP image id
  int64_t size() const { return static_cast<int64_t>(name.size()); }
};

// The image table of a scene as a map stores it (poses rounded to float32,
// so that a map in memory equals its file).
MapImages MapImagesOf(const SceneImages& images);

struct HybridMap {
  // Full points: position, mean descriptor, word, observing images (CSR).
  // Positions are stored on `position_grid` when it is set, as float32
  // otherwise: BuildMap rounds them the same way before writing, so that a
  // map in memory equals its file.
  RowMatrix<double, 3> full_xyz;
  DescriptorMatrix full_descriptor;
  std::vector<int32_t> full_word;
  std::vector<int64_t> full_image_offsets = {0};  // [F + 1]
  std::vector<int32_t> full_image_index;          // rows of images
  // Compressed points: position and word.
  RowMatrix<double, 3> compressed_xyz;
  std::vector<int32_t> compressed_word;
  // Row of each point in scene.h5 ([F] / [C]); empty when
  // attributes.scene_num_points is 0.
  std::vector<int64_t> full_point_id;
  std::vector<int64_t> compressed_point_id;

  MapImages images;

  // Set: positions stored as uint16 on this grid; empty: as float32.
  std::optional<PositionGrid> position_grid;

  MapAttributes attributes;

  int64_t NumFullPoints() const { return full_xyz.rows(); }
  int64_t NumCompressedPoints() const { return compressed_xyz.rows(); }
};

// Writes `map` to `path` atomically (a temporary sibling, renamed on
// success; nothing is left at `path` on failure). Throws OutputError.
void WriteMap(const HybridMap& map, const std::string& path);

// Reads and validates a map (format_version, dtypes, shapes, CSR offsets,
// indices in range). Integer datasets may have any of the widths the layout
// allows (uint8/16/32). Throws InputError naming the file and the field; an
// old file (format_version 1) names the file and both versions; version 2
// is read too (its camera table is skipped).
HybridMap ReadMap(const std::string& path);

// Bytes on disk of `map` written without its points (point datasets empty,
// same layout and attributes), plus kHdf5AllocationSlack: the part of the
// size that does not depend on the selection. Writes a temporary file in
// `scratch_dir`, measures and removes it.
int64_t MeasureFixedMapBytes(const HybridMap& map, const std::string& scratch_dir);

// Content checksum of a file ("fnv1a64:<16 hex digits>" over all its bytes).
// Throws InputError if the file cannot be read.
std::string FileChecksum(const std::string& path);

}  // namespace hybridmap
