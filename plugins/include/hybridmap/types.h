// Common Eigen types. Matrices of per-item rows are row-major with a fixed
// column count, so `data()` is the same contiguous [N, C] block as the HDF5
// dataset and rows can be handed to search code as plain pointers.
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

}  // namespace hybridmap
