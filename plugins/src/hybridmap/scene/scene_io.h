// Reader/writer for scene.h5 (schemas/scene_h5.md, format_version 1).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/io/hdf5.h"
#include "hybridmap/scene/scene.h"

namespace hybridmap {

constexpr int64_t kSceneFormatVersion = 1;

// Reads and validates a whole scene.h5. With `with_descriptors` false the
// tracks/descriptor dataset is checked (dtype, shape) but not loaded.
// Throws InputError naming the file and the offending dataset.
Scene ReadScene(const std::string& path, bool with_descriptors = true);

// Reads only tracks/offsets and tracks/descriptor (validated), plus the
// scene name: all descriptors at once (SceneDescriptorReader reads them in
// parts).
SceneTracks ReadSceneDescriptors(const std::string& path, std::string* scene_name = nullptr);

// Default read_chunk_rows of the stages that stream observation descriptors
// (average_descriptors, train_vocabulary): 2^19 rows of 128 B, 64 MiB held at
// once. Why: a twentieth of a Dubrovnik-sized scene's 1.2 GB, and a read of
// that size costs no measurable time more than one of the whole dataset.
constexpr int64_t kDefaultReadChunkRows = int64_t{1} << 19;

// tracks/descriptor of a scene.h5 read in ranges of rows, for the stages that
// must not hold all of a large scene's observation descriptors (observations
// of a point are consecutive rows: tracks/offsets). Opening validates what
// ReadSceneDescriptors does (format version, counts, tracks/offsets, the
// descriptor dataset's dtype and shape) and keeps the file open.
class SceneDescriptorReader {
 public:
  // Throws InputError naming the file and the offending dataset.
  explicit SceneDescriptorReader(const std::string& path);

  const std::string& path() const { return file_.path(); }
  // The `scene` attribute; "" when the file has none.
  const std::string& scene_name() const { return scene_name_; }
  int64_t num_points() const { return static_cast<int64_t>(offsets_.size()) - 1; }
  int64_t num_observations() const { return offsets_.back(); }
  // tracks/offsets [P + 1], validated.
  const std::vector<int64_t>& offsets() const { return offsets_; }
  // Observation descriptors [begin, begin + count) into `out`, resized to
  // `count` rows. Throws InputError naming the file (truncated, bad range).
  void Read(int64_t begin, int64_t count, DescriptorMatrix* out) const;

 private:
  h5::File file_;
  std::string scene_name_;
  std::vector<int64_t> offsets_;
};

// Validates `scene` and writes it atomically (temp file + rename).
void WriteScene(const std::string& path, const Scene& scene);

}  // namespace hybridmap
