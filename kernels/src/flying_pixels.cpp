#include "dangermap/kernels/flying_pixels.hpp"

#include <algorithm>
#include <cmath>

#include "cpu_features.hpp"

namespace dangermap::kernels {
namespace {

// One row's interior pixels, branch-free so that it vectorises. No finiteness test is needed:
// for a NaN or infinite depth d both d − jump and d + jump are NaN or infinite in the
// direction that makes every comparison false, so such a pixel is never marked.
inline __attribute__((always_inline)) std::size_t flyingRow(const float* above, const float* row,
                                                            const float* below, int width,
                                                            float min_jump_m, float relative_jump,
                                                            std::uint8_t* mask) noexcept {
  std::size_t marked = 0;
  for (int u = 1; u + 1 < width; ++u) {
    const float d = row[u];
    const float r = relative_jump * d;
    const float jump = min_jump_m < r ? r : min_jump_m;  // std::max(min_jump_m, r)
    const float lo = d - jump, hi = d + jump;
    bool nearer = false, farther = false;
    for (int du = -1; du <= 1; ++du) {
      nearer |= (above[u + du] < lo) | (row[u + du] < lo) | (below[u + du] < lo);
      farther |= (above[u + du] > hi) | (row[u + du] > hi) | (below[u + du] > hi);
    }
    const std::uint8_t m = nearer & farther;
    mask[u] = m;
    marked += m;
  }
  return marked;
}

__attribute__((target("avx2"))) std::size_t flyingRowAvx2(const float* above, const float* row,
                                                          const float* below, int width,
                                                          float min_jump_m, float relative_jump,
                                                          std::uint8_t* mask) noexcept {
  return flyingRow(above, row, below, width, min_jump_m, relative_jump, mask);
}

std::size_t flyingRowBaseline(const float* above, const float* row, const float* below, int width,
                              float min_jump_m, float relative_jump, std::uint8_t* mask) noexcept {
  return flyingRow(above, row, below, width, min_jump_m, relative_jump, mask);
}

}  // namespace

std::size_t markFlyingPixelRows(const PointsSoA& points_cam, int width, int height, int row_begin,
                                int row_end, float min_jump_m, float relative_jump,
                                std::uint8_t* mask) noexcept {
  if (width <= 0 || height <= 0 || static_cast<std::size_t>(width) * height != points_cam.size()) {
    return 0;
  }
  const float* z = points_cam.z.data();
  const bool avx2 = detail::haveAvx2();
  std::size_t marked = 0;
  for (int v = std::max(row_begin, 1); v < std::min(row_end, height - 1); ++v) {
    const std::size_t at = static_cast<std::size_t>(v) * width;
    const float* row = z + at;
    std::uint8_t* out = mask + at;
    marked +=
        avx2 ? flyingRowAvx2(row - width, row, row + width, width, min_jump_m, relative_jump, out)
             : flyingRowBaseline(row - width, row, row + width, width, min_jump_m, relative_jump,
                                 out);
  }
  return marked;
}

std::size_t markFlyingPixels(const PointsSoA& points_cam, int width, int height, float min_jump_m,
                             float relative_jump, std::vector<std::uint8_t>& mask) {
  mask.assign(points_cam.size(), 0);
  return markFlyingPixelRows(points_cam, width, height, 0, height, min_jump_m, relative_jump,
                             mask.data());
}

std::size_t markFlyingPixelsReference(const PointsSoA& points_cam, int width, int height,
                                      float min_jump_m, float relative_jump,
                                      std::vector<std::uint8_t>& mask) {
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
