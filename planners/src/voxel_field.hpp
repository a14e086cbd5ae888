#pragma once
// Dense voxel boxes around the robot, shared by the collision checker and the trajectory
// cost: a direct-mapped copy of a set of voxels of the hashed map, and a field holding, per
// cell, a lower bound on the distance from any point of the cell to any marked voxel.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::planners::detail {

/// An axis-aligned box of voxels [min, min + n) of edge `resolution`, voxel k covering
/// [k·res, (k+1)·res) on every axis (the map's keys).
class VoxelRegion {
 public:
  VoxelRegion() = default;
  /// Every voxel with a point of the cube [−half_extent, half_extent]³ in it.
  VoxelRegion(double half_extent_m, double resolution_m)
      : resolution_(resolution_m), inv_resolution_(1.0 / resolution_m) {
    const auto lo = kernels::coordToIndex(-half_extent_m, inv_resolution_);
    const auto hi = kernels::coordToIndex(half_extent_m, inv_resolution_);
    min_ = {lo, lo, lo};
    n_ = hi - lo + 1;
  }
  double resolution() const noexcept { return resolution_; }
  double invResolution() const noexcept { return inv_resolution_; }
  int n() const noexcept { return n_; }
  std::size_t cellCount() const noexcept {
    return static_cast<std::size_t>(n_) * static_cast<std::size_t>(n_) *
           static_cast<std::size_t>(n_);
  }
  kernels::VoxelKey minKey() const noexcept { return min_; }
  /// Linear index of key k, or −1 outside.
  std::int64_t index(const kernels::VoxelKey& k) const noexcept {
    const auto x = static_cast<std::uint32_t>(k.x - min_.x);
    const auto y = static_cast<std::uint32_t>(k.y - min_.y);
    const auto z = static_cast<std::uint32_t>(k.z - min_.z);
    const auto n = static_cast<std::uint32_t>(n_);
    if (x >= n || y >= n || z >= n) return -1;
    return static_cast<std::int64_t>(x) +
           static_cast<std::int64_t>(n) *
               (static_cast<std::int64_t>(y) + static_cast<std::int64_t>(n) * z);
  }
  /// Linear index of the cell holding p, or −1 outside (and for NaN).
  std::int64_t indexOf(const Eigen::Vector3d& p) const noexcept {
    if (!p.allFinite()) return -1;
    return index(kernels::pointToKey(p, inv_resolution_));
  }
  std::int64_t indexOfCell(int x, int y, int z) const noexcept {
    return static_cast<std::int64_t>(x) +
           static_cast<std::int64_t>(n_) *
               (static_cast<std::int64_t>(y) + static_cast<std::int64_t>(n_) * z);
  }

 private:
  double resolution_ = 0.05;
  double inv_resolution_ = 20.0;
  kernels::VoxelKey min_{0, 0, 0};
  int n_ = 0;
};

/// For every cell c of `region`, a lower bound on the distance from any point of c to any
/// marked voxel (the voxels' closed boxes): the gap between the two boxes,
/// res·‖max(|c − o| − 1, 0)‖ over marked o within Chebyshev distance `radius_cells`, capped
/// at radius_cells·res (every marked voxel farther away is at least that far). 0 on marked
/// cells and their neighbours. Only marked cells with an unmarked face neighbour are
/// stamped: an outside cell's nearest marked voxel can always be taken on the surface.
inline std::vector<float> gapField(const VoxelRegion& region,
                                   const std::vector<std::uint8_t>& marked, int radius_cells) {
  const int n = region.n();
  const double res = region.resolution();
  const auto cap = static_cast<float>(radius_cells * res);
  std::vector<float> gap(region.cellCount(), cap);
  // Distances of the stamp by offset, computed once.
  const int w = 2 * radius_cells + 1;
  std::vector<float> stamp(static_cast<std::size_t>(w) * w * w);
  for (int dz = -radius_cells; dz <= radius_cells; ++dz) {
    for (int dy = -radius_cells; dy <= radius_cells; ++dy) {
      for (int dx = -radius_cells; dx <= radius_cells; ++dx) {
        const double gx = std::max(std::abs(dx) - 1, 0);
        const double gy = std::max(std::abs(dy) - 1, 0);
        const double gz = std::max(std::abs(dz) - 1, 0);
        // Rounded down to float so that the bound stays a lower bound.
        const double d = res * std::sqrt(gx * gx + gy * gy + gz * gz);
        float f = static_cast<float>(d);
        if (static_cast<double>(f) > d) f = std::nextafter(f, 0.0f);
        stamp[static_cast<std::size_t>((dz + radius_cells) * w * w + (dy + radius_cells) * w + dx +
                                       radius_cells)] = std::min(f, cap);
      }
    }
  }
  auto isMarked = [&](int x, int y, int z) {
    if (x < 0 || y < 0 || z < 0 || x >= n || y >= n || z >= n) return false;
    return marked[static_cast<std::size_t>(region.indexOfCell(x, y, z))] != 0;
  };
  for (int z = 0; z < n; ++z) {
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        if (!marked[static_cast<std::size_t>(region.indexOfCell(x, y, z))]) continue;
        if (isMarked(x - 1, y, z) && isMarked(x + 1, y, z) && isMarked(x, y - 1, z) &&
            isMarked(x, y + 1, z) && isMarked(x, y, z - 1) && isMarked(x, y, z + 1)) {
          gap[static_cast<std::size_t>(region.indexOfCell(x, y, z))] = 0.0f;
          continue;
        }
        const int z0 = std::max(z - radius_cells, 0), z1 = std::min(z + radius_cells, n - 1);
        const int y0 = std::max(y - radius_cells, 0), y1 = std::min(y + radius_cells, n - 1);
        const int x0 = std::max(x - radius_cells, 0), x1 = std::min(x + radius_cells, n - 1);
        for (int cz = z0; cz <= z1; ++cz) {
          for (int cy = y0; cy <= y1; ++cy) {
            const float* s = &stamp[static_cast<std::size_t>((cz - z + radius_cells) * w * w +
                                                             (cy - y + radius_cells) * w +
                                                             (x0 - x + radius_cells))];
            float* g = &gap[static_cast<std::size_t>(region.indexOfCell(x0, cy, cz))];
            for (int cx = 0; cx <= x1 - x0; ++cx) g[cx] = std::min(g[cx], s[cx]);
          }
        }
      }
    }
  }
  return gap;
}

}  // namespace dangermap::planners::detail
