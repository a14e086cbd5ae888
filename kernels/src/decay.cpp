#include "dangermap/kernels/decay.hpp"

#include <cmath>
#include <cstdint>
#include <cstring>

namespace dangermap::kernels {
namespace {

// ln(x) for x in (0, 1] without a libm call, so the loop vectorises: split x = m·2^e with
// m in [sqrt(1/2), sqrt(2)), then ln(m) = 2·atanh(s), s = (m − 1)/(m + 1), by an odd series
// in s. |s| < 0.1716, so terms to s^11 leave a relative error below 1e-8 before rounding.
inline float fastLog(float x) {
  std::uint32_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  int e = static_cast<int>((bits >> 23) & 0xFF) - 127;
  bits = (bits & 0x007FFFFFu) | 0x3F800000u;  // m in [1, 2)
  float m;
  std::memcpy(&m, &bits, sizeof m);
  // Move m into [sqrt(1/2), sqrt(2)).
  const bool big = m > 1.41421356f;
  m = big ? m * 0.5f : m;
  e = big ? e + 1 : e;
  const float s = (m - 1.0f) / (m + 1.0f);
  const float s2 = s * s;
  float p = 1.0f / 11.0f;
  p = p * s2 + 1.0f / 9.0f;
  p = p * s2 + 1.0f / 7.0f;
  p = p * s2 + 1.0f / 5.0f;
  p = p * s2 + 1.0f / 3.0f;
  p = p * s2 + 1.0f;
  return 2.0f * s * p + static_cast<float>(e) * 0.69314718056f;
}

}  // namespace

std::size_t decayCosts(float* cost, const float* dt_s, std::size_t n, float alpha,
                       float floor) noexcept {
  std::size_t zeroed = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const float c = cost[i];
    const float next = c + fastLog(c) * (dt_s[i] * alpha);  // Eq. 1
    const bool gone = !(next > floor) || !(next > 0.0f);
    cost[i] = gone ? 0.0f : next;
    zeroed += gone ? 1u : 0u;
  }
  return zeroed;
}

std::size_t decayCostsReference(float* cost, const float* dt_s, std::size_t n, float alpha,
                                float floor) noexcept {
  std::size_t zeroed = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double c = cost[i];
    const double next = c + std::log(c) * (static_cast<double>(dt_s[i]) * alpha);  // Eq. 1
    const float next_f = static_cast<float>(next);
    if (!(next_f > floor) || !(next_f > 0.0f)) {
      cost[i] = 0.0f;
      ++zeroed;
    } else {
      cost[i] = next_f;
    }
  }
  return zeroed;
}

double decayTimeSeconds(double alpha, double dt_s, double floor) noexcept {
  if (!(alpha > 0.0) || !(dt_s > 0.0)) return INFINITY;
  double c = static_cast<double>(kOccupiedCost);
  double t = 0.0;
  while (c > floor && c > 0.0) {
    c += std::log(c) * dt_s * alpha;  // Eq. 1
    t += dt_s;
  }
  return t;
}

}  // namespace dangermap::kernels
