#pragma once
// Run-time CPU feature checks shared by the kernels' SIMD dispatch (private to kernels/).
// Dispatch is by a plain branch, not by ifunc resolvers (target_clones), which run before
// the sanitizer runtimes initialise. Both respect the cap of dangermap/kernels/simd.hpp.

#include "dangermap/kernels/simd.hpp"

namespace dangermap::kernels::detail {

/// True when the kernels may use AVX2.
inline bool haveAvx2() noexcept { return simdLevel() >= SimdLevel::kAvx2; }

/// True when the kernels may use AVX-512 (F, DQ, BW, VL).
inline bool haveAvx512() noexcept { return simdLevel() >= SimdLevel::kAvx512; }

}  // namespace dangermap::kernels::detail
