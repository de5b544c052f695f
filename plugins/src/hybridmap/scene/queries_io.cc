// queries.h5 reader/writer; see hybridmap/scene/queries_io.h.
#include "hybridmap/scene/queries_io.h"

#include <cmath>

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

template <int C, typename T>
RowMatrix<T, C> ToRows(const std::vector<T>& v) {
  RowMatrix<T, C> m(static_cast<int64_t>(v.size()) / C, C);
  std::copy(v.begin(), v.end(), m.data());
  return m;
}

}  // namespace

QuerySet ReadQueries(const std::string& path) {
  const h5::File file = h5::File::Open(path);
  file.RequireFormatVersion(kQueriesFormatVersion);
  auto fail = [&](const std::string& msg) {
    throw InputError("queries file '" + path + "': " + msg);
  };
  QuerySet q;
  q.scene = file.HasAttribute("scene") ? file.ReadStringAttribute("scene") : "";
  q.name = file.ReadStrings("queries/name");
  const int64_t n = q.size();
  q.width = file.Read<int32_t>("queries/width", {n});
  q.height = file.Read<int32_t>("queries/height", {n});
  q.camera_model = file.ReadStrings("queries/camera_model", n);
  q.camera_params = ToRows<kMaxCameraParams>(file.Read<double>(
      "queries/camera_params", {n, kMaxCameraParams}, nullptr, h5::Finite::kAllowNonFinite));
  q.camera_num_params = file.Read<int32_t>("queries/camera_num_params", {n});
  q.camera_source = file.ReadStrings("queries/camera_source", n);
  q.feature_offsets = file.Read<int64_t>("features/offsets", {n + 1});
  std::vector<int64_t> shape;
  // Descriptor width first: a mismatch is the most likely wrong-file error.
  const auto dshape = file.DatasetShape("features/descriptor");
  if (dshape.size() != 2 || dshape[1] != kDescriptorDim) {
    std::string s;
    for (size_t i = 0; i < dshape.size(); ++i) s += (i ? " x " : "") + std::to_string(dshape[i]);
    fail("features/descriptor must be [F, " + std::to_string(kDescriptorDim) +
         "] uint8 (SIFT), has shape [" + s + "]");
  }
  const int64_t f = dshape[0];
  q.descriptor =
      ToRows<kDescriptorDim>(file.Read<uint8_t>("features/descriptor", {f, kDescriptorDim}));
  q.keypoint = ToRows<2>(file.Read<float>("features/keypoint", {f, 2}));
  q.scale = file.Read<float>("features/scale", {f});
  q.orientation = file.Read<float>("features/orientation", {f});
  const auto& off = q.feature_offsets;
  if (off.front() != 0 || off.back() != f)
    fail("features/offsets must start at 0 and end at the number of features (" +
         std::to_string(f) + ")");
  for (int64_t i = 0; i < n; ++i) {
    if (off[i + 1] < off[i]) fail("features/offsets decreases at query " + std::to_string(i));
  }
  return q;
}

void WriteQueries(const std::string& path, const QuerySet& q) {
  AtomicOutput out(path);
  {
    h5::File file = h5::File::Create(out.temp_path());
    file.WriteAttribute("format_version", kQueriesFormatVersion);
    file.WriteAttribute("scene", q.scene);
    file.WriteAttribute("num_queries", q.size());
    file.WriteAttribute("num_features", static_cast<int64_t>(q.descriptor.rows()));
    const int64_t n = q.size();
    const int64_t f = q.descriptor.rows();
    file.WriteStrings("queries/name", q.name);
    file.Write("queries/width", q.width);
    file.Write("queries/height", q.height);
    file.WriteStrings("queries/camera_model", q.camera_model);
    file.Write<double>("queries/camera_params", {n, kMaxCameraParams}, q.camera_params.data());
    file.Write("queries/camera_num_params", q.camera_num_params);
    file.WriteStrings("queries/camera_source", q.camera_source);
    file.Write("features/offsets", q.feature_offsets);
    file.Write<float>("features/keypoint", {f, 2}, q.keypoint.data());
    file.Write("features/scale", q.scale);
    file.Write("features/orientation", q.orientation);
    file.Write<uint8_t>("features/descriptor", {f, kDescriptorDim}, q.descriptor.data());
    file.Close();
  }
  out.Commit();
}

}  // namespace hybridmap
