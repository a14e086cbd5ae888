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
  const Eigen::Vector3d d = b - a;
  const double length = d.norm();
  if (key_a == key_b) {
    out.push_back({key_a, length});
    return;
  }

  // The walk is driven by the keys: each axis takes exactly |key_b − key_a| steps, so it
  // ends in key_b whatever the rounding of the face parameters. Those only order the steps
  // and give the lengths; each is computed from its face directly (no accumulated drift) and
  // clamped to be non-decreasing within [0, 1].
  std::int32_t current[3] = {key_a.x, key_a.y, key_a.z};
  const std::int32_t target[3] = {key_b.x, key_b.y, key_b.z};
  int step[3];
  std::int64_t remaining[3];
  double t_next[3];
  const auto faceParameter = [&](int axis) {
    const std::int32_t face = step[axis] > 0 ? current[axis] + 1 : current[axis];
    return (face * grid.resolution - a[axis]) / d[axis];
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
      out.push_back({VoxelKey{current[0], current[1], current[2]}, s - s_prev});
      s_prev = s;
    }
    first = false;
    t_prev = t;
    current[axis] += step[axis];
    --remaining[axis];
    t_next[axis] =
        remaining[axis] > 0 ? faceParameter(axis) : std::numeric_limits<double>::infinity();
  }
  out.push_back({key_b, length - s_prev});
}

}  // namespace dangermap::kernels
