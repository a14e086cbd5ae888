#include "dangermap/kernels/flying_pixels.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "cpu_features.hpp"

namespace dangermap::kernels {
namespace {

// One row's interior pixels, branch-free so that it vectorises. A pixel is flying when some
// neighbour in its 3×3 window is nearer than d − jump and some farther than d + jump, that is
// when the window's least depth is below d − jump and its greatest above d + jump. The
// window's extremes come from per-column extremes of the three rows (taken once per column,
// not once per window that contains it), with NaN neighbours left out: as in a comparison,
// where NaN is never nearer nor farther. No finiteness test is needed for the pixel itself:
// for a NaN or infinite depth d both d − jump and d + jump are NaN or infinite in the
// direction that makes every comparison false, so such a pixel is never marked.
inline __attribute__((always_inline)) std::size_t flyingRow(const float* above, const float* row,
                                                            const float* below, int width,
                                                            float min_jump_m, float relative_jump,
                                                            std::uint8_t* mask) noexcept {
  constexpr int kBlock = 256;  // pixels per block of column extremes (on the stack)
  constexpr float kInf = std::numeric_limits<float>::infinity();
  float col_min[kBlock + 2], col_max[kBlock + 2];
  std::size_t marked = 0;
  for (int b = 1; b + 1 < width; b += kBlock) {
    const int e = std::min(width - 1, b + kBlock);  // pixels [b, e), columns [b − 1, e]
    for (int u = b - 1; u <= e; ++u) {
      const float za = above[u], zr = row[u], zb = below[u];
      // NaN is left out: +inf for the least depth, −inf for the greatest.
      const float la = za == za ? za : kInf, lr = zr == zr ? zr : kInf, lb = zb == zb ? zb : kInf;
      const float ga = za == za ? za : -kInf, gr = zr == zr ? zr : -kInf,
                  gb = zb == zb ? zb : -kInf;
      const float l = la < lr ? la : lr, g = ga > gr ? ga : gr;
      col_min[u - b + 1] = l < lb ? l : lb;
      col_max[u - b + 1] = g > gb ? g : gb;
    }
    for (int u = b; u < e; ++u) {
      const int j = u - b + 1;
      const float d = row[u];
      const float r = relative_jump * d;
      const float jump = min_jump_m < r ? r : min_jump_m;  // std::max(min_jump_m, r)
      const float lo = d - jump, hi = d + jump;
      const float l = col_min[j - 1] < col_min[j] ? col_min[j - 1] : col_min[j];
      const float g = col_max[j - 1] > col_max[j] ? col_max[j - 1] : col_max[j];
      const float least = l < col_min[j + 1] ? l : col_min[j + 1];
      const float greatest = g > col_max[j + 1] ? g : col_max[j + 1];
      const std::uint8_t m = (least < lo) & (greatest > hi);
      mask[u] = m;
      marked += m;
    }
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
