#include "dangermap/kernels/flying_pixels.hpp"

#include <algorithm>
#include <cmath>

namespace dangermap::kernels {

std::size_t markFlyingPixels(const PointsSoA& points_cam, int width, int height, float min_jump_m,
                             float relative_jump, std::vector<std::uint8_t>& mask) {
  const std::size_t n = points_cam.size();
  mask.assign(n, 0);
  if (width <= 0 || height <= 0 || static_cast<std::size_t>(width) * height != n) return 0;
  const float* z = points_cam.z.data();
  std::size_t marked = 0;
  for (int v = 1; v + 1 < height; ++v) {
    for (int u = 1; u + 1 < width; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * width + u;
      const float d = z[i];
      if (!std::isfinite(d)) continue;
      const float jump = std::max(min_jump_m, relative_jump * d);
      bool nearer = false, farther = false;
      for (int dv = -1; dv <= 1; ++dv) {
        const float* row = z + static_cast<std::size_t>(v + dv) * width + u;
        for (int du = -1; du <= 1; ++du) {
          const float e = row[du];  // NaN compares false: invalid neighbours count as neither
          nearer |= e < d - jump;
          farther |= e > d + jump;
        }
      }
      if (nearer && farther) {
        mask[i] = 1;
        ++marked;
      }
    }
  }
  return marked;
}

}  // namespace dangermap::kernels
