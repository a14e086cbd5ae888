// Flying pixels: points between a nearer and a farther surface, between a nearer surface and
// a background without a return, and points no neighbour supports are marked; edge pixels of
// real surfaces are not.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "dangermap/kernels/flying_pixels.hpp"

namespace dangermap::kernels {
namespace {

PointsSoA depthImage(int w, int h, const std::vector<float>& z) {
  PointsSoA p;
  for (int i = 0; i < w * h; ++i) p.push_back(0.0f, 0.0f, z[static_cast<std::size_t>(i)]);
  return p;
}

TEST(FlyingPixels, MarksMixedDepthsAtAnEdgeOnly) {
  // Columns 0-4 at 1 m (foreground), 5 a mixed column at 1.5 m, 6-9 at 2 m (background);
  // row 3 has a NaN in the mixed column; one pixel mixes only slightly (1.01 m).
  const int w = 10, h = 6;
  std::vector<float> z(w * h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) z[v * w + u] = u < 5 ? 1.0f : (u == 5 ? 1.5f : 2.0f);
  }
  z[3 * w + 5] = std::nanf("");
  z[4 * w + 5] = 1.01f;
  std::vector<std::uint8_t> mask;
  const std::size_t n = markFlyingPixels(depthImage(w, h, z), w, h, 0.04f, 0.02f, mask);
  ASSERT_EQ(mask.size(), z.size());
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      // Border rows and columns are never judged (no full neighbourhood).
      const bool expected = u == 5 && v >= 1 && v <= 4 && v != 3 && v != 4;
      EXPECT_EQ(mask[v * w + u], expected ? 1 : 0) << u << "," << v;
    }
  }
  EXPECT_EQ(n, 2u);  // rows 1 and 2 of the mixed column
}

TEST(FlyingPixels, MixedPixelsAgainstABackgroundPastTheRangeAreMarked) {
  // A foreground plate at 2 m (columns 0-4) against a background past the range (NaN,
  // columns 7-11); columns 5 and 6 mix the plate with that background at 2.4-3.8 m. Without
  // a farther neighbour the nearer/farther test alone cannot mark them; the nearer neighbour
  // opposite a NaN one does.
  const int w = 12, h = 7;
  const float nan = std::nanf("");
  std::vector<float> z(w * h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      z[v * w + u] = u < 5 ? 2.0f + 0.001f * v : (u == 5 ? 2.4f + 0.2f * v : (u == 6 ? 3.8f : nan));
    }
  }
  std::vector<std::uint8_t> mask;
  markFlyingPixels(depthImage(w, h, z), w, h, 0.04f, 0.02f, mask);
  for (int v = 1; v + 1 < h; ++v) {
    for (int u = 1; u + 1 < w; ++u) {
      // Column 5 lies between the plate (column 4) and column 6, which is farther or, in
      // column 6, between column 5 (nearer) and the NaN column 7. The plate stays.
      const bool expected = u == 5 || u == 6;
      EXPECT_EQ(mask[v * w + u], expected ? 1 : 0) << u << "," << v;
    }
  }
  // A real edge against that background stays: the plate's last row has no nearer
  // neighbour, and a background pixel (3 m) whose nearer neighbours (the plate, the row
  // above it) and NaN neighbour (left of it) lie side by side, not opposite, is kept too.
  std::vector<float> corner(5 * 5, 3.0f);
  for (int u = 0; u < 5; ++u) corner[0 * 5 + u] = corner[1 * 5 + u] = 1.0f;  // plate rows 0-1
  corner[2 * 5 + 0] = corner[2 * 5 + 1] = nan;                               // left of (2, 2)
  markFlyingPixels(depthImage(5, 5, corner), 5, 5, 0.04f, 0.02f, mask);
  EXPECT_EQ(mask[2 * 5 + 2], 0);
  EXPECT_EQ(mask[1 * 5 + 2], 0);  // the plate's edge row
  // The same pixel with the plate above and the NaN below (opposite) is marked.
  corner.assign(5 * 5, 3.0f);
  for (int u = 0; u < 5; ++u) corner[0 * 5 + u] = corner[1 * 5 + u] = 1.0f;
  for (int u = 0; u < 5; ++u) corner[3 * 5 + u] = corner[4 * 5 + u] = nan;
  markFlyingPixels(depthImage(5, 5, corner), 5, 5, 0.04f, 0.02f, mask);
  EXPECT_EQ(mask[2 * 5 + 2], 1);
  EXPECT_EQ(mask[1 * 5 + 2], 0);
}

TEST(FlyingPixels, UnsupportedPixelsAreMarked) {
  // A wall at 3 m with a mixed pixel at 2.5 m whose foreground neighbours (left of it) are
  // mixed as well, farther than it (2.8, 2.9 m): it has no nearer neighbour and no
  // neighbour within the jump, so it floats alone. A one-pixel rod at 1 m (a column) is
  // supported by itself above and below, and a lone valid pixel among NaN is unsupported.
  const int w = 9, h = 7;
  std::vector<float> z(w * h, 3.0f);
  z[3 * w + 4] = 2.5f;
  z[2 * w + 3] = 2.8f;
  z[3 * w + 3] = 2.9f;
  z[4 * w + 3] = 2.8f;
  for (int v = 0; v < h; ++v) z[v * w + 7] = 1.0f;
  std::vector<std::uint8_t> mask;
  markFlyingPixels(depthImage(w, h, z), w, h, 0.04f, 0.02f, mask);
  EXPECT_EQ(mask[3 * w + 4], 1);
  for (int v = 1; v + 1 < h; ++v) EXPECT_EQ(mask[v * w + 7], 0) << v;  // the rod
  EXPECT_EQ(mask[1 * w + 1], 0);                                       // the wall
  std::vector<float> lone(3 * 3, std::nanf(""));
  lone[4] = 2.0f;
  EXPECT_EQ(markFlyingPixels(depthImage(3, 3, lone), 3, 3, 0.04f, 0.02f, mask), 1u);
}

TEST(FlyingPixels, SlopesAndThinObjectsStay) {
  // A steep but continuous slope (3 cm per pixel < 4 cm jump) and a one-pixel rod in front
  // of a wall (it has no nearer neighbour) are both real.
  const int w = 12, h = 5;
  std::vector<float> z(w * h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) z[v * w + u] = u < 6 ? 1.0f + 0.03f * u : (u == 8 ? 0.8f : 2.5f);
  }
  std::vector<std::uint8_t> mask;
  EXPECT_EQ(markFlyingPixels(depthImage(w, h, z), w, h, 0.04f, 0.02f, mask), 0u);
  // The relative jump grows with depth: at 4 m a 6 cm step between neighbours is no edge
  // for 2 % (8 cm), but is one for a fixed 4 cm.
  std::vector<float> far(w * h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) far[v * w + u] = 4.0f + (u < 4 ? 0.0f : (u == 4 ? 0.06f : 0.12f));
  }
  EXPECT_EQ(markFlyingPixels(depthImage(w, h, far), w, h, 0.04f, 0.02f, mask), 0u);
  EXPECT_EQ(markFlyingPixels(depthImage(w, h, far), w, h, 0.04f, 0.0f, mask), 3u);
  // A size that does not match the image marks nothing.
  EXPECT_EQ(markFlyingPixels(depthImage(w, h, z), w + 1, h, 0.04f, 0.02f, mask), 0u);
  EXPECT_EQ(mask.size(), z.size());
}

TEST(FlyingPixels, FastKernelEqualsScalarReference) {
  // Random depths with steps, NaN, ±inf and exact ties at the jump, on sizes that exercise
  // the vector loop's remainders, rows longer than a block of column extremes (256) and images
  // too small to have an interior.
  std::mt19937 rng(41);
  std::uniform_real_distribution<float> depth(0.3f, 4.5f);
  std::uniform_int_distribution<int> kind(0, 19);
  const float inf = std::numeric_limits<float>::infinity();
  std::size_t total_marked = 0;
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{1, 1},
                                                             {2, 5},
                                                             {3, 3},
                                                             {5, 2},
                                                             {17, 9},
                                                             {33, 4},
                                                             {64, 48},
                                                             {258, 5},
                                                             {259, 4},
                                                             {512, 424}}) {
    for (int rep = 0; rep < 3; ++rep) {
      std::vector<float> z(static_cast<std::size_t>(w) * h);
      float level = depth(rng);
      for (auto& v : z) {
        const int k = kind(rng);
        if (k == 0) {
          level = depth(rng);  // a depth edge
        }
        v = k == 1 ? std::nanf("") : (k == 2 ? inf : (k == 3 ? -inf : level));
        if (k == 4) v = level + 0.04f;  // exactly at the fixed jump
        if (k == 5) v = level + depth(rng) * 0.05f;
      }
      const PointsSoA p = depthImage(w, h, z);
      for (const float rel : {0.0f, 0.02f}) {
        std::vector<std::uint8_t> fast, ref;
        const std::size_t n_fast = markFlyingPixels(p, w, h, 0.04f, rel, fast);
        const std::size_t n_ref = markFlyingPixelsReference(p, w, h, 0.04f, rel, ref);
        ASSERT_EQ(n_fast, n_ref) << w << "x" << h;
        ASSERT_EQ(fast, ref) << w << "x" << h;
        total_marked += n_ref;
        // Split over row ranges, as the integrator does over threads: the same mask.
        std::vector<std::uint8_t> split(z.size(), 7);
        std::size_t n_split = 0;
        for (int v0 = 0; v0 < h; v0 += 3) {
          n_split +=
              markFlyingPixelRows(p, w, h, v0, std::min(h, v0 + 3), 0.04f, rel, split.data());
        }
        EXPECT_EQ(n_split, n_ref);
        for (std::size_t i = 0; i < z.size(); ++i) {
          const int v = static_cast<int>(i) / w, u = static_cast<int>(i) % w;
          const bool interior = u > 0 && u + 1 < w && v > 0 && v + 1 < h;
          EXPECT_EQ(split[i], interior ? ref[i] : 7) << "pixel " << i << " of " << w << "x" << h;
        }
      }
    }
  }
  EXPECT_GT(total_marked, 100u);
}

}  // namespace
}  // namespace dangermap::kernels
