#pragma once
/// @file
/// Private to dangermap_hw: counter-based random numbers for the depth noise. Every draw
/// is a pure function of (seed, frame index, pixel, draw number), which is what makes a
/// rendered frame independent of the thread count and of the rendering order.

#include <cmath>
#include <cstdint>

namespace dangermap::hw::sim::detail {

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mix.
inline std::uint64_t mix64(std::uint64_t z) noexcept {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// Key of one frame's noise field.
inline std::uint64_t frameNoiseKey(std::uint64_t seed, std::uint64_t frame_index) noexcept {
  return mix64(mix64(seed ^ 0x6A09E667F3BCC909ull) + 0x9E3779B97F4A7C15ull * (frame_index + 1));
}

/// Probability in each tail of the normal distribution outside the central region of
/// Acklam's approximation.
inline constexpr double kNormalTail = 0.02425;

/// Rational approximation of Φ⁻¹(p) on the central region |p − 0.5| < 0.5 − kNormalTail
/// (Acklam; relative error < 1.2e-9). Branch-free, so lane loops vectorise.
inline double normalQuantileCentral(double p) noexcept {
  constexpr double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,  -2.759285104469687e+02,
                          1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  constexpr double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                          6.680131188771972e+01, -1.328068155288572e+01};
  const double q = p - 0.5;
  const double r = q * q;
  return (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
         (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
}

/// Standard normal quantile Φ⁻¹(p) for p in (0, 1): Acklam's rational approximation
/// (relative error < 1.2e-9), cheaper than Box–Muller (no transcendental call in the
/// central 95 % of draws).
inline double normalQuantile(double p) noexcept {
  constexpr double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                          -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  constexpr double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                          3.754408661907416e+00};
  if (p > kNormalTail && p < 1.0 - kNormalTail) return normalQuantileCentral(p);
  const double tail = p <= kNormalTail ? p : 1.0 - p;
  const double q = std::sqrt(-2.0 * std::log(tail));
  const double x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
                   ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
  return p <= kNormalTail ? x : -x;
}

/// Draw `k` (0, 1, 2, …) of pixel `pixel` in the frame keyed `frame_key`: 64 random bits.
/// SplitMix64 streams, one per pixel, so every draw is independent of all others.
inline std::uint64_t pixelDraw(std::uint64_t frame_key, std::uint64_t pixel,
                               std::uint64_t k) noexcept {
  return mix64((frame_key ^ (pixel * 0xD1B54A32D192ED03ull)) + (k + 1) * 0x9E3779B97F4A7C15ull);
}

/// A uniform in the open interval (0, 1) from the top 31 bits of a draw (31 bits convert
/// through int32, which vectorises; the normal tails then reach ±6.2σ).
inline double uniformFromDraw(std::uint64_t bits) noexcept {
  return (static_cast<double>(static_cast<std::int32_t>(bits >> 33)) + 0.5) * 0x1.0p-31;
}

}  // namespace dangermap::hw::sim::detail
