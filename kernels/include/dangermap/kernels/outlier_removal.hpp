#pragma once
/// @file
/// Statistical outlier removal with the semantics of PCL's
/// `pcl::StatisticalOutlierRemoval`: for every point the mean distance to its `mean_k`
/// nearest neighbours (itself excluded) is computed; points whose mean distance exceeds
/// mean + stddev_mul · σ over all points are outliers.

#include <cstdint>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// Parameters of the outlier removal.
struct OutlierRemovalParams {
  int mean_k = 20;           ///< neighbours per point, >= 1
  double stddev_mul = 1.0;   ///< threshold multiplier on the standard deviation
};

/// Sets `keep[i]` (resized to the input size) to 1 for inliers and 0 for outliers and
/// returns the number of outliers. Exact k-nearest neighbours through a uniform grid.
/// Clouds with fewer than mean_k + 1 points keep every point.
std::size_t statisticalOutlierMask(const PointsSoA& in, const OutlierRemovalParams& params,
                                   std::vector<std::uint8_t>& keep);

/// Brute-force O(n²) reference of `statisticalOutlierMask`; identical mask.
std::size_t statisticalOutlierMaskReference(const PointsSoA& in,
                                            const OutlierRemovalParams& params,
                                            std::vector<std::uint8_t>& keep);

/// Copies the points with keep[i] != 0 to `out` (cleared first), in order.
void applyMask(const PointsSoA& in, const std::vector<std::uint8_t>& keep, PointsSoA& out);

}  // namespace dangermap::kernels
