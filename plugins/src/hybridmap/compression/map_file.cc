#include "hybridmap/compression/map_file.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

int64_t Size(size_t n) { return static_cast<int64_t>(n); }

void WriteMapContents(const HybridMap& map, h5::File* file) {
  const MapAttributes& a = map.attributes;
  const CompressionOptions& o = a.options;
  file->WriteAttribute("format_version", kMapFormatVersion);
  file->WriteAttribute("method", CompressionMethodName(o.method));
  file->WriteAttribute("budget", o.budget);
  file->WriteAttribute("cells_per_image", int64_t{o.cells_per_image});
  file->WriteAttribute("K", int64_t{o.K});
  file->WriteAttribute("beta", int64_t{o.beta});
  file->WriteAttribute("full_share", o.full_share);
  file->WriteAttribute("kcd_distance", o.kcd_distance);
  file->WriteAttribute("seed", static_cast<int64_t>(o.seed));
  file->WriteAttribute("budget_bytes", a.budget_bytes);
  file->WriteAttribute("uncompressed_bytes", a.uncompressed_bytes);
  file->WriteAttribute("fixed_bytes", a.fixed_bytes);
  file->WriteAttribute("full_bytes", a.full_bytes);
  file->WriteAttribute("compressed_bytes", a.compressed_bytes);
  file->WriteAttribute("bytes_used", a.bytes_used);
  file->WriteAttribute("num_full_points", map.NumFullPoints());
  file->WriteAttribute("num_compressed_points", map.NumCompressedPoints());
  file->WriteAttribute("num_images", map.images.size());
  file->WriteAttribute("scene", a.scene_name);
  file->WriteAttribute("scene_checksum", a.scene_checksum);
  file->WriteAttribute("descriptors_checksum", a.descriptors_checksum);
  file->WriteAttribute("words_checksum", a.words_checksum);
  file->WriteAttribute("vocabulary_path", a.vocabulary_path);
  file->WriteAttribute("vocabulary_checksum", a.vocabulary_checksum);
  file->WriteAttribute("vocabulary_id", a.vocabulary_id);
  file->WriteAttribute("vocabulary_num_words", a.vocabulary_num_words);
  file->WriteAttribute("vocabulary_bytes", a.vocabulary_bytes);

  const int64_t num_full = map.NumFullPoints();
  file->Write<double>("full/xyz", {num_full, 3}, map.full_xyz.data());
  file->Write<uint8_t>("full/descriptor", {num_full, kDescriptorDim}, map.full_descriptor.data());
  file->Write("full/word", map.full_word);
  file->Write("full/image_offsets", map.full_image_offsets);
  file->Write("full/image_index", map.full_image_index);
  const int64_t num_compressed = map.NumCompressedPoints();
  file->Write<double>("compressed/xyz", {num_compressed, 3}, map.compressed_xyz.data());
  file->Write("compressed/word", map.compressed_word);

  const SceneCameras& c = map.cameras;
  const SceneImages& i = map.images;
  file->WriteStrings("cameras/model", c.model);
  file->Write("cameras/width", c.width);
  file->Write("cameras/height", c.height);
  file->Write<double>("cameras/params", {c.size(), kMaxCameraParams}, c.params.data());
  file->Write("cameras/num_params", c.num_params);
  file->WriteStrings("images/name", i.name);
  file->Write("images/camera_index", i.camera_index);
  file->Write<double>("images/qvec", {i.size(), 4}, i.qvec.data());
  file->Write<double>("images/tvec", {i.size(), 3}, i.tvec.data());
  file->Write("images/image_id", i.image_id);
}

void CheckMapShapes(const HybridMap& map) {
  const auto fail = [](const std::string& what) {
    throw std::invalid_argument("HybridMap: " + what);
  };
  const int64_t f = map.NumFullPoints();
  if (map.full_descriptor.rows() != f) fail("full_descriptor rows != full points");
  if (Size(map.full_word.size()) != f) fail("full_word size != full points");
  if (Size(map.full_image_offsets.size()) != f + 1 ||
      map.full_image_offsets.back() != Size(map.full_image_index.size())) {
    fail("full_image_offsets must have F + 1 entries ending at the image list size");
  }
  if (Size(map.compressed_word.size()) != map.NumCompressedPoints()) {
    fail("compressed_word size != compressed points");
  }
  const SceneCameras& c = map.cameras;
  const SceneImages& i = map.images;
  if (Size(c.width.size()) != c.size() || Size(c.height.size()) != c.size() ||
      c.params.rows() != c.size() || Size(c.num_params.size()) != c.size()) {
    fail("camera table columns differ in length");
  }
  if (Size(i.camera_index.size()) != i.size() || i.qvec.rows() != i.size() ||
      i.tvec.rows() != i.size() || Size(i.image_id.size()) != i.size()) {
    fail("image table columns differ in length");
  }
}

template <int C, typename T>
RowMatrix<T, C> ToMatrix(std::vector<T> flat) {
  return Eigen::Map<RowMatrix<T, C>>(flat.data(), static_cast<int64_t>(flat.size()) / C, C);
}

}  // namespace

PointCosts MapPointCosts() {
  PointCosts costs;
  costs.full_point_bytes = 3 * sizeof(double) + kDescriptorDim + sizeof(int32_t) + sizeof(int64_t);
  costs.image_ref_bytes = sizeof(int32_t);
  costs.compressed_point_bytes = 3 * sizeof(double) + sizeof(int32_t);
  return costs;
}

void WriteMap(const HybridMap& map, const std::string& path) {
  CheckMapShapes(map);
  AtomicOutput out(path);
  {
    h5::File file = h5::File::Create(out.temp_path());
    WriteMapContents(map, &file);
    file.Close();
  }
  out.Commit();
}

int64_t MeasureFixedMapBytes(const HybridMap& map, const std::string& scratch_dir) {
  HybridMap empty;
  empty.full_xyz.resize(0, 3);
  empty.full_descriptor.resize(0, kDescriptorDim);
  empty.compressed_xyz.resize(0, 3);
  empty.cameras = map.cameras;
  empty.images = map.images;
  empty.attributes = map.attributes;
  CheckMapShapes(empty);
  namespace fs = std::filesystem;
  const fs::path tmp = fs::path(scratch_dir.empty() ? "." : scratch_dir) /
                       (".map_fixed_bytes." + std::to_string(::getpid()) + ".h5.tmp");
  try {
    {
      h5::File file = h5::File::Create(tmp.string());
      WriteMapContents(empty, &file);
      file.Close();
    }
    const int64_t size = static_cast<int64_t>(fs::file_size(tmp));
    fs::remove(tmp);
    return size + kHdf5AllocationSlack;
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

HybridMap ReadMap(const std::string& path) {
  h5::File file = h5::File::Open(path);
  file.RequireFormatVersion(kMapFormatVersion);
  const auto fail = [&](const std::string& what) {
    throw InputError("map file '" + path + "': " + what);
  };
  HybridMap map;
  MapAttributes& a = map.attributes;
  CompressionOptions& o = a.options;
  try {
    o.method = CompressionMethodFromName(file.ReadStringAttribute("method"));
  } catch (const std::invalid_argument& e) {
    fail(std::string("attribute ") + e.what());
  }
  o.budget = file.ReadDoubleAttribute("budget");
  o.cells_per_image = static_cast<int>(file.ReadIntAttribute("cells_per_image"));
  o.K = static_cast<int>(file.ReadIntAttribute("K"));
  o.beta = static_cast<int>(file.ReadIntAttribute("beta"));
  o.full_share = file.ReadDoubleAttribute("full_share");
  o.kcd_distance = file.ReadDoubleAttribute("kcd_distance");
  o.seed = static_cast<uint64_t>(file.ReadIntAttribute("seed"));
  a.budget_bytes = file.ReadIntAttribute("budget_bytes");
  a.uncompressed_bytes = file.ReadIntAttribute("uncompressed_bytes");
  a.fixed_bytes = file.ReadIntAttribute("fixed_bytes");
  a.full_bytes = file.ReadIntAttribute("full_bytes");
  a.compressed_bytes = file.ReadIntAttribute("compressed_bytes");
  a.bytes_used = file.ReadIntAttribute("bytes_used");
  a.scene_name = file.ReadStringAttribute("scene");
  a.scene_checksum = file.ReadStringAttribute("scene_checksum");
  a.descriptors_checksum = file.ReadStringAttribute("descriptors_checksum");
  a.words_checksum = file.ReadStringAttribute("words_checksum");
  a.vocabulary_path = file.ReadStringAttribute("vocabulary_path");
  a.vocabulary_checksum = file.ReadStringAttribute("vocabulary_checksum");
  a.vocabulary_id = file.ReadStringAttribute("vocabulary_id");
  a.vocabulary_num_words = file.ReadIntAttribute("vocabulary_num_words");
  a.vocabulary_bytes = file.ReadIntAttribute("vocabulary_bytes");

  map.full_xyz = ToMatrix<3>(file.Read<double>("full/xyz", {h5::kAny, 3}));
  const int64_t f = map.NumFullPoints();
  map.full_descriptor =
      ToMatrix<kDescriptorDim>(file.Read<uint8_t>("full/descriptor", {f, kDescriptorDim}));
  map.full_word = file.Read<int32_t>("full/word", {f});
  map.full_image_offsets = file.Read<int64_t>("full/image_offsets", {f + 1});
  map.full_image_index = file.Read<int32_t>("full/image_index", {h5::kAny});
  map.compressed_xyz = ToMatrix<3>(file.Read<double>("compressed/xyz", {h5::kAny, 3}));
  map.compressed_word = file.Read<int32_t>("compressed/word", {map.NumCompressedPoints()});

  SceneCameras& c = map.cameras;
  c.model = file.ReadStrings("cameras/model");
  const int64_t nc = c.size();
  c.width = file.Read<int32_t>("cameras/width", {nc});
  c.height = file.Read<int32_t>("cameras/height", {nc});
  c.params = ToMatrix<kMaxCameraParams>(file.Read<double>("cameras/params", {nc, kMaxCameraParams},
                                                          nullptr, h5::Finite::kAllowNonFinite));
  c.num_params = file.Read<int32_t>("cameras/num_params", {nc});
  SceneImages& im = map.images;
  im.name = file.ReadStrings("images/name");
  const int64_t ni = im.size();
  im.camera_index = file.Read<int32_t>("images/camera_index", {ni});
  im.qvec = ToMatrix<4>(file.Read<double>("images/qvec", {ni, 4}));
  im.tvec = ToMatrix<3>(file.Read<double>("images/tvec", {ni, 3}));
  im.image_id = file.Read<int64_t>("images/image_id", {ni});

  // Cross-field validation.
  const auto& off = map.full_image_offsets;
  if (off.front() != 0 || off.back() != Size(map.full_image_index.size())) {
    fail("full/image_offsets must start at 0 and end at the length of full/image_index");
  }
  for (int64_t k = 0; k < f; ++k) {
    if (off[k + 1] < off[k]) fail("full/image_offsets decreases at row " + std::to_string(k));
  }
  for (const int32_t image : map.full_image_index) {
    if (image < 0 || image >= ni) {
      fail("full/image_index value " + std::to_string(image) + " is not a row of images/*");
    }
  }
  for (const int32_t camera : im.camera_index) {
    if (camera < 0 || camera >= nc) {
      fail("images/camera_index value " + std::to_string(camera) + " is not a row of cameras/*");
    }
  }
  const auto check_words = [&](const std::vector<int32_t>& words, const char* name) {
    for (const int32_t w : words) {
      if (w < 0 || w >= a.vocabulary_num_words) {
        fail(std::string(name) + " value " + std::to_string(w) +
             " is outside [0, vocabulary_num_words)");
      }
    }
  };
  check_words(map.full_word, "full/word");
  check_words(map.compressed_word, "compressed/word");
  return map;
}

std::string FileChecksum(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError("cannot read '" + path + "' to checksum it");
  uint64_t hash = 0xcbf29ce484222325ull;
  std::vector<char> buffer(1 << 20);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const std::streamsize n = in.gcount();
    for (std::streamsize k = 0; k < n; ++k) {
      hash ^= static_cast<uint8_t>(buffer[k]);
      hash *= 0x100000001b3ull;
    }
  }
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(hash));
  return std::string("fnv1a64:") + hex;
}

}  // namespace hybridmap
