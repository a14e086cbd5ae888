#pragma once
/// @file
/// Which instruction set the kernels' SIMD paths use. Every kernel with a SIMD path picks, at
/// run time, the widest of AVX-512, AVX2 and portable code that the CPU executes and the cap
/// allows. The cap lets tests and benchmarks compare the paths on one machine; users can set
/// it with the environment variable `DANGERMAP_SIMD` (`portable`, `avx2` or `avx512`), read
/// once, on the first kernel call. Every path gives the same results.

namespace dangermap::kernels {

/// The instruction sets, narrowest first.
enum class SimdLevel : int {
  kPortable = 0,  ///< no x86 extension beyond the build's baseline
  kAvx2 = 1,      ///< AVX2
  kAvx512 = 2,    ///< AVX-512 F, DQ, BW and VL
};

/// The widest level this CPU executes.
SimdLevel cpuSimdLevel() noexcept;

/// The level the kernels use now: the CPU's, or the cap when it is lower.
SimdLevel simdLevel() noexcept;

/// Caps the level (the CPU's own level when `max` is wider); returns the previous cap.
/// Not for use while kernels run on other threads.
SimdLevel capSimdLevel(SimdLevel max) noexcept;

/// "portable", "avx2" or "avx512".
const char* toString(SimdLevel level) noexcept;

/// Caps the level (capSimdLevel) for its lifetime and restores the previous cap after.
class ScopedSimdCap {
 public:
  explicit ScopedSimdCap(SimdLevel level) noexcept : previous_(capSimdLevel(level)) {}
  ~ScopedSimdCap() { capSimdLevel(previous_); }
  ScopedSimdCap(const ScopedSimdCap&) = delete;
  ScopedSimdCap& operator=(const ScopedSimdCap&) = delete;

 private:
  SimdLevel previous_;
};

}  // namespace dangermap::kernels
