#pragma once
/// @file
/// Voxel-grid downsampling with the semantics of PCL's `pcl::VoxelGrid`: every point is
/// replaced by the centroid of the points in its leaf (leaf index floor(p · (1/leaf)) in
/// float precision, as PCL computes it).

#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// Parameters of the downsample.
struct VoxelDownsampleParams {
  float leaf_m = 0.05f;               ///< leaf edge length (same on all axes), > 0
  unsigned min_points_per_voxel = 0;  ///< leaves with fewer points are dropped (PCL: 0)
};

/// Writes one centroid per occupied leaf to `out` (cleared first), ordered as PCL orders
/// them (by linear leaf index, x fastest, i.e. by (z, y, x) leaf index). Non-finite input
/// points are skipped. Centroids are summed in double in input order (PCL sums in float in
/// an unspecified order, so PCL's centroids agree within float rounding, ~1e-6 m).
/// Unlike PCL, there is no limit on the number of leaves (PCL returns its input unchanged
/// past 2^31 leaves); leaf indices are clamped to ±2^30. Counting sort over a dense leaf
/// table when the bounding box is small, else a radix sort of packed leaf indices; one
/// thread, no shared state.
void voxelDownsample(const PointsSoA& in, const VoxelDownsampleParams& params,
                     PointsSoA& out) noexcept;

/// Plain reference implementation (std::map over leaves); output identical to
/// `voxelDownsample` (same summation order).
void voxelDownsampleReference(const PointsSoA& in, const VoxelDownsampleParams& params,
                              PointsSoA& out) noexcept;

namespace detail {
/// `voxelDownsample` without the AVX2 kernel: the path a CPU without AVX2 takes, exposed so
/// that tests check it on any machine.
void voxelDownsamplePortable(const PointsSoA& in, const VoxelDownsampleParams& params,
                             PointsSoA& out) noexcept;
}  // namespace detail

}  // namespace dangermap::kernels
