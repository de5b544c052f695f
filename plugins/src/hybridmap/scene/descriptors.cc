#include "hybridmap/scene/descriptors.h"

#include <algorithm>
#include <stdexcept>
#include <utility>

#include "hybridmap/util/errors.h"
#include "hybridmap/util/threading.h"

namespace hybridmap {

std::string ToString(DescriptorMode mode) {
  switch (mode) {
    case DescriptorMode::kIntegerMean:
      return "integer_mean";
    case DescriptorMode::kIntegerMeanPerWord:
      return "integer_mean_per_word";
  }
  return "unknown";
}

DescriptorMode ParseDescriptorMode(const std::string& name, const std::string& field) {
  if (name == "integer_mean") return DescriptorMode::kIntegerMean;
  if (name == "integer_mean_per_word") return DescriptorMode::kIntegerMeanPerWord;
  throw std::invalid_argument(field + " must be 'integer_mean' or 'integer_mean_per_word', got '" +
                              name + "'");
}

void IntegerMean(const uint8_t* const* rows, int64_t n, uint8_t* out) {
  if (n < 1) throw std::invalid_argument("IntegerMean: needs at least one descriptor");
  uint64_t sums[kDescriptorDim] = {};
  for (int64_t i = 0; i < n; ++i) {
    const uint8_t* row = rows[i];
    for (int k = 0; k < kDescriptorDim; ++k) sums[k] += row[k];
  }
  const uint64_t den = 2 * static_cast<uint64_t>(n);
  for (int k = 0; k < kDescriptorDim; ++k) {
    out[k] = static_cast<uint8_t>((2 * sums[k] + static_cast<uint64_t>(n)) / den);
  }
}

namespace {

void CheckInputs(const std::vector<int64_t>& offsets, const DescriptorMatrix& observations) {
  if (offsets.empty() || offsets.front() != 0 || offsets.back() != observations.rows()) {
    throw std::invalid_argument(
        "ComputeIntegerMeans: offsets must start at 0 and end at the number of observations");
  }
}

// Mean of contiguous rows [begin, end) without building pointer arrays.
void MeanOfRange(const DescriptorMatrix& obs, int64_t begin, int64_t end, uint8_t* out) {
  uint32_t sums[kDescriptorDim] = {};
  for (int64_t o = begin; o < end; ++o) {
    const uint8_t* row = obs.data() + o * kDescriptorDim;
    for (int k = 0; k < kDescriptorDim; ++k) sums[k] += row[k];
  }
  const uint64_t n = static_cast<uint64_t>(end - begin);
  for (int k = 0; k < kDescriptorDim; ++k) {
    out[k] = static_cast<uint8_t>((2 * static_cast<uint64_t>(sums[k]) + n) / (2 * n));
  }
}

}  // namespace

PointDescriptors ComputeIntegerMeans(const std::vector<int64_t>& offsets,
                                     const DescriptorMatrix& observations, int threads) {
  CheckInputs(offsets, observations);
  const int64_t P = static_cast<int64_t>(offsets.size()) - 1;
  PointDescriptors out;
  out.mode = DescriptorMode::kIntegerMean;
  out.offsets.resize(P + 1);
  out.offsets[0] = 0;
  for (int64_t p = 0; p < P; ++p) {
    out.offsets[p + 1] = out.offsets[p] + (offsets[p + 1] > offsets[p] ? 1 : 0);
  }
  const int64_t D = out.offsets[P];
  out.descriptor.resize(D, kDescriptorDim);
  out.point_index.resize(D);
  out.num_observations.resize(D);
  out.word.assign(D, -1);
  ParallelFor(0, P, threads, [&](int64_t begin, int64_t end, int) {
    for (int64_t p = begin; p < end; ++p) {
      const int64_t n = offsets[p + 1] - offsets[p];
      if (n <= 0) continue;
      if (n > (1 << 24)) throw std::invalid_argument("ComputeIntegerMeans: track too long");
      const int64_t row = out.offsets[p];
      MeanOfRange(observations, offsets[p], offsets[p + 1],
                  out.descriptor.data() + row * kDescriptorDim);
      out.point_index[row] = static_cast<int32_t>(p);
      out.num_observations[row] = static_cast<int32_t>(n);
    }
  });
  return out;
}

PointDescriptors ComputeIntegerMeansPerWord(const std::vector<int64_t>& offsets,
                                            const DescriptorMatrix& observations,
                                            const std::vector<int32_t>& observation_words,
                                            int threads) {
  CheckInputs(offsets, observations);
  if (static_cast<int64_t>(observation_words.size()) != observations.rows()) {
    throw std::invalid_argument("ComputeIntegerMeansPerWord: one word per observation needed");
  }
  const int64_t P = static_cast<int64_t>(offsets.size()) - 1;
  // (word, observation) pairs of point p, sorted by word then observation.
  auto sorted_pairs = [&](int64_t p, std::vector<std::pair<int32_t, int64_t>>* pairs) {
    pairs->clear();
    for (int64_t o = offsets[p]; o < offsets[p + 1]; ++o) {
      pairs->emplace_back(observation_words[o], o);
    }
    std::sort(pairs->begin(), pairs->end());
  };
  std::vector<int64_t> counts(P, 0);
  ParallelFor(0, P, threads, [&](int64_t begin, int64_t end, int) {
    std::vector<std::pair<int32_t, int64_t>> pairs;
    for (int64_t p = begin; p < end; ++p) {
      sorted_pairs(p, &pairs);
      for (size_t i = 0; i < pairs.size(); ++i) {
        if (i == 0 || pairs[i].first != pairs[i - 1].first) ++counts[p];
      }
    }
  });
  PointDescriptors out;
  out.mode = DescriptorMode::kIntegerMeanPerWord;
  out.offsets.resize(P + 1);
  out.offsets[0] = 0;
  for (int64_t p = 0; p < P; ++p) out.offsets[p + 1] = out.offsets[p] + counts[p];
  const int64_t D = out.offsets[P];
  out.descriptor.resize(D, kDescriptorDim);
  out.point_index.resize(D);
  out.num_observations.resize(D);
  out.word.resize(D);
  ParallelFor(0, P, threads, [&](int64_t begin, int64_t end, int) {
    std::vector<std::pair<int32_t, int64_t>> pairs;
    std::vector<const uint8_t*> rows;
    for (int64_t p = begin; p < end; ++p) {
      sorted_pairs(p, &pairs);
      int64_t row = out.offsets[p];
      for (size_t i = 0; i < pairs.size();) {
        size_t j = i;
        rows.clear();
        while (j < pairs.size() && pairs[j].first == pairs[i].first) {
          rows.push_back(observations.data() + pairs[j].second * kDescriptorDim);
          ++j;
        }
        IntegerMean(rows.data(), static_cast<int64_t>(rows.size()),
                    out.descriptor.data() + row * kDescriptorDim);
        out.point_index[row] = static_cast<int32_t>(p);
        out.num_observations[row] = static_cast<int32_t>(rows.size());
        out.word[row] = pairs[i].first;
        ++row;
        i = j;
      }
    }
  });
  return out;
}

void PointDescriptors::Validate(const std::string& source) const {
  auto fail = [&](const std::string& what) { throw InputError("'" + source + "': " + what); };
  const int64_t D = size();
  if (offsets.empty() || offsets.front() != 0 || offsets.back() != D) {
    fail("points/offsets must start at 0 and end at the number of descriptors " +
         std::to_string(D));
  }
  if (descriptor.rows() != D || static_cast<int64_t>(num_observations.size()) != D ||
      static_cast<int64_t>(word.size()) != D) {
    fail("descriptors/* datasets differ in length");
  }
  const int64_t P = num_points();
  for (int64_t p = 0; p < P; ++p) {
    if (offsets[p + 1] < offsets[p]) fail("points/offsets decreases at " + std::to_string(p + 1));
    for (int64_t r = offsets[p]; r < offsets[p + 1]; ++r) {
      if (point_index[r] != p) {
        fail("descriptors/point_index[" + std::to_string(r) +
             "] = " + std::to_string(point_index[r]) + " disagrees with points/offsets (point " +
             std::to_string(p) + ")");
      }
      if (num_observations[r] < 1) {
        fail("descriptors/num_observations[" + std::to_string(r) + "] < 1");
      }
      if (mode == DescriptorMode::kIntegerMean && word[r] != -1) {
        fail("descriptors/word must be -1 in integer_mean mode");
      }
      if (mode == DescriptorMode::kIntegerMeanPerWord &&
          (word[r] < 0 || (r > offsets[p] && word[r] <= word[r - 1]))) {
        fail("descriptors/word of point " + std::to_string(p) +
             " must be >= 0 and strictly increasing in integer_mean_per_word mode");
      }
    }
  }
}

}  // namespace hybridmap
