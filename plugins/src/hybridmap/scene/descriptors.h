// Per-point descriptors: one or more descriptors per 3D point from the
// SIFT descriptors of its observations (Sattler et al. PAMI 2017, Sec. 3.2).
//
// Modes (config descriptors.mode):
//  - "integer_mean": one descriptor per point, the mean of all its
//    observations' descriptors rounded to the nearest integer.
//  - "integer_mean_per_word": each observation descriptor is assigned to its
//    visual word; the point gets one integer mean per distinct word, over the
//    observations in that word (the "int. mean / vw" representation the
//    paper recommends). Needs a vocabulary.
//
// Rounding is exact integer arithmetic: mean = floor((2*sum + n) / (2*n)),
// i.e. round half up (1.5 -> 2, 2.5 -> 3), the same as std::lround on the
// exact mean; no floating-point error.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/util/types.h"

namespace hybridmap {

enum class DescriptorMode { kIntegerMean, kIntegerMeanPerWord };
std::string ToString(DescriptorMode mode);
// Throws std::invalid_argument naming `field` for an unknown name.
DescriptorMode ParseDescriptorMode(const std::string& name,
                                   const std::string& field = "descriptors.mode");

// Descriptors of points in CSR form (the contents of descriptors.h5).
// Point p owns rows offsets[p] .. offsets[p+1]-1, sorted by word.
struct PointDescriptors {
  DescriptorMode mode = DescriptorMode::kIntegerMean;
  std::vector<int64_t> offsets{0};        // [P + 1]
  DescriptorMatrix descriptor;            // [D, 128]
  std::vector<int32_t> point_index;       // [D] owning point
  std::vector<int32_t> num_observations;  // [D] observations averaged
  std::vector<int32_t> word;              // [D] activating word; -1 in integer_mean mode

  int64_t num_points() const { return static_cast<int64_t>(offsets.size()) - 1; }
  int64_t size() const { return static_cast<int64_t>(point_index.size()); }
  // Sizes, CSR and index ranges; throws InputError mentioning `source`.
  void Validate(const std::string& source) const;
};

// Integer mean of `n` >= 1 descriptors given as row pointers.
void IntegerMean(const uint8_t* const* rows, int64_t n, uint8_t* out);

// One integer mean per point (points without observations get no row).
PointDescriptors ComputeIntegerMeans(const std::vector<int64_t>& offsets,
                                     const DescriptorMatrix& observations, int threads = 1);

// One integer mean per (point, word of its observations).
PointDescriptors ComputeIntegerMeansPerWord(const std::vector<int64_t>& offsets,
                                            const DescriptorMatrix& observations,
                                            const std::vector<int32_t>& observation_words,
                                            int threads = 1);

}  // namespace hybridmap
