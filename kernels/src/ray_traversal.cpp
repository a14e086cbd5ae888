#include "dangermap/kernels/ray_traversal.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>

#include "dangermap/error.hpp"

namespace dangermap::kernels {
namespace {

// Keys stay far from int32 overflow, and the step count of one segment fits easily.
constexpr double kMaxIndex = 1 << 30;

void checkEndpoint(const char* name, const Eigen::Vector3d& p, const Grid& grid) {
  const Eigen::Vector3d scaled = p * grid.inv_resolution;
  if (!p.allFinite() || scaled.cwiseAbs().maxCoeff() >= kMaxIndex) {
    throw makeError("segmentVoxelSpans: endpoint ", name, " = (", p.x(), ", ", p.y(), ", ", p.z(),
                    ") is not finite or beyond ", kMaxIndex, " voxels at resolution ",
                    grid.resolution, " m");
  }
}

}  // namespace

void segmentVoxelSpans(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Grid& grid,
                       std::vector<VoxelSpan>& out) {
  if (!(grid.resolution > 0.0) || !std::isfinite(grid.resolution)) {
    throw makeError("segmentVoxelSpans: resolution must be positive and finite, got ",
                    grid.resolution);
  }
  checkEndpoint("a", a, grid);
  checkEndpoint("b", b, grid);

  const VoxelKey key_a = pointToKey(a, grid.inv_resolution);
  const VoxelKey key_b = pointToKey(b, grid.inv_resolution);
  forEachSegmentSpan(a, b, grid.resolution, key_a, key_b, (b - a).norm(),
                     [&](const VoxelKey& k, double length) {
                       out.push_back({k, length});
                     });
}

}  // namespace dangermap::kernels
