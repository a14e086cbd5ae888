// Flying pixels: points between a nearer and a farther surface are marked, edge pixels of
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
