// In-memory SfM scene, mirroring schemas/scene_h5.md field by field
// (struct-of-arrays; row i of every images/* member is image i, etc.).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/util/types.h"

namespace hybridmap {

constexpr int kMaxCameraParams = 12;

struct SceneCameras {
  std::vector<std::string> model;              // COLMAP model name
  std::vector<int32_t> width;                  // pixels
  std::vector<int32_t> height;                 // pixels
  RowMatrix<double, kMaxCameraParams> params;  // COLMAP order, NaN padded
  std::vector<int32_t> num_params;             // used columns of params
  int64_t size() const { return static_cast<int64_t>(model.size()); }
};

struct SceneImages {
  std::vector<std::string> name;
  std::vector<int32_t> camera_index;  // row in cameras
  RowMatrix<double, 4> qvec;          // cam_from_world rotation (w, x, y, z)
  RowMatrix<double, 3> tvec;          // cam_from_world translation
  std::vector<int64_t> image_id;      // COLMAP image id
  int64_t size() const { return static_cast<int64_t>(name.size()); }
};

struct ScenePoints {
  RowMatrix<double, 3> xyz;         // world position
  RowMatrix<uint8_t, 3> color;      // RGB
  std::vector<double> error;        // mean reprojection error, pixels
  std::vector<int64_t> point3D_id;  // COLMAP point id
  int64_t size() const { return static_cast<int64_t>(xyz.rows()); }
};

// Observations in CSR form: point p owns rows offsets[p] .. offsets[p+1]-1.
struct SceneTracks {
  std::vector<int64_t> offsets;        // [P + 1]
  std::vector<int32_t> image_index;    // [O] row in images
  std::vector<int32_t> point2D_index;  // [O] keypoint index in that image
  RowMatrix<float, 2> keypoint;        // [O, 2] (x, y) pixels
  DescriptorMatrix descriptor;         // [O, 128]
  int64_t num_points() const {
    return offsets.empty() ? 0 : static_cast<int64_t>(offsets.size()) - 1;
  }
  int64_t num_observations() const { return static_cast<int64_t>(image_index.size()); }
};

struct Scene {
  std::string name;
  SceneCameras cameras;
  SceneImages images;
  ScenePoints points;
  SceneTracks tracks;

  // Consistency of sizes and indices (CSR offsets monotone, image and camera
  // indices in range, one descriptor and keypoint per observation). Throws
  // InputError; `source` (a file name) is put in the message.
  void Validate(const std::string& source = "scene") const;
};

}  // namespace hybridmap
