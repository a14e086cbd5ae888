#pragma once
/// @file
/// Voxel-grid downsampling with the semantics of PCL's `pcl::VoxelGrid`: every point is
/// replaced by the centroid of the points in its leaf (leaf index floor(p · (1/leaf)) in
/// float precision, as PCL computes it).

#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// Parameters of the downsample.
struct VoxelDownsampleParams {
  float leaf_m = 0.05f;                 ///< leaf edge length (same on all axes), > 0
  unsigned min_points_per_voxel = 0;    ///< leaves with fewer points are dropped (PCL: 0)
};

/// Writes one centroid per occupied leaf to `out` (cleared first), ordered as PCL orders
/// them (by linear leaf index, x fastest). Non-finite input points are skipped.
void voxelDownsample(const PointsSoA& in, const VoxelDownsampleParams& params,
                     PointsSoA& out) noexcept;

/// Plain reference implementation (std::map over leaves); identical output up to float
/// summation order (within 1e-5 m).
void voxelDownsampleReference(const PointsSoA& in, const VoxelDownsampleParams& params,
                              PointsSoA& out) noexcept;

}  // namespace dangermap::kernels
