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
  int mean_k = 20;          ///< neighbours per point, >= 1
  double stddev_mul = 1.0;  ///< threshold multiplier on the standard deviation
  bool parallel = false;    ///< split the neighbour queries over the caller's TBB arena
};

/// Sets `keep[i]` (resized to the input size) to 1 for inliers and 0 for outliers and
/// returns the number of outliers. Exact k-nearest neighbours through a uniform grid.
/// Same arithmetic as PCL (float squared distances summed x, y, z; square roots summed in
/// double in ascending order; σ the sample standard deviation over the finite points;
/// outlier if mean distance > threshold), so the mask equals PCL's removed set.
/// Non-finite points are kept (PCL gives them distance 0) and are not neighbours.
/// Clouds with fewer than mean_k + 1 finite points keep every point.
/// Throws dangermap::Error when mean_k < 1. Thread-safe (no shared state); with
/// `parallel` the result is identical to the single-threaded one.
std::size_t statisticalOutlierMask(const PointsSoA& in, const OutlierRemovalParams& params,
                                   std::vector<std::uint8_t>& keep);

/// Brute-force O(n²) reference of `statisticalOutlierMask`; identical mask.
std::size_t statisticalOutlierMaskReference(const PointsSoA& in, const OutlierRemovalParams& params,
                                            std::vector<std::uint8_t>& keep);

/// Copies the points with keep[i] != 0 to `out` (cleared first), in order.
void applyMask(const PointsSoA& in, const std::vector<std::uint8_t>& keep, PointsSoA& out);

namespace detail {
/// `statisticalOutlierMask` without the AVX2 kernel: the path a CPU without AVX2 takes,
/// exposed so that tests check it on any machine.
std::size_t statisticalOutlierMaskPortable(const PointsSoA& in, const OutlierRemovalParams& params,
                                           std::vector<std::uint8_t>& keep);
}  // namespace detail

}  // namespace dangermap::kernels
