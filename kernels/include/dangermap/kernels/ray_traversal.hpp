#pragma once
/// @file
/// Exact voxel traversal of a ray (Amanatides & Woo 3D-DDA) giving the same keys, in the
/// same order, as OctoMap's `OcTreeBaseImpl::computeRayKeys`: the origin voxel first, every
/// voxel the segment crosses, the end voxel excluded; nothing when origin and end share a
/// voxel. The arithmetic follows OctoMap's types (float direction and length, double
/// boundaries) so that ties resolve identically.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// Precomputed resolution constants for the traversal.
struct Grid {
  double resolution = 0.05;      ///< voxel edge, metres
  double inv_resolution = 20.0;  ///< 1 / resolution
  explicit Grid(double res = 0.05) : resolution(res), inv_resolution(1.0 / res) {}
};

/// Calls `visit(const VoxelKey&)` for every key OctoMap's computeRayKeys would return for
/// the segment origin → end, in order. Inline so that the visitor is fused into the loop.
/// Returns the number of keys visited.
template <typename Visitor>
inline std::size_t forEachRayKey(const Eigen::Vector3f& origin, const Eigen::Vector3f& end,
                                 const Grid& grid, Visitor&& visit) noexcept {
  const VoxelKey key_origin{coordToIndex(origin.x(), grid.inv_resolution),
                            coordToIndex(origin.y(), grid.inv_resolution),
                            coordToIndex(origin.z(), grid.inv_resolution)};
  const VoxelKey key_end{coordToIndex(end.x(), grid.inv_resolution),
                         coordToIndex(end.y(), grid.inv_resolution),
                         coordToIndex(end.z(), grid.inv_resolution)};
  if (key_origin == key_end) return 0;
  visit(key_origin);
  std::size_t visited = 1;

  Eigen::Vector3f direction = end - origin;
  const float length = direction.norm();
  direction /= length;

  std::int32_t current[3] = {key_origin.x, key_origin.y, key_origin.z};
  const std::int32_t target[3] = {key_end.x, key_end.y, key_end.z};
  int step[3];
  double t_max[3];
  double t_delta[3];
  for (int i = 0; i < 3; ++i) {
    const float d = direction[i];
    step[i] = d > 0.0f ? 1 : (d < 0.0f ? -1 : 0);
    if (step[i] != 0) {
      double border = indexToCoord(current[i], grid.resolution);
      border += static_cast<float>(step[i] * grid.resolution * 0.5);
      t_max[i] = (border - origin[i]) / d;
      t_delta[i] = grid.resolution / std::fabs(d);
    } else {
      t_max[i] = std::numeric_limits<double>::max();
      t_delta[i] = std::numeric_limits<double>::max();
    }
  }

  while (true) {
    int dim;
    if (t_max[0] < t_max[1]) {
      dim = t_max[0] < t_max[2] ? 0 : 2;
    } else {
      dim = t_max[1] < t_max[2] ? 1 : 2;
    }
    current[dim] += step[dim];
    t_max[dim] += t_delta[dim];
    if (current[0] == target[0] && current[1] == target[1] && current[2] == target[2]) break;
    const double dist_from_origin = std::min(std::min(t_max[0], t_max[1]), t_max[2]);
    if (dist_from_origin > length) break;
    visit(VoxelKey{current[0], current[1], current[2]});
    ++visited;
  }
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

/// Every voxel the segment a → b passes through (end voxels included) with the length of
/// the segment inside it, in order; the lengths sum to |b − a| (within rounding). Used for
/// the Eq. 4 trajectory cost. Appends to `out`.
void segmentVoxelSpans(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Grid& grid,
                       std::vector<VoxelSpan>& out);

}  // namespace dangermap::kernels
