#include <gtest/gtest.h>
#include <octomap/AbstractOcTree.h>
#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include "common/octomap_keys.hpp"
#include "common/synthetic.hpp"
#include "dangermap/engine/integrator.hpp"
#include "dangermap/engine/octomap_mirror.hpp"
#include "dangermap/error.hpp"

namespace dangermap {
namespace {

using kernels::VoxelKey;

using testing::fromOctomap;

engine::IntegratorConfig config() {
  engine::IntegratorConfig c;
  c.ray_mode = engine::RayMode::kExact;
  c.preprocess.downsample = false;
  c.preprocess.outlier_stage = engine::OutlierStage::kOff;
  return c;
}

TEST(OctomapMirror, TracksTheMapIncrementallyAndExportsFilesOctomapReads) {
  engine::Integrator integ(config());
  engine::OctomapMirror mirror(integ.map());
  const Eigen::Vector3d eye(1.8, 0.6, 1.2);
  for (int i = 0; i < 5; ++i) {
    auto boxes = testing::defaultBoxes();
    boxes.push_back({{-0.1, -0.5 + 0.2 * i, 0.0}, {0.0, -0.4 + 0.2 * i, 0.8}});
    integ.integrate(testing::renderBoxes(boxes, testing::lookAt(eye, {0, 0, 0.3}), 160, 120, 96,
                                         0.1 * i, 0, 0.002, 5));
    mirror.sync();
    EXPECT_EQ(mirror.dangerLeafCount(), integ.map().costedCount()) << "frame " << i;
    EXPECT_EQ(mirror.occupiedNowLeafCount(), integ.map().occupiedNowKeys().size());
  }
  // The mirrored danger tree holds the same voxels with probability = cost.
  const auto* tree = static_cast<const octomap::OcTree*>(mirror.dangerTree());
  std::size_t checked = 0;
  for (auto it = tree->begin_leafs(); it != tree->end_leafs(); ++it) {
    const VoxelKey k = fromOctomap(it.getKey());
    ASSERT_NEAR(it->getOccupancy(), integ.map().cost(k), 1e-4) << "key " << k.x;
    ++checked;
  }
  EXPECT_GT(checked, 100u);

  const auto dir = std::filesystem::temp_directory_path() / "dangermap_mirror_test";
  std::filesystem::create_directories(dir);
  const std::string ot = (dir / "danger.ot").string();
  const std::string full = (dir / "danger_full.ot").string();
  const std::string bt = (dir / "occupied_now.bt").string();
  mirror.writeColorOt(ot);
  mirror.writeDangerOt(full);
  mirror.writeOccupiedNowBt(bt);

  // Read back with OctoMap's own readers.
  std::unique_ptr<octomap::AbstractOcTree> read(octomap::AbstractOcTree::read(ot));
  ASSERT_TRUE(read);
  auto* color = dynamic_cast<octomap::ColorOcTree*>(read.get());
  ASSERT_NE(color, nullptr) << "type " << read->getTreeType();
  std::map<VoxelKey, float> from_file;
  for (auto it = color->begin_leafs(); it != color->end_leafs(); ++it) {
    from_file[fromOctomap(it.getKey())] = static_cast<float>(2.0 * it->getOccupancy() - 1.0);
    const auto expected = engine::riskColour(integ.map().cost(fromOctomap(it.getKey())));
    EXPECT_EQ(it->getColor().r, expected.r);
    EXPECT_EQ(it->getColor().g, expected.g);
  }
  std::map<VoxelKey, float> in_map;
  integ.map().forEachCosted([&](const VoxelKey& k, float c) { in_map[k] = c; });
  ASSERT_EQ(from_file.size(), in_map.size());
  for (const auto& [k, c] : in_map) {
    ASSERT_TRUE(from_file.count(k));
    EXPECT_NEAR(from_file[k], c, 2e-4);
  }

  std::unique_ptr<octomap::AbstractOcTree> read_full(octomap::AbstractOcTree::read(full));
  ASSERT_TRUE(read_full);
  EXPECT_EQ(dynamic_cast<octomap::OcTree*>(read_full.get())->getNumLeafNodes(), in_map.size());

  octomap::OcTree binary(0.05);
  ASSERT_TRUE(binary.readBinary(bt));
  std::size_t occupied = 0;
  for (auto it = binary.begin_leafs(); it != binary.end_leafs(); ++it) {
    if (binary.isNodeOccupied(*it)) {
      // writeBinary prunes: a leaf may stand for 8^n voxels.
      const int n = static_cast<int>(std::lround(it.getSize() / 0.05));
      occupied += static_cast<std::size_t>(n) * n * n;
      EXPECT_TRUE(integ.map().isOccupiedNow(fromOctomap(it.getKey())));
    }
  }
  EXPECT_EQ(occupied, integ.map().occupiedNowKeys().size());
  std::filesystem::remove_all(dir);
}

TEST(OctomapMirror, RiskColoursRunGreenOrangeRed) {
  const auto g = engine::riskColour(0.0f), o = engine::riskColour(0.5f),
             r = engine::riskColour(1.0f);
  EXPECT_GT(g.g, g.r);
  EXPECT_GT(o.r, 200);
  EXPECT_GT(o.g, 100);
  EXPECT_GT(r.r, 200);
  EXPECT_LT(r.g, 10);
}

TEST(OctomapMirror, UnwritablePathThrows) {
  engine::DangerMap map(engine::MapConfig{});
  engine::OctomapMirror mirror(map);
  EXPECT_THROW(mirror.writeColorOt("/nonexistent-dir/x.ot"), Error);
  EXPECT_THROW(mirror.writeOccupiedNowBt("/nonexistent-dir/x.bt"), Error);
}

}  // namespace
}  // namespace dangermap
