#pragma once
/// @file
/// Exact voxel traversal of a ray (Amanatides & Woo 3D-DDA) giving the same keys, in the
/// same order, as OctoMap's `OcTreeBaseImpl::computeRayKeys`: the origin voxel first, every
/// voxel the segment crosses, the end voxel excluded; nothing when origin and end share a
/// voxel. The arithmetic follows OctoMap's types (float direction and length, double
/// boundaries) so that ties resolve identically.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <vector>

#include "dangermap/kernels/types.hpp"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace dangermap::kernels {

/// Precomputed resolution constants for the traversal.
struct Grid {
  double resolution = 0.05;      ///< voxel edge, metres
  double inv_resolution = 20.0;  ///< 1 / resolution
  explicit Grid(double res = 0.05) : resolution(res), inv_resolution(1.0 / res) {}
};

namespace detail {

/// OctoMap's `coordToKeyChecked` for one axis: whether floor(c / res) is a valid 16-level
/// key, i.e. in [-32768, 32767] as a dangermap index. False for NaN and infinities.
inline bool octomapIndexInRange(double c, double inv_resolution) noexcept {
  const double scaled = std::floor(inv_resolution * c);
  return scaled >= -static_cast<double>(kOctomapKeyOffset) &&
         scaled < static_cast<double>(kOctomapKeyOffset);
}

/// Length of `d` as OctoMap's point3d::norm computes it: squares summed left to right in
/// float, square root in double, rounded to float. Eigen's norm() sums in another order and
/// differs by one ulp on about one vector in eight, which can flip a tie in the DDA.
inline float octomapLength(const Eigen::Vector3f& d) noexcept {
  const float squared = d.x() * d.x() + d.y() * d.y() + d.z() * d.z();
  return static_cast<float>(std::sqrt(static_cast<double>(squared)));
}

/// The traversal state both variants share, initialised exactly as computeRayKeys does.
struct RayStart {
  VoxelKey origin;
  VoxelKey end;
  float length = 0.0f;
  int step[3] = {0, 0, 0};
  double t_max[3] = {0.0, 0.0, 0.0};
  double t_delta[3] = {0.0, 0.0, 0.0};
};

/// Fills `start`; returns false when computeRayKeys gives no keys (an endpoint outside
/// OctoMap's key range, or both endpoints in one voxel).
inline bool initRay(const Eigen::Vector3f& origin, const Eigen::Vector3f& end, const Grid& grid,
                    RayStart& start) noexcept {
  const double inv = grid.inv_resolution;
  for (int i = 0; i < 3; ++i) {
    if (!octomapIndexInRange(origin[i], inv) || !octomapIndexInRange(end[i], inv)) return false;
  }
  start.origin = pointToKey(origin.cast<double>(), inv);
  start.end = pointToKey(end.cast<double>(), inv);
  if (start.origin == start.end) return false;

  Eigen::Vector3f direction = end - origin;
  start.length = octomapLength(direction);
  direction /= start.length;
  const std::int32_t key[3] = {start.origin.x, start.origin.y, start.origin.z};
  for (int i = 0; i < 3; ++i) {
    const float d = direction[i];
    start.step[i] = d > 0.0f ? 1 : (d < 0.0f ? -1 : 0);
    if (start.step[i] != 0) {
      // The float rounding of the half-voxel offset is OctoMap's; it decides ties.
      double border = indexToCoord(key[i], grid.resolution);
      border += static_cast<float>(start.step[i] * grid.resolution * 0.5);
      start.t_max[i] = (border - origin[i]) / d;
      start.t_delta[i] = grid.resolution / std::fabs(d);
    } else {
      start.t_max[i] = std::numeric_limits<double>::max();
      start.t_delta[i] = std::numeric_limits<double>::max();
    }
  }
  return true;
}

/// The axis computeRayKeys steps along next: the smallest t_max, ties going to the higher
/// axis (y over x, z over both).
inline int nextAxis(const double t_max[3]) noexcept {
  const int lower = t_max[0] < t_max[1] ? 0 : 1;
  return t_max[lower] < t_max[2] ? lower : 2;
}

}  // namespace detail

/// Calls `visit(const VoxelKey&)` for every key OctoMap's computeRayKeys would return for
/// the segment origin → end, in order. Inline so that the visitor is fused into the loop.
/// Returns the number of keys visited. Like OctoMap it visits nothing when an endpoint lies
/// outside the 16-level key range (±32768 voxels, ±1638.4 m at 5 cm) or is NaN/infinite.
/// One deliberate difference: when |end − origin| underflows to 0 in float but the endpoints
/// straddle a voxel face (coordinates within ~1e-19 of it), OctoMap's loop never ends on a
/// diagonal; this visits the origin key only, which is OctoMap's answer when one axis
/// straddles. This is the plain reference; `forEachRayKeyFast` is the tuned loop.
template <typename Visitor>
inline std::size_t forEachRayKey(const Eigen::Vector3f& origin, const Eigen::Vector3f& end,
                                 const Grid& grid, Visitor&& visit) noexcept {
  detail::RayStart ray;
  if (!detail::initRay(origin, end, grid, ray)) return 0;
  visit(ray.origin);
  if (!(ray.length > 0.0f)) return 1;
  std::size_t visited = 1;

  std::int32_t current[3] = {ray.origin.x, ray.origin.y, ray.origin.z};
  const std::int32_t target[3] = {ray.end.x, ray.end.y, ray.end.z};
  while (true) {
    const int dim = detail::nextAxis(ray.t_max);
    current[dim] += ray.step[dim];
    ray.t_max[dim] += ray.t_delta[dim];
    if (current[0] == target[0] && current[1] == target[1] && current[2] == target[2]) break;
    // Rounding can carry the walk past the end voxel; OctoMap stops once the next face
    // lies beyond the segment.
    const double dist_from_origin = std::min(std::min(ray.t_max[0], ray.t_max[1]), ray.t_max[2]);
    if (dist_from_origin > ray.length) break;
    visit(VoxelKey{current[0], current[1], current[2]});
    ++visited;
  }
  return visited;
}

/// Same keys, same order and same return value as `forEachRayKey` (checked key for key
/// against OctoMap in the tests), from a loop tuned for latency: the axis is chosen from three
/// independent comparisons and applied with masks instead of branches (SSE2 on x86-64, a
/// plain fallback elsewhere), and one counter test replaces the three-axis key comparison.
template <typename Visitor>
inline std::size_t forEachRayKeyFast(const Eigen::Vector3f& origin, const Eigen::Vector3f& end,
                                     const Grid& grid, Visitor&& visit) noexcept {
  detail::RayStart ray;
  if (!detail::initRay(origin, end, grid, ray)) return 0;
  visit(ray.origin);
  if (!(ray.length > 0.0f)) return 1;
  std::size_t visited = 1;

  std::int32_t x = ray.origin.x, y = ray.origin.y, z = ray.origin.z;
  const std::int32_t sx = ray.step[0], sy = ray.step[1], sz = ray.step[2];
  const double length = ray.length;
  // Each step moves one axis towards the end key until some axis passes it, after which the
  // end key is out of reach: the walk is at the end key only after exactly this many steps.
  std::int64_t steps_to_end = std::abs(std::int64_t{ray.end.x} - x) +
                              std::abs(std::int64_t{ray.end.y} - y) +
                              std::abs(std::int64_t{ray.end.z} - z);
  // detail::nextAxis is x if tx < ty and tx < tz, else y if ty < tz, else z; the masked
  // additions add exactly 0 to the axes not taken, so every t_max sum is OctoMap's.
#if defined(__SSE2__)
  __m128d tx = _mm_set_sd(ray.t_max[0]), ty = _mm_set_sd(ray.t_max[1]),
          tz = _mm_set_sd(ray.t_max[2]);
  const __m128d dx = _mm_set_sd(ray.t_delta[0]), dy = _mm_set_sd(ray.t_delta[1]),
                dz = _mm_set_sd(ray.t_delta[2]);
  while (true) {
    const __m128d x_below_y = _mm_cmplt_sd(tx, ty);
    const __m128d take_x = _mm_and_pd(x_below_y, _mm_cmplt_sd(tx, tz));
    const __m128d take_y = _mm_andnot_pd(x_below_y, _mm_cmplt_sd(ty, tz));
    const __m128d take_x_or_y = _mm_or_pd(take_x, take_y);
    tx = _mm_add_sd(tx, _mm_and_pd(take_x, dx));
    ty = _mm_add_sd(ty, _mm_and_pd(take_y, dy));
    tz = _mm_add_sd(tz, _mm_andnot_pd(take_x_or_y, dz));
    const std::int32_t bit_x = _mm_movemask_pd(take_x) & 1;
    const std::int32_t bit_y = _mm_movemask_pd(take_y) & 1;
    x += sx & -bit_x;
    y += sy & -bit_y;
    z += sz & -(1 - bit_x - bit_y);
    if (--steps_to_end == 0 && x == ray.end.x && y == ray.end.y && z == ray.end.z) break;
    if (_mm_cvtsd_f64(_mm_min_sd(_mm_min_sd(tx, ty), tz)) > length) break;
    visit(VoxelKey{x, y, z});
    ++visited;
  }
#else
  double tx = ray.t_max[0], ty = ray.t_max[1], tz = ray.t_max[2];
  const double dx = ray.t_delta[0], dy = ray.t_delta[1], dz = ray.t_delta[2];
  while (true) {
    const bool x_below_y = tx < ty;
    const bool take_x = x_below_y && tx < tz;
    const bool take_y = !x_below_y && ty < tz;
    const bool take_z = !take_x && !take_y;
    x += take_x ? sx : 0;
    y += take_y ? sy : 0;
    z += take_z ? sz : 0;
    tx += take_x ? dx : 0.0;
    ty += take_y ? dy : 0.0;
    tz += take_z ? dz : 0.0;
    if (--steps_to_end == 0 && x == ray.end.x && y == ray.end.y && z == ray.end.z) break;
    if (std::min(std::min(tx, ty), tz) > length) break;
    visit(VoxelKey{x, y, z});
    ++visited;
  }
#endif
  return visited;
}

/// Appends computeRayKeys-equivalent keys of origin → end to `out` (not cleared).
inline void computeRayKeys(const Eigen::Vector3f& origin, const Eigen::Vector3f& end,
                           const Grid& grid, std::vector<VoxelKey>& out) {
  forEachRayKey(origin, end, grid, [&](const VoxelKey& k) { out.push_back(k); });
}

/// One voxel crossed by a segment and the length of the segment inside it.
struct VoxelSpan {
  VoxelKey key;
  double length_m = 0.0;
};

/// The walk of `segmentVoxelSpans` without its checks or its list: visit(key, length_m) for
/// every span in order. key_a and key_b are the voxels holding a and b, length is |b − a|.
/// Endpoints must be finite and within 2^30 voxels. For callers that fold the spans as they
/// go (the Eq. 4 cost), with the same arithmetic and so the same spans.
template <typename Visit>
inline void forEachSegmentSpan(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                               double resolution, const VoxelKey& key_a, const VoxelKey& key_b,
                               double length, Visit&& visit) {
  if (key_a == key_b) {
    visit(key_a, length);
    return;
  }
  // The walk is driven by the keys: each axis takes exactly |key_b − key_a| steps, so it
  // ends in key_b whatever the rounding of the face parameters. Those only order the steps
  // and give the lengths; each is computed from its face directly (no accumulated drift) and
  // clamped to be non-decreasing within [0, 1].
  const Eigen::Vector3d d = b - a;
  std::int32_t current[3] = {key_a.x, key_a.y, key_a.z};
  const std::int32_t target[3] = {key_b.x, key_b.y, key_b.z};
  int step[3];
  std::int64_t remaining[3];
  double t_next[3];
  const auto faceParameter = [&](int axis) {
    const std::int32_t face = step[axis] > 0 ? current[axis] + 1 : current[axis];
    return (face * resolution - a[axis]) / d[axis];
  };
  for (int i = 0; i < 3; ++i) {
    const std::int64_t diff = std::int64_t{target[i]} - current[i];
    step[i] = diff > 0 ? 1 : (diff < 0 ? -1 : 0);
    remaining[i] = std::abs(diff);
    // A key difference implies a coordinate difference of the same sign, so d[i] != 0.
    t_next[i] = remaining[i] > 0 ? faceParameter(i) : std::numeric_limits<double>::infinity();
  }
  double t_prev = 0.0;
  double s_prev = 0.0;  // distance from a to the entry of the current voxel, metres
  bool first = true;
  while (remaining[0] + remaining[1] + remaining[2] > 0) {
    int axis = 0;
    if (t_next[1] < t_next[axis]) axis = 1;
    if (t_next[2] < t_next[axis]) axis = 2;
    const double t = std::clamp(t_next[axis], t_prev, 1.0);
    const double s = t * length;
    // A zero-length piece is a corner or edge passed exactly (or a start on a face moving
    // away from it): only the voxel holding a is kept then, as an end voxel.
    if (s > s_prev || first) {
      visit(VoxelKey{current[0], current[1], current[2]}, s - s_prev);
      s_prev = s;
    }
    first = false;
    t_prev = t;
    current[axis] += step[axis];
    --remaining[axis];
    t_next[axis] =
        remaining[axis] > 0 ? faceParameter(axis) : std::numeric_limits<double>::infinity();
  }
  visit(key_b, length - s_prev);
}

/// Every voxel the segment a → b passes through (end voxels included) with the length of
/// the segment inside it, in order; the lengths sum to |b − a| (within rounding). Exact
/// Amanatides–Woo in double precision on the voxels [k·res, (k+1)·res). The first span is
/// always the voxel holding a and the last the voxel holding b (one span when they agree,
/// so a zero-length segment gives one span of length 0); either may have length 0 when its
/// point lies on a face. Voxels the segment only touches, at an edge or corner passed
/// exactly, are left out. Used for the Eq. 4 trajectory cost. Appends to `out`. Throws
/// dangermap::Error for a non-finite endpoint, one beyond 2^30 voxels, or a bad resolution.
void segmentVoxelSpans(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Grid& grid,
                       std::vector<VoxelSpan>& out);

}  // namespace dangermap::kernels
