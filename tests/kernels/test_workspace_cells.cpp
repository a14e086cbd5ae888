#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "common/simd_levels.hpp"
#include "dangermap/kernels/workspace_cells.hpp"

namespace dangermap::kernels {
namespace {

TEST(WorkspaceCells, SimdEqualsReferenceOnRandomAndEdgePoints) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1.8f, 1.8f);
  std::vector<float> x, y, z;
  for (int i = 0; i < 200000; ++i) {
    x.push_back(u(rng));
    y.push_back(u(rng));
    z.push_back(u(rng));
  }
  // Exact voxel faces, the sphere surface, the box faces, negative zero.
  for (int i = -40; i <= 40; ++i) {
    const float f = 0.05f * static_cast<float>(i);
    x.push_back(f);
    y.push_back(-f);
    z.push_back(0.0f);
    x.push_back(1.5f);
    y.push_back(0.0f);
    z.push_back(0.0f);
    x.push_back(-0.0f);
    y.push_back(0.3f);
    z.push_back(-0.3f);
    x.push_back(std::nextafter(0.05f * i, 10.0f));
    y.push_back(std::nextafter(0.05f * i, -10.0f));
    z.push_back(0.05f * i);
  }
  for (bool box : {false, true}) {
    WorkspaceCellParams p;
    p.radius2 = 1.5f * 1.5f;
    p.use_box = box;
    for (int a = 0; a < 3; ++a) {
      p.box_min[a] = -1.0f;
      p.box_max[a] = 0.9f;
      p.lo[a] = -31;
      p.n[a] = 62;
    }
    p.inv_resolution = 1.0 / 0.05;
    std::vector<std::uint32_t> ref(x.size());
    workspaceCellsReference(x.data(), y.data(), z.data(), x.size(), p, ref.data());
    // Every SIMD path this CPU has, and the portable loop.
    for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
      const test::ScopedSimdCap cap(level);
      std::vector<std::uint32_t> fast(x.size());
      workspaceCells(x.data(), y.data(), z.data(), x.size(), p, fast.data());
      std::size_t inside = 0;
      for (std::size_t i = 0; i < x.size(); ++i) {
        ASSERT_EQ(fast[i], ref[i]) << toString(level) << ", point " << i << " (" << x[i] << ", "
                                   << y[i] << ", " << z[i] << ")";
        inside += fast[i] != kNoCell;
      }
      EXPECT_GT(inside, 1000u);
      EXPECT_LT(inside, x.size());
    }
  }
}

TEST(WorkspaceCells, KeysFollowOctomapRounding) {
  WorkspaceCellParams p;
  p.radius2 = 0.0f;  // no sphere
  p.inv_resolution = 1.0 / 0.05;
  for (int a = 0; a < 3; ++a) {
    p.lo[a] = -10;
    p.n[a] = 20;
  }
  const float xs[] = {0.0f, -0.0001f, 0.05f, 0.049999f, -0.05f, 0.4999f};
  // float(±0.05) is 0.0500000007: ×20 lands just past ±1, so −0.05f falls in voxel −2.
  const std::int32_t keys[] = {0, -1, 1, 0, -2, 9};
  for (int i = 0; i < 6; ++i) {
    const float zero = 0.0f;
    std::uint32_t cell;
    workspaceCells(&xs[i], &zero, &zero, 1, p, &cell);
    EXPECT_EQ(cell, static_cast<std::uint32_t>(keys[i] + 10 + 20 * (10 + 20 * 10))) << xs[i];
  }
}

}  // namespace
}  // namespace dangermap::kernels
