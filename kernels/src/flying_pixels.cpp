#include "dangermap/kernels/flying_pixels.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "cpu_features.hpp"

namespace dangermap::kernels {
namespace {

// One row's interior pixels, branch-free so that it vectorises. A pixel is flying when some
// neighbour in its 3×3 window is nearer than d − jump and some farther than d + jump, that is
// when the window's least depth is below d − jump and its greatest above d + jump. The
// window's extremes come from per-column extremes of the three rows (taken once per column,
// not once per window that contains it), with NaN neighbours left out: as in a comparison,
// where NaN is never nearer nor farther. It is flying too when, on one of the four lines
// through it (row, column, two diagonals), one neighbour is nearer than d − jump and the
// opposite one has no return (NaN): the pixel sits between a near surface and something the
// camera could not measure, a background past its range. And it is flying when no
// neighbour lies within the jump of d (it is unsupported): a real surface continues into a
// neighbouring pixel, a lone mixed pixel (say, one whose foreground neighbours are mixed as
// well) does not. For the extremes no finiteness
// test is needed for the pixel itself: for a NaN or infinite depth d both d − jump and
// d + jump are NaN or infinite in the direction that makes every comparison false. The
// opposite-neighbour and support tests are masked to finite d (d = +inf with relative_jump 0 has
// d − jump = +inf, which every finite neighbour is below).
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
      // Opposite neighbours: one nearer, the other without a return (x != x: NaN).
      const float a0 = above[u - 1], b0 = below[u + 1], a1 = above[u], b1 = below[u];
      const float a2 = above[u + 1], b2 = below[u - 1], a3 = row[u - 1], b3 = row[u + 1];
      const bool unmeasured_far = ((a0 < lo) & (b0 != b0)) | ((b0 < lo) & (a0 != a0)) |
                                  ((a1 < lo) & (b1 != b1)) | ((b1 < lo) & (a1 != a1)) |
                                  ((a2 < lo) & (b2 != b2)) | ((b2 < lo) & (a2 != a2)) |
                                  ((a3 < lo) & (b3 != b3)) | ((b3 < lo) & (a3 != a3));
      // Support: a neighbour within the jump (NaN is never within it).
      const float c0 = above[u - 1] - d, c1 = above[u] - d, c2 = above[u + 1] - d;
      const float c3 = row[u - 1] - d, c4 = row[u + 1] - d;
      const float c5 = below[u - 1] - d, c6 = below[u] - d, c7 = below[u + 1] - d;
      // |c| <= jump, one mask and one comparison each (false for NaN, as both comparisons).
      const bool supported = (std::fabs(c0) <= jump) | (std::fabs(c1) <= jump) |
                             (std::fabs(c2) <= jump) | (std::fabs(c3) <= jump) |
                             (std::fabs(c4) <= jump) | (std::fabs(c5) <= jump) |
                             (std::fabs(c6) <= jump) | (std::fabs(c7) <= jump);
      const bool finite = d - d == 0.0f;  // an infinite d (relative_jump 0) has lo = +inf
      const std::uint8_t m =
          ((least < lo) & (greatest > hi)) | ((unmeasured_far | !supported) & finite);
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
      // A nearer neighbour opposite one without a return (NaN) on a line through the pixel.
      bool unmeasured_far = false;
      for (const auto& [du, dv] :
           {std::pair{1, 0}, std::pair{0, 1}, std::pair{1, 1}, std::pair{1, -1}}) {
        const float a = z[static_cast<std::size_t>(v + dv) * width + u + du];
        const float b = z[static_cast<std::size_t>(v - dv) * width + u - du];
        unmeasured_far |= (a < d - jump && std::isnan(b)) || (b < d - jump && std::isnan(a));
      }
      // Support: some neighbour within the jump of d.
      bool supported = false;
      for (int dv = -1; dv <= 1; ++dv) {
        for (int du = -1; du <= 1; ++du) {
          if (du == 0 && dv == 0) continue;
          const float e = z[static_cast<std::size_t>(v + dv) * width + u + du];
          supported |= std::abs(e - d) <= jump;
        }
      }
      if ((nearer && farther) || unmeasured_far || !supported) {
        mask[i] = 1;
        ++marked;
      }
    }
  }
  return marked;
}

}  // namespace dangermap::kernels
