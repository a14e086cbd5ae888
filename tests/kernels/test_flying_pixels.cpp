// Flying pixels: points between a nearer and a farther surface are marked, edge pixels of
// real surfaces are not.
#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace dangermap::kernels
