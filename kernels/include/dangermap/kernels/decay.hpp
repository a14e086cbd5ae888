#pragma once
/// @file
/// The danger-cost decay of the paper's Eq. 1, C ← C + ln(C)·Δt·α, batched over arrays.

#include <cstddef>

namespace dangermap::kernels {

/// The cost a voxel is reset to when it is seen occupied (Eq. 1).
inline constexpr float kOccupiedCost = 0.999f;

/// One decay step for `n` voxels: cost[i] ← cost[i] + ln(cost[i])·dt_s[i]·alpha, and costs
/// that end below `floor` (or at or below 0) become exactly 0. Vectorised (a polynomial
/// logarithm, |error| < 2e-7 relative to std::log for costs in (0, 1]); inputs must be in
/// (0, 1]. Returns the number of voxels that reached 0.
std::size_t decayCosts(float* cost, const float* dt_s, std::size_t n, float alpha,
                       float floor) noexcept;

/// Plain scalar reference of `decayCosts` using std::log in double precision.
std::size_t decayCostsReference(float* cost, const float* dt_s, std::size_t n, float alpha,
                                float floor) noexcept;

/// Time for a cost of 0.999 to reach 0 when Eq. 1 is applied every `dt_s` seconds
/// (iterating in double precision until C <= floor); the continuous limit as dt → 0 is
/// |li(0.999)|/α ≈ 21.10 s at α = 0.3.
double decayTimeSeconds(double alpha, double dt_s, double floor = 0.0) noexcept;

}  // namespace dangermap::kernels
