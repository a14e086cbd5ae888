// WorkspaceIndex: the linear cell index and its inverse, against plain integer division.
#include <gtest/gtest.h>

#include <random>

#include "dangermap/engine/danger_map.hpp"

namespace dangermap::engine {
namespace {

VoxelKey referenceKey(const WorkspaceIndex& ws, std::size_t i) {
  const std::size_t nx = static_cast<std::size_t>(ws.nx()), ny = static_cast<std::size_t>(ws.ny());
  return {ws.minKey().x + static_cast<int>(i % nx), ws.minKey().y + static_cast<int>(i / nx % ny),
          ws.minKey().z + static_cast<int>(i / (nx * ny))};
}

TEST(WorkspaceIndex, KeyInvertsIndexOnEveryCellOfSmallCubes) {
  const double res = 0.05;
  for (const Eigen::Vector3d& hi :
       {Eigen::Vector3d(0.0, 0.0, 0.0), Eigen::Vector3d(1.53, 0.2, 0.9),
        Eigen::Vector3d(3.1, 3.1, 3.1), Eigen::Vector3d(0.07, 2.4, 0.01)}) {
    const WorkspaceIndex ws(Eigen::Vector3d(-1.52, -0.01, -0.77), hi, res);
    for (std::size_t i = 0; i < ws.cellCount(); ++i) {
      const VoxelKey k = ws.key(i);
      ASSERT_EQ(k, referenceKey(ws, i)) << "cell " << i;
      ASSERT_EQ(ws.index(k), i);
      ASSERT_TRUE(ws.contains(k));
    }
  }
}

TEST(WorkspaceIndex, KeyIsExactNearTheLargestAllowedCube) {
  // 1021 × 977 × 263 ≈ 2.6e8 cells, just under the 2^28 limit: sample it, and check the last
  // cells and the row ends exactly.
  const double res = 1.0;
  const WorkspaceIndex ws(Eigen::Vector3d(0.5, 0.5, 0.5), Eigen::Vector3d(1020.5, 976.5, 262.5),
                          res);
  ASSERT_EQ(ws.nx(), 1021);
  ASSERT_EQ(ws.ny(), 977);
  ASSERT_EQ(ws.nz(), 263);
  std::mt19937_64 rng(11);
  std::uniform_int_distribution<std::size_t> cell(0, ws.cellCount() - 1);
  for (int t = 0; t < 200000; ++t) {
    const std::size_t i = cell(rng);
    ASSERT_EQ(ws.key(i), referenceKey(ws, i)) << "cell " << i;
  }
  for (std::size_t i = ws.cellCount() - 5000; i < ws.cellCount(); ++i) {
    ASSERT_EQ(ws.key(i), referenceKey(ws, i)) << "cell " << i;
  }
  for (std::size_t row = 0; row < 5000; ++row) {
    const std::size_t i = row * static_cast<std::size_t>(ws.nx()) - (row > 0 ? 1 : 0);
    ASSERT_EQ(ws.key(i), referenceKey(ws, i)) << "cell " << i;
  }
}

}  // namespace
}  // namespace dangermap::engine
