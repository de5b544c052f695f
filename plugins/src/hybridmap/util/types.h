// Common Eigen types, and the SIFT descriptor distance. Matrices of per-item rows are row-major
// with a fixed column count, so `data()` is the same contiguous [N, C] block as the HDF5 dataset
// and rows can be handed to search code as plain pointers.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace hybridmap {

constexpr int kDescriptorDim = 128;  // SIFT

template <typename T, int C>
using RowMatrix = Eigen::Matrix<T, Eigen::Dynamic, C, Eigen::RowMajor>;

// SIFT descriptors, one per row, uint8 as COLMAP stores them.
using DescriptorMatrix = RowMatrix<uint8_t, kDescriptorDim>;
// Real-valued descriptors (visual word centres).
using FloatDescriptorMatrix = RowMatrix<float, kDescriptorDim>;

// Squared L2 distance of two 128-byte SIFT descriptors.
inline int32_t DescriptorDistanceSquared(const uint8_t* a, const uint8_t* b) {
  int32_t d = 0;
  for (int k = 0; k < kDescriptorDim; ++k) {
    const int32_t x = static_cast<int32_t>(a[k]) - static_cast<int32_t>(b[k]);
    d += x * x;
  }
  return d;
}

}  // namespace hybridmap
