#include "dangermap/kernels/simd.hpp"

#include <atomic>
#include <cstdlib>
#include <cstring>

#include "cpu_features.hpp"

namespace dangermap::kernels {
namespace {

SimdLevel detect() noexcept {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") != 0 && __builtin_cpu_supports("avx512dq") != 0 &&
      __builtin_cpu_supports("avx512bw") != 0 && __builtin_cpu_supports("avx512vl") != 0) {
    return SimdLevel::kAvx512;
  }
  if (__builtin_cpu_supports("avx2") != 0) return SimdLevel::kAvx2;
#endif
  return SimdLevel::kPortable;
}

// The cap from DANGERMAP_SIMD; an unknown value leaves the CPU's level.
SimdLevel fromEnvironment() noexcept {
  const char* v = std::getenv("DANGERMAP_SIMD");
  if (v == nullptr) return SimdLevel::kAvx512;
  if (std::strcmp(v, "portable") == 0) return SimdLevel::kPortable;
  if (std::strcmp(v, "avx2") == 0) return SimdLevel::kAvx2;
  return SimdLevel::kAvx512;
}

std::atomic<int>& cap() noexcept {
  static std::atomic<int> value{static_cast<int>(fromEnvironment())};
  return value;
}

}  // namespace

SimdLevel cpuSimdLevel() noexcept {
  static const SimdLevel level = detect();
  return level;
}

SimdLevel simdLevel() noexcept {
  const int c = cap().load(std::memory_order_relaxed);
  const int cpu = static_cast<int>(cpuSimdLevel());
  return static_cast<SimdLevel>(c < cpu ? c : cpu);
}

SimdLevel capSimdLevel(SimdLevel max) noexcept {
  return static_cast<SimdLevel>(cap().exchange(static_cast<int>(max), std::memory_order_relaxed));
}

const char* toString(SimdLevel level) noexcept {
  switch (level) {
    case SimdLevel::kPortable:
      return "portable";
    case SimdLevel::kAvx2:
      return "avx2";
    case SimdLevel::kAvx512:
      return "avx512";
  }
  return "portable";
}

}  // namespace dangermap::kernels
