#include "hybridmap/compression/map_file.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"
#include "hybridmap/io/hdf5_small.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

int64_t Size(size_t n) { return static_cast<int64_t>(n); }

// Shortest decimal text that reads back as exactly `value`.
std::string ExactDouble(double value) {
  for (int precision = 1; precision <= 17; ++precision) {
    std::ostringstream s;
    s.precision(precision);
    s << value;
    if (std::stod(s.str()) == value) return s.str();
  }
  return std::to_string(value);
}

// "key=value key=value ..." (values without blanks): several small
// attributes packed into one string attribute (each attribute costs ~45
// bytes of header on its own).
std::string PackPairs(const std::vector<std::pair<std::string, std::string>>& pairs) {
  std::string out;
  for (const auto& [key, value] : pairs) out += (out.empty() ? "" : " ") + key + "=" + value;
  return out;
}

std::map<std::string, std::string> UnpackPairs(const std::string& text) {
  std::map<std::string, std::string> pairs;
  std::istringstream in(text);
  std::string item;
  while (in >> item) {
    const size_t eq = item.find('=');
    if (eq == std::string::npos) continue;
    pairs[item.substr(0, eq)] = item.substr(eq + 1);
  }
  return pairs;
}

// Largest value an unsigned dataset must hold: n - 1 for indices into n rows.
uint64_t MaxIndex(int64_t n) { return n > 0 ? static_cast<uint64_t>(n - 1) : 0; }

// Attribute position_grid: "origin=x,y,z step=x,y,z" (shortest exact decimals).
std::string PositionGridText(const PositionGrid& grid) {
  const auto vector = [](const Eigen::Vector3d& v) {
    return ExactDouble(v.x()) + "," + ExactDouble(v.y()) + "," + ExactDouble(v.z());
  };
  return PackPairs({{"origin", vector(grid.origin)}, {"step", vector(grid.step)}});
}

PositionGrid ParsePositionGrid(const std::string& text, const std::string& path) {
  const auto fail = [&]() -> PositionGrid {
    throw InputError("map file '" + path + "': attribute position_grid is '" + text +
                     "', expected origin=x,y,z step=x,y,z with finite values and steps > 0");
  };
  const std::map<std::string, std::string> pairs = UnpackPairs(text);
  const auto vector = [&](const char* key, Eigen::Vector3d* out) {
    const auto it = pairs.find(key);
    if (it == pairs.end()) return false;
    std::istringstream in(it->second);
    std::string item;
    for (int axis = 0; axis < 3; ++axis) {
      if (!std::getline(in, item, ',')) return false;
      size_t used = 0;
      try {
        (*out)[axis] = std::stod(item, &used);
      } catch (const std::exception&) {
        return false;
      }
      if (used != item.size() || !std::isfinite((*out)[axis])) return false;
    }
    return !std::getline(in, item, ',');
  };
  PositionGrid grid;
  if (!vector("origin", &grid.origin) || !vector("step", &grid.step) ||
      !(grid.step.array() > 0).all()) {
    return fail();
  }
  return grid;
}

// [N, 3] positions: uint16 grid coordinates with a grid, float32 without.
void WritePositions(hid_t file, const std::string& path, const std::string& name,
                    const RowMatrix<double, 3>& xyz, const std::optional<PositionGrid>& grid) {
  const int64_t n = xyz.rows();
  if (!grid) {
    h5::WriteSmallDataset<double>(file, path, name, {n, 3}, H5T_IEEE_F32LE, xyz.data());
    return;
  }
  std::vector<int32_t> q(static_cast<size_t>(3 * n));
  for (int64_t k = 0; k < n; ++k) {
    Eigen::Map<Eigen::Vector3i>(q.data() + 3 * k) = grid->Quantize(xyz.row(k).transpose());
  }
  h5::WriteSmallDataset<int32_t>(file, path, name, {n, 3},
                                 h5::SmallestUnsigned(PositionGrid::kLevels - 1), q.data());
}

void WriteMapContents(const HybridMap& map, hid_t file, const std::string& path) {
  using h5::WriteSmallAttribute;
  using h5::WriteSmallDataset;
  const MapAttributes& a = map.attributes;
  const CompressionOptions& o = a.options;
  const auto attr = [&](const char* name, const auto& value) {
    WriteSmallAttribute(file, path, name, value);
  };
  attr("format_version", kMapFormatVersion);
  attr("method", CompressionMethodName(o.method));
  // Fraction requested, or for a size the fraction it amounts to.
  const double fraction =
      o.budget_size_bytes > 0 && a.uncompressed_bytes > 0
          ? static_cast<double>(o.budget_size_bytes) / static_cast<double>(a.uncompressed_bytes)
          : o.budget;
  attr("budget", fraction);
  attr("compression", PackPairs({{"budget", o.BudgetText()},
                                 {"cells_per_image", std::to_string(o.cells_per_image)},
                                 {"min_cell_points", std::to_string(o.min_cell_points)},
                                 {"K", std::to_string(o.K)},
                                 {"budget_cover", o.budget_cover ? "1" : "0"},
                                 {"beta", std::to_string(o.beta)},
                                 {"full_share", ExactDouble(o.full_share)},
                                 {"compressed_order", CompressedOrderName(o.compressed_order)},
                                 {"kcd_distance", ExactDouble(o.kcd_distance)},
                                 {"position_tolerance", ExactDouble(o.position_tolerance)},
                                 {"seed", std::to_string(o.seed)}}));
  attr("budget_bytes", a.budget_bytes);
  attr("uncompressed_bytes", a.uncompressed_bytes);
  attr("fixed_bytes", a.fixed_bytes);
  attr("full_bytes", a.full_bytes);
  attr("compressed_bytes", a.compressed_bytes);
  attr("bytes_used", a.bytes_used);
  attr("num_full_points", map.NumFullPoints());
  attr("num_compressed_points", map.NumCompressedPoints());
  attr("num_images", map.images.size());
  attr("scene_num_points", a.scene_num_points);
  attr("scene", a.scene_name);
  attr("checksums", PackPairs({{"scene", a.scene_checksum},
                               {"descriptors", a.descriptors_checksum},
                               {"words", a.words_checksum},
                               {"vocabulary", a.vocabulary_checksum}}));
  attr("vocabulary_path", a.vocabulary_path);
  attr("vocabulary_id", a.vocabulary_id);
  attr("vocabulary_num_words", a.vocabulary_num_words);
  attr("vocabulary_bytes", a.vocabulary_bytes);
  if (map.position_grid) attr("position_grid", PositionGridText(*map.position_grid));

  // Groups sized for their links (no continuation chunks).
  h5::CreateSmallGroup(file, path, "full", 6, 11);
  h5::CreateSmallGroup(file, path, "compressed", 3, 8);
  h5::CreateSmallGroup(file, path, "images", 4, 8);
  const MapLayout layout = ChooseMapLayout(a.vocabulary_num_words, map.images.size(),
                                           a.scene_num_points, map.position_grid.has_value());
  const hid_t word_type = h5::SmallestUnsigned(MaxIndex(a.vocabulary_num_words));
  const hid_t image_type = h5::SmallestUnsigned(MaxIndex(map.images.size()));
  const hid_t count_type =
      h5::SmallestUnsigned(static_cast<uint64_t>(std::max<int64_t>(map.images.size(), 0)));
  const hid_t point_type = h5::SmallestUnsigned(MaxIndex(a.scene_num_points));
  const int64_t num_full = map.NumFullPoints();
  const int64_t num_ids = layout.point_id_bytes > 0 ? num_full : 0;
  WritePositions(file, path, "full/xyz", map.full_xyz, map.position_grid);
  WriteSmallDataset<uint8_t>(file, path, "full/descriptor", {num_full, kDescriptorDim},
                             H5T_NATIVE_UINT8, map.full_descriptor.data());
  WriteSmallDataset<int32_t>(file, path, "full/word", {num_full}, word_type, map.full_word.data());
  std::vector<int64_t> counts(static_cast<size_t>(num_full));
  for (int64_t k = 0; k < num_full; ++k) {
    counts[k] = map.full_image_offsets[k + 1] - map.full_image_offsets[k];
  }
  WriteSmallDataset<int64_t>(file, path, "full/num_images", {num_full}, count_type, counts.data());
  WriteSmallDataset<int32_t>(file, path, "full/image_index", {Size(map.full_image_index.size())},
                             image_type, map.full_image_index.data());
  WriteSmallDataset<int64_t>(file, path, "full/point_id", {num_ids}, point_type,
                             map.full_point_id.data());
  const int64_t num_compressed = map.NumCompressedPoints();
  WritePositions(file, path, "compressed/xyz", map.compressed_xyz, map.position_grid);
  WriteSmallDataset<int32_t>(file, path, "compressed/word", {num_compressed}, word_type,
                             map.compressed_word.data());
  WriteSmallDataset<int64_t>(file, path, "compressed/point_id",
                             {layout.point_id_bytes > 0 ? num_compressed : 0}, point_type,
                             map.compressed_point_id.data());

  const MapImages& i = map.images;
  h5::WriteFixedStrings(file, path, "images/name", i.name);
  WriteSmallDataset<double>(file, path, "images/qvec", {i.size(), 4}, H5T_IEEE_F32LE,
                            i.qvec.data());
  WriteSmallDataset<double>(file, path, "images/tvec", {i.size(), 3}, H5T_IEEE_F32LE,
                            i.tvec.data());
  int64_t max_id = 0;
  for (const int64_t id : i.image_id) max_id = std::max(max_id, id);
  WriteSmallDataset<int64_t>(file, path, "images/image_id", {i.size()},
                             h5::SmallestUnsigned(static_cast<uint64_t>(max_id)),
                             i.image_id.data());
}

void WriteMapFile(const HybridMap& map, const std::string& path) {
  h5::Handle file = h5::CreateSmallFile(path, 3, 10);
  WriteMapContents(map, file.get(), path);
  if (H5Fflush(file.get(), H5F_SCOPE_GLOBAL) < 0 || H5Fclose(file.Release()) < 0) {
    throw OutputError(h5::WithHdf5Detail("cannot write '" + path + "'"));
  }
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
  // Positions outside the grid are refused by WritePositions (Quantize).
  if (map.position_grid &&
      (!(map.position_grid->step.array() > 0).all() || !map.position_grid->origin.allFinite() ||
       !map.position_grid->step.allFinite())) {
    fail("position_grid needs a finite origin and steps > 0");
  }
  const MapImages& i = map.images;
  if (i.qvec.rows() != i.size() || i.tvec.rows() != i.size() ||
      Size(i.image_id.size()) != i.size()) {
    fail("image table columns differ in length");
  }
  // Values must fit the unsigned layout (HDF5 would clamp them silently).
  const MapAttributes& a = map.attributes;
  const auto check_range = [&](const auto& values, int64_t end, const char* what,
                               const char* range) {
    for (const auto v : values) {
      if (v < 0 || v >= end) {
        fail(std::string(what) + " value " + std::to_string(v) + " is outside " + range);
      }
    }
  };
  if (f + map.NumCompressedPoints() > 0) {
    check_range(map.full_word, a.vocabulary_num_words, "full_word", "[0, vocabulary_num_words)");
    check_range(map.compressed_word, a.vocabulary_num_words, "compressed_word",
                "[0, vocabulary_num_words)");
  }
  check_range(map.full_image_index, i.size(), "full_image_index", "[0, num_images)");
  for (int64_t k = 0; k < f; ++k) {
    if (map.full_image_offsets[k + 1] < map.full_image_offsets[k]) {
      fail("full_image_offsets decreases at row " + std::to_string(k));
    }
  }
  for (const int64_t id : i.image_id) {
    if (id < 0) fail("images.image_id must be >= 0, got " + std::to_string(id));
  }
  if (a.scene_num_points < 0) fail("scene_num_points must be >= 0");
  if (a.scene_num_points == 0) {
    if (!map.full_point_id.empty() || !map.compressed_point_id.empty()) {
      fail("point ids given but attributes.scene_num_points is 0");
    }
  } else {
    if (Size(map.full_point_id.size()) != f ||
        Size(map.compressed_point_id.size()) != map.NumCompressedPoints()) {
      fail("full_point_id / compressed_point_id must have one entry per point");
    }
    check_range(map.full_point_id, a.scene_num_points, "full_point_id", "[0, scene_num_points)");
    check_range(map.compressed_point_id, a.scene_num_points, "compressed_point_id",
                "[0, scene_num_points)");
  }
}

template <int C, typename T>
RowMatrix<T, C> ToMatrix(std::vector<T> flat) {
  return Eigen::Map<RowMatrix<T, C>>(flat.data(), static_cast<int64_t>(flat.size()) / C, C);
}

}  // namespace

Eigen::Vector3i PositionGrid::Quantize(const Eigen::Vector3d& xyz) const {
  Eigen::Vector3i q;
  for (int axis = 0; axis < 3; ++axis) {
    const double level = std::round((xyz[axis] - origin[axis]) / step[axis]);
    if (!(level >= 0 && level < kLevels)) {
      throw std::invalid_argument("PositionGrid: position (" + std::to_string(xyz.x()) + ", " +
                                  std::to_string(xyz.y()) + ", " + std::to_string(xyz.z()) +
                                  ") is outside the grid");
    }
    q[axis] = static_cast<int>(level);
  }
  return q;
}

MapLayout ChooseMapLayout(int64_t num_words, int64_t num_images, int64_t scene_num_points,
                          bool position_grid) {
  MapLayout layout;
  layout.position_bytes = position_grid ? 2 : 4;
  layout.word_bytes = h5::SmallestUnsignedBytes(MaxIndex(num_words));
  layout.image_bytes = h5::SmallestUnsignedBytes(MaxIndex(num_images));
  layout.image_count_bytes =
      h5::SmallestUnsignedBytes(static_cast<uint64_t>(std::max<int64_t>(num_images, 0)));
  layout.point_id_bytes =
      scene_num_points > 0 ? h5::SmallestUnsignedBytes(MaxIndex(scene_num_points)) : 0;
  return layout;
}

PointCosts MapPointCosts(const MapLayout& layout) {
  PointCosts costs;
  costs.full_point_bytes = 3 * layout.position_bytes + kDescriptorDim + layout.word_bytes +
                           layout.image_count_bytes + layout.point_id_bytes;
  costs.image_ref_bytes = layout.image_bytes;
  costs.compressed_point_bytes =
      3 * layout.position_bytes + layout.word_bytes + layout.point_id_bytes;
  return costs;
}

PointCosts MapPointCosts(const CompressionProblem& problem, bool position_grid) {
  return MapPointCosts(
      ChooseMapLayout(problem.num_words, problem.NumImages(), problem.NumPoints(), position_grid));
}

MapImages MapImagesOf(const SceneImages& images) {
  MapImages m;
  m.name = images.name;
  m.qvec = images.qvec.cast<float>().cast<double>();
  m.tvec = images.tvec.cast<float>().cast<double>();
  m.image_id = images.image_id;
  return m;
}

void WriteMap(const HybridMap& map, const std::string& path) {
  CheckMapShapes(map);
  AtomicOutput out(path);
  WriteMapFile(map, out.temp_path());
  out.Commit();
}

int64_t MeasureFixedMapBytes(const HybridMap& map, const std::string& scratch_dir) {
  HybridMap empty;
  empty.full_xyz.resize(0, 3);
  empty.full_descriptor.resize(0, kDescriptorDim);
  empty.compressed_xyz.resize(0, 3);
  empty.images = map.images;
  empty.position_grid = map.position_grid;
  empty.attributes = map.attributes;
  CheckMapShapes(empty);
  namespace fs = std::filesystem;
  const fs::path tmp = fs::path(scratch_dir.empty() ? "." : scratch_dir) /
                       (".map_fixed_bytes." + std::to_string(::getpid()) + ".h5.tmp");
  try {
    WriteMapFile(empty, tmp.string());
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
  const int64_t version = h5::RequireFormatVersion(file, kMapFormatVersion, "map file",
                                                   "rebuild it with this version of `compress`",
                                                   kOldestReadableMapFormatVersion);
  const auto fail = [&](const std::string& what) {
    throw InputError("map file '" + path + "': " + what);
  };
  HybridMap map;
  MapAttributes& a = map.attributes;
  CompressionOptions& o = a.options;
  try {
    o.method = CompressionMethodFromName(file.ReadStringAttribute("method"));
    const std::map<std::string, std::string> c =
        UnpackPairs(file.ReadStringAttribute("compression"));
    const auto get = [&](const std::string& key) {
      const auto it = c.find(key);
      if (it == c.end()) {
        throw InputError("map file '" + path + "': attribute compression has no " + key + "=...");
      }
      return it->second;
    };
    o.SetBudget(get("budget"));
    o.cells_per_image = std::stoi(get("cells_per_image"));
    // Maps written before the option always used cells_per_image cells.
    o.min_cell_points = c.count("min_cell_points") ? std::stoi(c.at("min_cell_points")) : 0;
    o.K = std::stoi(get("K"));
    o.budget_cover = c.count("budget_cover") == 0 || c.at("budget_cover") == "1";
    o.beta = std::stoi(get("beta"));
    o.full_share = std::stod(get("full_share"));
    // Maps written before the option used the occupancy order.
    o.compressed_order = c.count("compressed_order")
                             ? CompressedOrderFromName(c.at("compressed_order"))
                             : CompressedOrder::kOccupancy;
    o.kcd_distance = std::stod(get("kcd_distance"));
    // Maps written before the option (format 2 and 3) stored float32 positions.
    o.position_tolerance =
        c.count("position_tolerance") ? std::stod(c.at("position_tolerance")) : 0.0;
    o.seed = std::stoull(get("seed"));
  } catch (const std::invalid_argument& e) {
    fail(std::string("attribute method or compression: ") + e.what());
  } catch (const std::out_of_range&) {
    fail("attribute compression: a value is out of range");
  }
  a.budget_bytes = file.ReadIntAttribute("budget_bytes");
  a.uncompressed_bytes = file.ReadIntAttribute("uncompressed_bytes");
  a.fixed_bytes = file.ReadIntAttribute("fixed_bytes");
  a.full_bytes = file.ReadIntAttribute("full_bytes");
  a.compressed_bytes = file.ReadIntAttribute("compressed_bytes");
  a.bytes_used = file.ReadIntAttribute("bytes_used");
  a.scene_name = file.ReadStringAttribute("scene");
  {
    std::map<std::string, std::string> c = UnpackPairs(file.ReadStringAttribute("checksums"));
    a.scene_checksum = c["scene"];
    a.descriptors_checksum = c["descriptors"];
    a.words_checksum = c["words"];
    a.vocabulary_checksum = c["vocabulary"];
  }
  a.vocabulary_path = file.ReadStringAttribute("vocabulary_path");
  a.vocabulary_id = file.ReadStringAttribute("vocabulary_id");
  a.vocabulary_num_words = file.ReadIntAttribute("vocabulary_num_words");
  a.vocabulary_bytes = file.ReadIntAttribute("vocabulary_bytes");
  a.scene_num_points = file.ReadIntAttribute("scene_num_points");
  if (a.scene_num_points < 0) fail("attribute scene_num_points is negative");

  const std::vector<int> k32 = {1, 2, 4};  // widths of indices read into int32
  // float32 datasets, widened to the map's double matrices.
  const auto read_float = [&](const char* name, int64_t rows, int64_t columns) {
    const std::vector<float> flat = file.Read<float>(name, {rows, columns});
    return std::vector<double>(flat.begin(), flat.end());
  };
  // Positions: uint16 on the grid of attribute position_grid (version 4),
  // float32 otherwise.
  if (version >= 4 && file.HasAttribute("position_grid")) {
    map.position_grid = ParsePositionGrid(file.ReadStringAttribute("position_grid"), path);
  }
  const auto read_positions = [&](const char* name) {
    if (!map.position_grid) return ToMatrix<3>(read_float(name, h5::kAny, 3));
    const std::vector<int32_t> q = h5::ReadUnsigned<int32_t>(file, name, {h5::kAny, 3}, {2});
    RowMatrix<double, 3> xyz(Size(q.size()) / 3, 3);
    for (int64_t k = 0; k < xyz.rows(); ++k) {
      xyz.row(k) = map.position_grid->Position(Eigen::Map<const Eigen::Vector3i>(q.data() + 3 * k));
    }
    return xyz;
  };
  map.full_xyz = read_positions("full/xyz");
  const int64_t f = map.NumFullPoints();
  map.full_descriptor =
      ToMatrix<kDescriptorDim>(file.Read<uint8_t>("full/descriptor", {f, kDescriptorDim}));
  map.full_word = h5::ReadUnsigned<int32_t>(file, "full/word", {f}, k32);
  const std::vector<int64_t> counts =
      h5::ReadUnsigned<int64_t>(file, "full/num_images", {f}, {1, 2, 4});
  map.full_image_offsets.assign(1, 0);
  map.full_image_offsets.reserve(f + 1);
  for (const int64_t n : counts)
    map.full_image_offsets.push_back(map.full_image_offsets.back() + n);
  map.full_image_index =
      h5::ReadUnsigned<int32_t>(file, "full/image_index", {map.full_image_offsets.back()}, k32);
  const int64_t ids = a.scene_num_points > 0 ? f : 0;
  map.full_point_id = h5::ReadUnsigned<int64_t>(file, "full/point_id", {ids}, {1, 2, 4, 8});
  map.compressed_xyz = read_positions("compressed/xyz");
  const int64_t c_points = map.NumCompressedPoints();
  map.compressed_word = h5::ReadUnsigned<int32_t>(file, "compressed/word", {c_points}, k32);
  map.compressed_point_id = h5::ReadUnsigned<int64_t>(
      file, "compressed/point_id", {a.scene_num_points > 0 ? c_points : 0}, {1, 2, 4, 8});

  MapImages& im = map.images;
  im.name = file.ReadStrings("images/name");
  const int64_t ni = im.size();
  if (version == kOldestReadableMapFormatVersion) {
    // Version 2: float64 poses, and the COLMAP id in the second column of
    // images/ids (the first is a row of the camera table, not kept).
    im.qvec = ToMatrix<4>(file.Read<double>("images/qvec", {ni, 4}));
    im.tvec = ToMatrix<3>(file.Read<double>("images/tvec", {ni, 3}));
    const std::vector<int64_t> ids =
        h5::ReadUnsigned<int64_t>(file, "images/ids", {ni, 2}, {1, 2, 4, 8});
    im.image_id.resize(ni);
    for (int64_t k = 0; k < ni; ++k) im.image_id[k] = ids[2 * k + 1];
  } else {
    im.qvec = ToMatrix<4>(read_float("images/qvec", ni, 4));
    im.tvec = ToMatrix<3>(read_float("images/tvec", ni, 3));
    im.image_id = h5::ReadUnsigned<int64_t>(file, "images/image_id", {ni}, {1, 2, 4, 8});
  }

  // Cross-field validation.
  for (const int32_t image : map.full_image_index) {
    if (image < 0 || image >= ni) {
      fail("full/image_index value " + std::to_string(image) + " is not a row of images/*");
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
  const auto check_ids = [&](const std::vector<int64_t>& ids, const char* name) {
    for (const int64_t id : ids) {
      if (id < 0 || id >= a.scene_num_points) {
        fail(std::string(name) + " value " + std::to_string(id) +
             " is outside [0, scene_num_points)");
      }
    }
  };
  check_ids(map.full_point_id, "full/point_id");
  check_ids(map.compressed_point_id, "compressed/point_id");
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
