#include "hybridmap/scene/scene_io.h"

#include "hybridmap/io/atomic_file.h"
#include "hybridmap/io/hdf5.h"

namespace hybridmap {
namespace {

using h5::kAny;

template <typename Matrix>
void ReadMatrix(const h5::File& file, const std::string& name, int64_t rows, Matrix* out,
                h5::Finite finite = h5::Finite::kRequired) {
  using T = typename Matrix::Scalar;
  out->resize(rows, Matrix::ColsAtCompileTime);
  file.ReadInto<T>(name, {rows, Matrix::ColsAtCompileTime}, out->data(), out->size(), finite);
}

template <typename T>
std::vector<T> ReadVector(const h5::File& file, const std::string& name, int64_t n) {
  return file.Read<T>(name, {n});
}

int64_t ReadCount(const h5::File& file, const char* name) {
  const int64_t n = file.ReadIntAttribute(name);
  if (n < 0) {
    throw InputError("'" + file.path() + "': root attribute '" + name + "' is negative");
  }
  return n;
}

std::vector<int64_t> ReadOffsets(const h5::File& file, int64_t num_points,
                                 int64_t num_observations) {
  std::vector<int64_t> offsets = file.Read<int64_t>("tracks/offsets", {num_points + 1});
  if (offsets.front() != 0 || offsets.back() != num_observations) {
    throw InputError("'" + file.path() + "': dataset 'tracks/offsets' must start at 0 and end at " +
                     "num_observations = " + std::to_string(num_observations) + " (found " +
                     std::to_string(offsets.front()) + " .. " + std::to_string(offsets.back()) +
                     ")");
  }
  for (size_t i = 1; i < offsets.size(); ++i) {
    if (offsets[i] < offsets[i - 1]) {
      throw InputError("'" + file.path() + "': dataset 'tracks/offsets' decreases at index " +
                       std::to_string(i));
    }
  }
  return offsets;
}

}  // namespace

Scene ReadScene(const std::string& path, bool with_descriptors) {
  const h5::File file = h5::File::Open(path);
  file.RequireFormatVersion(kSceneFormatVersion);
  Scene scene;
  if (file.HasAttribute("scene")) scene.name = file.ReadStringAttribute("scene");
  const int64_t I = ReadCount(file, "num_images");
  const int64_t P = ReadCount(file, "num_points");
  const int64_t O = ReadCount(file, "num_observations");

  // Cameras: the count comes from the first dataset.
  scene.cameras.model = file.ReadStrings("cameras/model");
  const int64_t C = scene.cameras.size();
  scene.cameras.width = ReadVector<int32_t>(file, "cameras/width", C);
  scene.cameras.height = ReadVector<int32_t>(file, "cameras/height", C);
  ReadMatrix(file, "cameras/params", C, &scene.cameras.params, h5::Finite::kAllowNonFinite);
  scene.cameras.num_params = ReadVector<int32_t>(file, "cameras/num_params", C);

  scene.images.name = file.ReadStrings("images/name", I);
  scene.images.camera_index = ReadVector<int32_t>(file, "images/camera_index", I);
  ReadMatrix(file, "images/qvec", I, &scene.images.qvec);
  ReadMatrix(file, "images/tvec", I, &scene.images.tvec);
  scene.images.image_id = ReadVector<int64_t>(file, "images/image_id", I);

  ReadMatrix(file, "points/xyz", P, &scene.points.xyz);
  ReadMatrix(file, "points/color", P, &scene.points.color);
  scene.points.error = ReadVector<double>(file, "points/error", P);
  scene.points.point3D_id = ReadVector<int64_t>(file, "points/point3D_id", P);

  scene.tracks.offsets = ReadOffsets(file, P, O);
  scene.tracks.image_index = ReadVector<int32_t>(file, "tracks/image_index", O);
  scene.tracks.point2D_index = ReadVector<int32_t>(file, "tracks/point2D_index", O);
  ReadMatrix(file, "tracks/keypoint", O, &scene.tracks.keypoint);
  if (with_descriptors) {
    ReadMatrix(file, "tracks/descriptor", O, &scene.tracks.descriptor);
  } else {
    // Check dtype and shape without loading.
    file.RequireShape<uint8_t>("tracks/descriptor", {O, kDescriptorDim});
  }
  scene.Validate(path);
  return scene;
}

SceneDescriptorReader::SceneDescriptorReader(const std::string& path)
    : file_(h5::File::Open(path)) {
  file_.RequireFormatVersion(kSceneFormatVersion);
  if (file_.HasAttribute("scene")) scene_name_ = file_.ReadStringAttribute("scene");
  const int64_t P = ReadCount(file_, "num_points");
  const int64_t O = ReadCount(file_, "num_observations");
  offsets_ = ReadOffsets(file_, P, O);
  file_.RequireShape<uint8_t>("tracks/descriptor", {O, kDescriptorDim});
}

void SceneDescriptorReader::Read(int64_t begin, int64_t count, DescriptorMatrix* out) const {
  out->resize(count, kDescriptorDim);
  file_.ReadRowsInto<uint8_t>("tracks/descriptor", {num_observations(), kDescriptorDim}, begin,
                              count, out->data());
}

SceneTracks ReadSceneDescriptors(const std::string& path, std::string* scene_name) {
  const SceneDescriptorReader reader(path);
  if (scene_name != nullptr) *scene_name = reader.scene_name();
  SceneTracks tracks;
  tracks.offsets = reader.offsets();
  reader.Read(0, reader.num_observations(), &tracks.descriptor);
  return tracks;
}

void WriteScene(const std::string& path, const Scene& scene) {
  scene.Validate(path);
  AtomicOutput out(path);
  {
    h5::File file = h5::File::Create(out.temp_path());
    const int64_t C = scene.cameras.size();
    const int64_t I = scene.images.size();
    const int64_t P = scene.points.size();
    const int64_t O = scene.tracks.num_observations();
    file.WriteAttribute("format_version", kSceneFormatVersion);
    file.WriteAttribute("scene", scene.name);
    file.WriteAttribute("num_images", I);
    file.WriteAttribute("num_points", P);
    file.WriteAttribute("num_observations", O);

    file.WriteStrings("cameras/model", scene.cameras.model);
    file.Write("cameras/width", scene.cameras.width);
    file.Write("cameras/height", scene.cameras.height);
    file.Write<double>("cameras/params", {C, kMaxCameraParams}, scene.cameras.params.data());
    file.Write("cameras/num_params", scene.cameras.num_params);

    file.WriteStrings("images/name", scene.images.name);
    file.Write("images/camera_index", scene.images.camera_index);
    file.Write<double>("images/qvec", {I, 4}, scene.images.qvec.data());
    file.Write<double>("images/tvec", {I, 3}, scene.images.tvec.data());
    file.Write("images/image_id", scene.images.image_id);

    file.Write<double>("points/xyz", {P, 3}, scene.points.xyz.data());
    file.Write<uint8_t>("points/color", {P, 3}, scene.points.color.data());
    file.Write("points/error", scene.points.error);
    file.Write("points/point3D_id", scene.points.point3D_id);

    file.Write("tracks/offsets", scene.tracks.offsets);
    file.Write("tracks/image_index", scene.tracks.image_index);
    file.Write("tracks/point2D_index", scene.tracks.point2D_index);
    file.Write<float>("tracks/keypoint", {O, 2}, scene.tracks.keypoint.data());
    file.Write<uint8_t>("tracks/descriptor", {O, kDescriptorDim}, scene.tracks.descriptor.data());
    file.Close();
  }
  out.Commit();
}

}  // namespace hybridmap
