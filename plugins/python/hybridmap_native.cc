// Python bindings (nanobind) of the localize stage's in-memory entry
// (hybridmap/localization/localize_query.h): module hybridmap._native, wrapped
// by the Python package python/hybridmap (which adds validation, cameras and
// feature extraction). Everything that runs native code for more than a few
// microseconds releases the GIL.
//
// Option names are the config keys (schemas/config.schema.yaml, block
// `localization`, plus `vocabulary.trees` / `vocabulary.seed` as
// vocabulary_trees / vocabulary_seed); defaults are the C++ in-class defaults,
// which tests/contracts check against the schema, as for the binaries.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cstring>
#include <memory>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "hybridmap/localization/option_keys.h"
#include "hybridmap/stages/localize_query.h"
#include "hybridmap/util/errors.h"

namespace nb = nanobind;
using namespace nb::literals;

namespace hybridmap {
namespace {

template <typename T>
using NumpyArray = nb::ndarray<nb::numpy, T>;

// A numpy array owning a copy of `data` with the given shape.
// (Returned as a Python object, so that property getters need no policy.)
template <typename T>
nb::object ToNumpy(const T* data, std::vector<size_t> shape) {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  T* copy = new T[n > 0 ? n : 1];
  if (n > 0) std::memcpy(copy, data, n * sizeof(T));
  nb::capsule owner(copy, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  return NumpyArray<T>(copy, shape.size(), shape.data(), owner).cast();
}

// A Localizer together with the map it reads (kept alive by the shared_ptr).
class NativeLocalizer {
 public:
  NativeLocalizer(std::shared_ptr<const LocalizationMap> map, const LocalizationOptions& options)
      : map_(std::move(map)),
        options_(options),
        localizer_(map_->map, map_->vocabulary.words, options_, &map_->vocabulary.tree) {}

  const LocalizationOptions& options() const { return options_; }
  const std::shared_ptr<const LocalizationMap>& map() const { return map_; }
  const Localizer& localizer() const { return localizer_; }

 private:
  std::shared_ptr<const LocalizationMap> map_;
  LocalizationOptions options_;
  Localizer localizer_;
};

using Keypoints = nb::ndarray<const float, nb::shape<-1, 2>, nb::c_contig, nb::device::cpu>;
using Descriptors = nb::ndarray<const uint8_t, nb::shape<-1, 128>, nb::c_contig, nb::device::cpu>;

QueryResult Localize(const NativeLocalizer& self, Keypoints keypoints, Descriptors descriptors,
                     const std::string& model, int width, int height,
                     const std::vector<double>& params, const std::string& camera_source,
                     const std::string& name, int64_t index) {
  QueryFeatures query;
  query.name = name;
  query.camera.model = model;
  query.camera.width = width;
  query.camera.height = height;
  query.camera.params = params;
  query.camera_source = camera_source;
  const int64_t n = static_cast<int64_t>(keypoints.shape(0));
  if (static_cast<int64_t>(descriptors.shape(0)) != n)
    throw std::invalid_argument("keypoints (" + std::to_string(n) + ") and descriptors (" +
                                std::to_string(descriptors.shape(0)) + ") differ in number");
  {
    nb::gil_scoped_release release;
    query.keypoint = Eigen::Map<const RowMatrix<float, 2>>(keypoints.data(), n, 2);
    query.descriptor = Eigen::Map<const DescriptorMatrix>(descriptors.data(), n, kDescriptorDim);
    return LocalizeQuery(self.localizer(), query, index);
  }
}

}  // namespace
}  // namespace hybridmap

NB_MODULE(_native, m) {
  using namespace hybridmap;
  m.doc() =
      "Native core of hybridmap: maps, the localizer and its options (wrapped by the hybridmap "
      "package).";

  nb::exception<InputError>(m, "InputError", PyExc_ValueError);

  // ------------------------------------------------------------ options
  auto opts = nb::class_<LocalizationOptions>(m, "LocalizationOptions",
                                              "Options of stage `localize`; attribute names are "
                                              "the config keys of the `localization` block "
                                              "(plus vocabulary_trees / vocabulary_seed = "
                                              "vocabulary.trees / vocabulary.seed), defaults the "
                                              "schema's (schemas/config.schema.yaml).");
  opts.def(nb::init<>())
      .def("check", &LocalizationOptions::Check,
           "Raises ValueError naming the field of an invalid option.");
  // Attribute names: the config key without "localization."; vocabulary.*
  // keys as vocabulary_*.
  ForEachLocalizationOption([&](std::string key, const char* help, auto access) {
    using Value = std::remove_reference_t<decltype(access(std::declval<LocalizationOptions&>()))>;
    const std::string prefix = "localization.";
    if (key.rfind(prefix, 0) == 0) key.erase(0, prefix.size());
    std::replace(key.begin(), key.end(), '.', '_');
    opts.def_prop_rw(
        key.c_str(), [access](const LocalizationOptions& o) { return access(o); },
        [access](LocalizationOptions& o, Value v) { access(o) = v; }, help);
  });

  // ------------------------------------------------------------ map
  nb::class_<LocalizationMap>(
      m, "LoadedMap",
      "A map.h5 and its vocabulary.h5, read and checked against each other; immutable.")
      .def_static(
          "open",
          [](const std::string& map_path, const std::string& vocabulary_path) {
            nb::gil_scoped_release release;
            return std::const_pointer_cast<LocalizationMap>(
                ReadLocalizationMap(map_path, vocabulary_path));
          },
          "map_path"_a, "vocabulary_path"_a = "",
          "Reads and validates a map and its vocabulary (\"\": the map's vocabulary_path "
          "attribute). "
          "Raises InputError (a ValueError) naming the file and the problem.")
      .def_ro("map_path", &LocalizationMap::map_path)
      .def_ro("vocabulary_path", &LocalizationMap::vocabulary_path)
      .def_prop_ro("num_full_points",
                   [](const LocalizationMap& s) { return s.map.NumFullPoints(); })
      .def_prop_ro("num_compressed_points",
                   [](const LocalizationMap& s) { return s.map.NumCompressedPoints(); })
      .def_prop_ro(
          "num_images",
          [](const LocalizationMap& s) { return static_cast<int64_t>(s.map.images.name.size()); })
      .def_prop_ro("vocabulary_num_words",
                   [](const LocalizationMap& s) { return s.map.attributes.vocabulary_num_words; })
      .def_prop_ro("bytes_used",
                   [](const LocalizationMap& s) { return s.map.attributes.bytes_used; })
      .def_prop_ro("vocabulary_bytes",
                   [](const LocalizationMap& s) { return s.map.attributes.vocabulary_bytes; })
      .def_prop_ro("scene", [](const LocalizationMap& s) { return s.map.attributes.scene_name; })
      .def_prop_ro("method",
                   [](const LocalizationMap& s) {
                     return CompressionMethodName(s.map.attributes.options.method);
                   })
      .def_prop_ro("vocabulary_id",
                   [](const LocalizationMap& s) { return s.map.attributes.vocabulary_id; })
      .def_prop_ro(
          "full_xyz",
          [](const LocalizationMap& s) {
            return ToNumpy<double>(s.map.full_xyz.data(),
                                   {static_cast<size_t>(s.map.full_xyz.rows()), 3});
          },
          "[F, 3] world positions of the full points (a copy)")
      .def_prop_ro(
          "compressed_xyz",
          [](const LocalizationMap& s) {
            return ToNumpy<double>(s.map.compressed_xyz.data(),
                                   {static_cast<size_t>(s.map.compressed_xyz.rows()), 3});
          },
          "[C, 3] world positions of the compressed points (a copy)")
      .def_prop_ro("image_names", [](const LocalizationMap& s) { return s.map.images.name; })
      .def_prop_ro(
          "image_qvec",
          [](const LocalizationMap& s) {
            return ToNumpy<double>(s.map.images.qvec.data(),
                                   {static_cast<size_t>(s.map.images.qvec.rows()), 4});
          },
          "[I, 4] cam_from_world rotations (w, x, y, z) of the mapping images")
      .def_prop_ro(
          "image_tvec",
          [](const LocalizationMap& s) {
            return ToNumpy<double>(s.map.images.tvec.data(),
                                   {static_cast<size_t>(s.map.images.tvec.rows()), 3});
          },
          "[I, 3] cam_from_world translations of the mapping images");

  // ------------------------------------------------------------ result
  nb::class_<QueryResult>(m, "QueryResult",
                          "Native result of one query (see hybridmap.LocalizationResult).")
      .def_ro("name", &QueryResult::name)
      .def_ro("registered", &QueryResult::registered)
      .def_ro("num_features", &QueryResult::num_features)
      .def_ro("num_unique_matches", &QueryResult::num_unique_matches)
      .def_ro("num_multi_matches", &QueryResult::num_multi_matches)
      .def_ro("num_inliers", &QueryResult::num_inliers)
      .def_ro("num_unique_inliers", &QueryResult::num_unique_inliers)
      .def_ro("num_ransac_iterations", &QueryResult::num_ransac_iterations)
      .def_ro("ms_words", &QueryResult::ms_words)
      .def_ro("ms_matching", &QueryResult::ms_matching)
      .def_ro("ms_ransac", &QueryResult::ms_ransac)
      .def_ro("ms_refinement", &QueryResult::ms_refinement)
      .def_ro("ms_total", &QueryResult::ms_total)
      .def_ro("focal_px", &QueryResult::focal_px)
      .def_ro("focal_known", &QueryResult::focal_known)
      .def_ro("error", &QueryResult::error)
      .def_ro("rejection", &QueryResult::rejection)
      .def_prop_ro(
          "qvec",
          [](const QueryResult& r) {
            const Eigen::Quaterniond q = r.cam_from_world.Quaternion();
            const double wxyz[4] = {q.w(), q.x(), q.y(), q.z()};
            return ToNumpy<double>(wxyz, {4});
          },
          "cam_from_world rotation (w, x, y, z)")
      .def_prop_ro(
          "tvec",
          [](const QueryResult& r) {
            return ToNumpy<double>(r.cam_from_world.translation.data(), {3});
          },
          "cam_from_world translation")
      .def_prop_ro(
          "inlier_feature",
          [](const QueryResult& r) {
            return ToNumpy<int32_t>(r.inlier_feature.data(), {r.inlier_feature.size()});
          },
          "[N] query feature rows of the inliers")
      .def_prop_ro(
          "inlier_xyz",
          [](const QueryResult& r) {
            std::vector<double> flat;
            flat.reserve(3 * r.inlier_xyz.size());
            for (const auto& p : r.inlier_xyz) flat.insert(flat.end(), {p.x(), p.y(), p.z()});
            return ToNumpy<double>(flat.data(), {r.inlier_xyz.size(), 3});
          },
          "[N, 3] world positions of the inliers' matched points");

  // ------------------------------------------------------------ localizer
  nb::class_<NativeLocalizer>(
      m, "Localizer",
      "The localize stage's Localizer on a LoadedMap with fixed options; thread-safe.")
      .def(
          "__init__",
          [](NativeLocalizer* self, std::shared_ptr<LocalizationMap> map,
             const LocalizationOptions& options) {
            nb::gil_scoped_release release;
            new (self) NativeLocalizer(std::move(map), options);
          },
          "map"_a, "options"_a)
      .def_prop_ro("options", &NativeLocalizer::options)
      .def("localize", &Localize, "keypoints"_a.noconvert(), "descriptors"_a.noconvert(), "model"_a,
           "width"_a, "height"_a, "params"_a, "camera_source"_a, "name"_a = "query", "index"_a = 0,
           "Localizes one query: keypoints float32 [N, 2] pixels (C-contiguous), descriptors uint8 "
           "[N, 128], "
           "a COLMAP camera and its source (known / exif / guessed). The GIL is released "
           "meanwhile.");
}
