// Shared by the localizer tests: the image table of a hand-made map.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/compression/map_file.h"
#include "hybridmap/scene/queries_io.h"

namespace hybridmap {
namespace testing {

// `num_images` identity-rotation images named db_<i>.jpg, spaced `spacing`
// apart along x.
inline void SetTestImageTable(int num_images, double spacing, HybridMap* m) {
  for (int i = 0; i < num_images; ++i) {
    m->images.name.push_back("db_" + std::to_string(i) + ".jpg");
    m->images.image_id.push_back(i + 1);
  }
  m->images.qvec.setZero(num_images, 4);
  m->images.qvec.col(0).setOnes();
  m->images.tvec.setZero(num_images, 3);
  for (int i = 0; i < num_images; ++i) m->images.tvec(i, 0) = i * spacing;
}

// Fills the feature arrays of `q` (keypoints, descriptors, fixed scale and
// orientation) from per-feature lists; offsets are the caller's.
inline void SetTestFeatures(const std::vector<Eigen::Vector2f>& keypoints,
                            const std::vector<std::vector<uint8_t>>& descriptors, QuerySet* q) {
  const int64_t n = static_cast<int64_t>(keypoints.size());
  q->keypoint.resize(n, 2);
  q->descriptor.resize(n, kDescriptorDim);
  for (int64_t i = 0; i < n; ++i) {
    q->keypoint.row(i) = keypoints[i].transpose();
    std::copy(descriptors[i].begin(), descriptors[i].end(), q->descriptor.row(i).data());
  }
  q->scale.assign(n, 2.0f);
  q->orientation.assign(n, 0.0f);
}

}  // namespace testing
}  // namespace hybridmap
