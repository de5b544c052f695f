// Portable random draws: the same numbers on every platform and standard
// library (std::uniform_real_distribution is implementation-defined).
#pragma once

#include <cstdint>
#include <random>

namespace hybridmap {

// Uniform double in [0, 1) from the top 53 bits of one draw.
inline double Uniform01(std::mt19937_64* rng) {
  return ((*rng)() >> 11) * (1.0 / 9007199254740992.0);
}

}  // namespace hybridmap
