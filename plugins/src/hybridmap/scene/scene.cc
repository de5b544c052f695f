#include "hybridmap/scene/scene.h"

#include <cmath>

#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

void Require(bool ok, const std::string& source, const std::string& what) {
  if (!ok) throw InputError("'" + source + "': " + what);
}

std::string Count(const char* what, size_t n, int64_t expected) {
  return std::string(what) + " has " + std::to_string(n) + " rows, expected " +
         std::to_string(expected);
}

}  // namespace

void Scene::Validate(const std::string& source) const {
  const int64_t C = cameras.size();
  const int64_t I = images.size();
  const int64_t P = points.size();
  const int64_t O = tracks.num_observations();

  auto rows = [&](const char* what, int64_t n, int64_t expected) {
    Require(n == expected, source, Count(what, static_cast<size_t>(n), expected));
  };
  rows("cameras/width", static_cast<int64_t>(cameras.width.size()), C);
  rows("cameras/height", static_cast<int64_t>(cameras.height.size()), C);
  rows("cameras/params", cameras.params.rows(), C);
  rows("cameras/num_params", static_cast<int64_t>(cameras.num_params.size()), C);
  for (int64_t c = 0; c < C; ++c) {
    const int np = cameras.num_params[c];
    Require(np >= 0 && np <= kMaxCameraParams, source,
            "cameras/num_params[" + std::to_string(c) + "] = " + std::to_string(np) +
                " is outside [0, 12]");
    for (int k = 0; k < np; ++k) {
      Require(std::isfinite(cameras.params(c, k)), source,
              "cameras/params[" + std::to_string(c) + ", " + std::to_string(k) + "] is not finite");
    }
    Require(cameras.width[c] > 0 && cameras.height[c] > 0, source,
            "camera " + std::to_string(c) + " has a non-positive width or height");
  }

  rows("images/camera_index", static_cast<int64_t>(images.camera_index.size()), I);
  rows("images/qvec", images.qvec.rows(), I);
  rows("images/tvec", images.tvec.rows(), I);
  rows("images/image_id", static_cast<int64_t>(images.image_id.size()), I);
  for (int64_t i = 0; i < I; ++i) {
    const int32_t c = images.camera_index[i];
    Require(c >= 0 && c < C, source,
            "images/camera_index[" + std::to_string(i) + "] = " + std::to_string(c) +
                " is outside [0, " + std::to_string(C) + ")");
  }

  rows("points/color", points.color.rows(), P);
  rows("points/error", static_cast<int64_t>(points.error.size()), P);
  rows("points/point3D_id", static_cast<int64_t>(points.point3D_id.size()), P);

  rows("tracks/offsets", static_cast<int64_t>(tracks.offsets.size()), P + 1);
  Require(tracks.offsets.front() == 0, source, "tracks/offsets[0] is not 0");
  for (int64_t p = 0; p < P; ++p) {
    Require(tracks.offsets[p + 1] >= tracks.offsets[p], source,
            "tracks/offsets is decreasing at index " + std::to_string(p + 1));
  }
  Require(tracks.offsets.back() == O, source,
          "tracks/offsets[P] = " + std::to_string(tracks.offsets.back()) +
              " differs from the number of observations " + std::to_string(O));
  rows("tracks/point2D_index", static_cast<int64_t>(tracks.point2D_index.size()), O);
  rows("tracks/keypoint", tracks.keypoint.rows(), O);
  if (tracks.descriptor.rows() != 0 || O == 0) {
    rows("tracks/descriptor", tracks.descriptor.rows(), O);
  }
  for (int64_t o = 0; o < O; ++o) {
    const int32_t i = tracks.image_index[o];
    if (i < 0 || i >= I) {
      Require(false, source,
              "tracks/image_index[" + std::to_string(o) + "] = " + std::to_string(i) +
                  " is outside [0, " + std::to_string(I) + ")");
    }
  }
}

}  // namespace hybridmap
