#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "common/simd_levels.hpp"
#include "dangermap/kernels/tile_rays.hpp"

namespace dangermap::kernels {
namespace {

// A 12 × 8 image whose rays run from o to ends scattered around and through a 5 cm box, some
// along an axis (d == 0 on one or two axes), some ending on its faces or inside it, some
// pixels without a ray (depth -1).
struct Scene {
  int width = 12, height = 8;
  std::vector<float> depth, x, y, z;
  std::vector<std::uint32_t> ray;
  ImageRays rays() const { return {depth.data(), ray.data(), x.data(), y.data(), z.data(), width}; }
};

Scene makeScene(const Eigen::Vector3f& o, const Eigen::Vector3f& lo, const Eigen::Vector3f& hi,
                std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.1f, 0.15f);
  std::uniform_int_distribution<int> kind(0, 9);
  Scene s;
  const int n = s.width * s.height;
  s.depth.assign(n, -1.0f);
  s.ray.assign(n, 0xFFFFFFFFu);  // never read without a ray
  for (int p = 0; p < n; ++p) {
    const int k = kind(rng);
    if (k == 0) continue;  // no ray
    Eigen::Vector3f e(u(rng), u(rng), u(rng));
    if (k == 1) e.x() = o.x();                 // no motion along x
    if (k == 2) e.y() = o.y(), e.z() = o.z();  // along x only
    if (k == 3) e.x() = hi.x();                // ends on a face plane
    if (k == 4) e = 0.5f * (lo + hi);          // ends inside
    if (k == 5) e.z() = lo.z();
    s.ray[p] = static_cast<std::uint32_t>(s.x.size());
    s.x.push_back(e.x());
    s.y.push_back(e.y());
    s.z.push_back(e.z());
    s.depth[p] = (e - o).norm();  // any monotone depth will do for the test
  }
  return s;
}

TEST(TileRays, EveryPathEqualsTheReference) {
  const Eigen::Vector3f lo(0.0f, 0.0f, 0.0f), hi(0.05f, 0.05f, 0.05f);
  std::size_t crossings = 0, cases = 0;
  for (std::uint32_t seed = 1; seed <= 40; ++seed) {
    // Origins outside the box, inside its slabs on one or two axes (d == 0 lanes then pass or
    // fail by the origin), inside it, and on its slab faces x = hi and x = lo.
    for (const Eigen::Vector3f& o :
         {Eigen::Vector3f(-0.3f, -0.2f, -0.25f), Eigen::Vector3f(0.02f, -0.3f, 0.2f),
          Eigen::Vector3f(0.02f, 0.03f, -0.4f), Eigen::Vector3f(0.3f, 0.07f, 0.01f),
          Eigen::Vector3f(0.01f, 0.01f, 0.01f), Eigen::Vector3f(0.05f, -0.3f, 0.2f),
          Eigen::Vector3f(0.0f, -0.3f, 0.2f)}) {
      const Scene s = makeScene(o, lo, hi, seed);
      for (int v0 = 0; v0 + 4 <= s.height; v0 += 2) {
        for (int u0 = 0; u0 + 4 <= s.width; u0 += 3) {
          for (const std::uint32_t lanes : {0xFFFFu, 0x0F0Fu, 0x6666u, 0x0001u, 0x0u}) {
            for (const float zcut : {-0.5f, 0.1f, 0.3f}) {
              const std::uint32_t ref =
                  tileRaysCrossingBoxReference(s.rays(), u0, v0, lanes, zcut, o, lo, hi);
              // The reference is segmentCrossesBox itself, pixel by pixel.
              for (int lane = 0; lane < 16; ++lane) {
                const int p = (v0 + lane / 4) * s.width + u0 + lane % 4;
                const bool want =
                    ((lanes >> lane) & 1u) && s.depth[p] >= zcut &&
                    segmentCrossesBox(
                        o, Eigen::Vector3f(s.x[s.ray[p]], s.y[s.ray[p]], s.z[s.ray[p]]), lo, hi);
                ASSERT_EQ(((ref >> lane) & 1u) != 0, want);
              }
              for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
                const test::ScopedSimdCap cap(level);
                ASSERT_EQ(tileRaysCrossingBox(s.rays(), u0, v0, lanes, zcut, o, lo, hi), ref)
                    << toString(level) << " seed " << seed << " tile " << u0 << "," << v0;
              }
              crossings += static_cast<std::size_t>(__builtin_popcount(ref));
              ++cases;
            }
          }
        }
      }
    }
  }
  // Both outcomes occur often.
  EXPECT_GT(crossings, cases);
  EXPECT_LT(crossings, 8 * cases);
}

TEST(TileRays, PixelRaysCrossingBoxesEqualTheReference) {
  // Boxes on and around the scene's box, each against a pixel of the scene, some pixels past
  // the image (no ray) or without a ray, some depth cuts above the pixel's depth.
  const Eigen::Vector3f lo(0.0f, 0.0f, 0.0f), hi(0.05f, 0.05f, 0.05f);
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> shift(-1, 1);
  std::uniform_real_distribution<float> cut(-0.2f, 0.4f);
  std::size_t crossings = 0, cases = 0;
  for (std::uint32_t seed = 1; seed <= 30; ++seed) {
    for (const Eigen::Vector3f& o :
         {Eigen::Vector3f(-0.3f, -0.2f, -0.25f), Eigen::Vector3f(0.02f, 0.03f, -0.4f),
          Eigen::Vector3f(0.01f, 0.01f, 0.01f), Eigen::Vector3f(0.05f, -0.3f, 0.2f)}) {
      const Scene s = makeScene(o, lo, hi, seed);
      const std::uint32_t pixels = static_cast<std::uint32_t>(s.width * s.height);
      std::uniform_int_distribution<std::uint32_t> pixel(0, pixels + 8);
      for (int trial = 0; trial < 20; ++trial) {
        float lx[16], ly[16], lz[16], zc[16];
        std::uint32_t px[16];
        for (int i = 0; i < 16; ++i) {
          // Mostly the scene's box; else a neighbour of it.
          const bool same = i % 3 != 0;
          lx[i] = same ? 0.0f : 0.05f * static_cast<float>(shift(rng));
          ly[i] = same ? 0.0f : 0.05f * static_cast<float>(shift(rng));
          lz[i] = same ? 0.0f : 0.05f * static_cast<float>(shift(rng));
          zc[i] = i % 4 == 0 ? -0.5f : cut(rng);  // above -1, the depth of no ray
          px[i] = pixel(rng);
        }
        const BoxRays boxes{lx, ly, lz, zc, px};
        for (int n = 0; n <= 16; ++n) {
          const std::uint32_t ref =
              pixelRaysCrossingBoxesReference(s.rays(), pixels, boxes, n, 0.05f, o);
          for (int i = 0; i < 16; ++i) {
            const std::uint32_t p = px[i];
            const Eigen::Vector3f blo(lx[i], ly[i], lz[i]);
            const bool want =
                i < n && p < pixels && s.depth[p] >= zc[i] &&
                segmentCrossesBox(o, Eigen::Vector3f(s.x[s.ray[p]], s.y[s.ray[p]], s.z[s.ray[p]]),
                                  blo, blo + Eigen::Vector3f::Constant(0.05f));
            ASSERT_EQ(((ref >> i) & 1u) != 0, want) << "seed " << seed << " box " << i;
          }
          for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
            const test::ScopedSimdCap cap(level);
            ASSERT_EQ(pixelRaysCrossingBoxes(s.rays(), pixels, boxes, n, 0.05f, o), ref)
                << toString(level) << " seed " << seed << " n " << n;
          }
          crossings += static_cast<std::size_t>(__builtin_popcount(ref));
          cases += static_cast<std::size_t>(n);
        }
      }
    }
  }
  // Both outcomes occur often.
  EXPECT_GT(crossings, cases / 20);
  EXPECT_LT(crossings, cases / 2);
}

TEST(TileRays, BlockAtLeastEqualsTheReference) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.0f, 3.0f);
  std::vector<float> values(9 * 7);
  for (float& v : values) v = u(rng);
  values[10] = std::numeric_limits<float>::quiet_NaN();
  values[11] = 1.0f;  // equal to a cut below
  for (int v0 = 0; v0 + 4 <= 7; ++v0) {
    for (int u0 = 0; u0 + 4 <= 9; ++u0) {
      for (const float cut : {-2.0f, 0.0f, 1.0f, 2.5f, 4.0f}) {
        const std::uint32_t ref = blockAtLeastReference(values.data(), 9, u0, v0, cut);
        for (int lane = 0; lane < 16; ++lane) {
          const float v = values[(v0 + lane / 4) * 9 + u0 + lane % 4];
          ASSERT_EQ(((ref >> lane) & 1u) != 0, v >= cut);
        }
        for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
          const test::ScopedSimdCap cap(level);
          ASSERT_EQ(blockAtLeast(values.data(), 9, u0, v0, cut), ref) << toString(level);
        }
      }
    }
  }
}

TEST(TileRays, RectAtLeastEqualsTheReference) {
  // A 21 × 18 array with a NaN and values equal to a cut; every rectangle size from 1 × 1 to
  // 16 × 16 at several places, including against the array's right and bottom edges.
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 3.0f);
  const int stride = 21, height = 18;
  std::vector<float> values(static_cast<std::size_t>(stride) * height);
  for (float& v : values) v = u(rng);
  values[30] = std::numeric_limits<float>::quiet_NaN();
  values[47] = 1.0f;
  values[200] = 1.0f;
  std::size_t set = 0, cases = 0;
  for (int rows = 1; rows <= 16; ++rows) {
    for (int cols = 1; cols <= 16; ++cols) {
      for (const int u0 : {0, 2, stride - cols}) {
        for (const int v0 : {0, 1, height - rows}) {
          for (const float cut : {-2.0f, 1.0f, 2.8f, 4.0f}) {
            std::uint16_t ref[16];
            const bool any =
                rectAtLeastReference(values.data(), stride, u0, v0, cols, rows, cut, ref);
            bool want_any = false;
            for (int r = 0; r < rows; ++r) {
              for (int c = 0; c < 16; ++c) {
                const bool want =
                    c < cols && values[static_cast<std::size_t>(v0 + r) * stride + u0 + c] >= cut;
                ASSERT_EQ(((ref[r] >> c) & 1u) != 0, want);
                want_any = want_any || want;
                set += want ? 1 : 0;
              }
            }
            ASSERT_EQ(any, want_any);
            for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
              const test::ScopedSimdCap cap(level);
              std::uint16_t got[16];
              ASSERT_EQ(rectAtLeast(values.data(), stride, u0, v0, cols, rows, cut, got), any)
                  << toString(level);
              for (int r = 0; r < rows; ++r) {
                ASSERT_EQ(got[r], ref[r]) << toString(level) << " row " << r << " of " << cols
                                          << " x " << rows << " at " << u0 << "," << v0;
              }
            }
            cases += static_cast<std::size_t>(rows * cols);
          }
        }
      }
    }
  }
  EXPECT_GT(set, cases / 10);
  EXPECT_LT(set, cases);
  // An empty rectangle (a footprint outside the image) has no entry, on every path.
  for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
    const test::ScopedSimdCap cap(level);
    std::uint16_t masks[16];
    EXPECT_FALSE(rectAtLeast(values.data(), stride, 3, 2, 0, 4, -2.0f, masks));
    EXPECT_FALSE(rectAtLeast(values.data(), stride, 3, 2, 4, 0, -2.0f, masks));
    EXPECT_FALSE(rectAtLeast(values.data(), stride, 3, 2, -5, 3, -2.0f, masks));
  }
}

TEST(TileRays, TileMaximaEqualTheReference) {
  // Widths and heights with and without partial tiles and coarse tiles; depths in runs of
  // "no ray" (-1) and of rays, as a cropped frame has them.
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> depth(0.3f, 4.5f);
  std::uniform_int_distribution<int> run(1, 40);
  const int sizes[][2] = {{512, 424}, {640, 480}, {37, 10}, {16, 4}, {5, 3}, {3, 7}, {21, 17}};
  for (const auto& size : sizes) {
    const int W = size[0], H = size[1];
    const int tiles_w = (W + 3) / 4, tiles_h = (H + 3) / 4, coarse_w = (tiles_w + 3) / 4;
    std::vector<float> image(static_cast<std::size_t>(W) * H);
    bool ray = false;
    for (std::size_t p = 0; p < image.size();) {
      const int n = run(rng);
      for (int k = 0; k < n && p < image.size(); ++k, ++p) image[p] = ray ? depth(rng) : -1.0f;
      ray = !ray;
    }
    // The reference over the whole image, and against it the plain definition of one tile.
    std::vector<float> ref_tiles(static_cast<std::size_t>(tiles_w) * tiles_h, -7.0f);
    std::vector<float> ref_coarse(coarse_w, -7.0f);
    tileMaximaReference(image.data(), W, H, 0, tiles_h, ref_tiles.data(), ref_coarse.data());
    float last = -1.0f;
    for (int v = 4 * (tiles_h - 1); v < H; ++v) {
      for (int u = 4 * (tiles_w - 1); u < W; ++u) last = std::max(last, image[v * W + u]);
    }
    ASSERT_EQ(ref_tiles.back(), last) << W << "x" << H;
    // Every band of tile rows (as the integrator calls it: up to 4 tile rows) at every level.
    for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
      const test::ScopedSimdCap cap(level);
      for (int tv0 = 0; tv0 < tiles_h; tv0 += 4) {
        const int tv1 = std::min(tiles_h, tv0 + 4);
        std::vector<float> want_tiles(ref_tiles.size(), -7.0f), got_tiles(ref_tiles.size(), -7.0f);
        std::vector<float> want_coarse(coarse_w, -7.0f), got_coarse(coarse_w, -7.0f);
        tileMaximaReference(image.data(), W, H, tv0, tv1, want_tiles.data(), want_coarse.data());
        tileMaxima(image.data(), W, H, tv0, tv1, got_tiles.data(), got_coarse.data());
        ASSERT_EQ(got_tiles, want_tiles)
            << W << "x" << H << " band " << tv0 << " " << toString(level);
        ASSERT_EQ(got_coarse, want_coarse)
            << W << "x" << H << " band " << tv0 << " " << toString(level);
        for (int tv = tv0; tv < tv1; ++tv) {
          for (int tu = 0; tu < tiles_w; ++tu) {
            ASSERT_EQ(got_tiles[tv * tiles_w + tu], ref_tiles[tv * tiles_w + tu]);
          }
        }
      }
    }
  }
}

TEST(TileRays, FillFloatsSetsExactlyTheRange) {
  for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
    const test::ScopedSimdCap cap(level);
    for (const std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{15}, std::size_t{16},
                                std::size_t{17}, std::size_t{100}}) {
      std::vector<float> v(n + 8, 2.0f);
      fillFloats(v.data() + 3, n, -1.0f);
      for (std::size_t i = 0; i < v.size(); ++i) {
        ASSERT_EQ(v[i], i >= 3 && i < 3 + n ? -1.0f : 2.0f)
            << n << " " << i << " " << toString(level);
      }
    }
  }
}

TEST(TileRays, SegmentCrossesBoxCases) {
  const Eigen::Vector3f lo(0, 0, 0), hi(1, 1, 1);
  const Eigen::Vector3f o(-1, 0.5f, 0.5f);
  EXPECT_TRUE(segmentCrossesBox(o, {2, 0.5f, 0.5f}, lo, hi));       // through
  EXPECT_TRUE(segmentCrossesBox(o, {0.5f, 0.5f, 0.5f}, lo, hi));    // ends inside
  EXPECT_FALSE(segmentCrossesBox(o, {-0.5f, 0.5f, 0.5f}, lo, hi));  // ends before
  EXPECT_FALSE(segmentCrossesBox(o, {0, 0.5f, 0.5f}, lo, hi));      // only touches the face
  EXPECT_FALSE(segmentCrossesBox(o, {2, 3.5f, 0.5f}, lo, hi));      // passes beside
  EXPECT_TRUE(segmentCrossesBox({0.5f, -1, 0.5f}, {0.5f, 2, 0.5f}, lo, hi));   // d = 0 on x, z
  EXPECT_FALSE(segmentCrossesBox({1.0f, -1, 0.5f}, {1.0f, 2, 0.5f}, lo, hi));  // on x = hi
  EXPECT_TRUE(segmentCrossesBox({0.0f, -1, 0.5f}, {0.0f, 2, 0.5f}, lo, hi));   // on x = lo
}

}  // namespace
}  // namespace dangermap::kernels
