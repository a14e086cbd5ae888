#pragma once
// Run-time CPU feature checks shared by the kernels' SIMD dispatch (private to kernels/).
// Dispatch is by a plain branch, not by ifunc resolvers (target_clones), which run before
// the sanitizer runtimes initialise.

namespace dangermap::kernels::detail {

/// True when the CPU executes AVX2 (checked once).
inline bool haveAvx2() noexcept {
#if defined(__x86_64__) || defined(__i386__)
  static const bool have = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0;
  }();
  return have;
#else
  return false;
#endif
}

}  // namespace dangermap::kernels::detail
