#pragma once
/// @file
/// Synthetic danger maps for the planners tests: boxes of occupied-now voxels and danger
/// zones of costed voxels, written straight into an engine::DangerMap (no cameras).

#include <Eigen/Core>
#include <cmath>

#include "dangermap/engine/danger_map.hpp"

namespace dangermap::planners::test {

/// Every voxel whose centre lies in the box [lo, hi] (base frame, metres), calling f(key).
template <typename F>
void forEachVoxelIn(const engine::MapReader& map, const Eigen::Vector3d& lo,
                    const Eigen::Vector3d& hi, F&& f) {
  const double res = map.resolution();
  const kernels::VoxelKey a = map.keyOf(lo);
  const kernels::VoxelKey b = map.keyOf(hi);
  for (int z = a.z; z <= b.z; ++z) {
    for (int y = a.y; y <= b.y; ++y) {
      for (int x = a.x; x <= b.x; ++x) {
        const kernels::VoxelKey k{x, y, z};
        const Eigen::Vector3d c = kernels::keyToPoint(k, res);
        if ((c.array() >= lo.array()).all() && (c.array() <= hi.array()).all()) f(k);
      }
    }
  }
}

/// Marks the voxels of the box [lo, hi] occupied now: one frame of `camera` at stamp_s (it
/// replaces that camera's previous occupied voxels; use one camera per box).
inline void addOccupiedBox(engine::DangerMap& map, const Eigen::Vector3d& lo,
                           const Eigen::Vector3d& hi, int camera = 0, double stamp_s = 1.0) {
  engine::FrameUpdate update;
  update.camera_id = camera;
  update.stamp_s = stamp_s;
  forEachVoxelIn(map, lo, hi, [&](const kernels::VoxelKey& k) { update.occupied.push_back(k); });
  map.apply(update);
}

/// Gives the voxels of the box [lo, hi] the danger cost `cost` (not occupied now).
inline void addDangerBox(engine::DangerMap& map, const Eigen::Vector3d& lo,
                         const Eigen::Vector3d& hi, float cost, double stamp_s = 1.0) {
  forEachVoxelIn(map, lo, hi, [&](const kernels::VoxelKey& k) { map.setCost(k, cost, stamp_s); });
}

}  // namespace dangermap::planners::test
