#pragma once
// Runs kernel tests at every SIMD level this CPU has (dangermap/kernels/simd.hpp), so that
// the AVX2 path stays checked on an AVX-512 machine.

#include <vector>

#include "dangermap/kernels/simd.hpp"

namespace dangermap::test {

/// Portable, then AVX2 and AVX-512 when the CPU executes them.
inline std::vector<kernels::SimdLevel> simdLevelsOnThisCpu() {
  std::vector<kernels::SimdLevel> out;
  for (int l = 0; l <= static_cast<int>(kernels::cpuSimdLevel()); ++l) {
    out.push_back(static_cast<kernels::SimdLevel>(l));
  }
  return out;
}

/// Caps the kernels' SIMD level for its lifetime.
using kernels::ScopedSimdCap;

}  // namespace dangermap::test
