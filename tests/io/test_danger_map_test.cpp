// The danger-map construction test on a short run of the shipped scenario, and the PNG
// writer it uses.
#include <gtest/gtest.h>

#include <filesystem>

#include "dangermap/error.hpp"
#include "dangermap/hw/sim/danger_map_test.hpp"
#include "dangermap/io/png_image.hpp"
#include "dangermap/io/scenario_yaml.hpp"
#include "io_test_support.hpp"

namespace dangermap {
namespace {

// The shipped scenario, its workcell and the default settings.
class DangerMapTest : public ::testing::Test {
 protected:
  hw::sim::Scenario scenario =
      io::loadScenario((io::test::sourceDir() / "config/scenarios/danger_map_test.yaml").string());
  hw::sim::WorkcellConfig workcell = io::loadWorkcellConfig(scenario.workcell_path);
  hw::sim::DangerMapTestConfig cfg;
};

TEST_F(DangerMapTest, ShortRunMapsTheCarriedObjectNotTheRobot) {
  const auto r = hw::sim::runDangerMapTest(workcell, scenario, cfg, 1, 3.0);
  EXPECT_NEAR(r.simulated_s, 3.0, 0.01);
  EXPECT_EQ(r.repetitions, 1);
  EXPECT_GT(r.frames_integrated, 100u);
  EXPECT_GT(r.points_self_filtered, 10000u);  // the arm is in view of every camera
  EXPECT_GT(r.samples, 25u);
  ASSERT_EQ(r.rings.size(), 3u);
  EXPECT_EQ(r.rings[0].name, "inner");
  EXPECT_EQ(r.rings[2].name, "outer");
  // After 3 s the object has only run part of the inner circle: voxels there, with costs,
  // and none yet in the footprints of the middle and outer circles alone.
  EXPECT_GT(r.rings[0].voxels, 10u);
  EXPECT_GT(r.rings[0].mean_cost, 0.0);
  EXPECT_EQ(r.rings[1].voxels, 0u);
  EXPECT_EQ(r.rings[2].voxels, 0u);
  EXPECT_EQ(r.shared.name, "shared");
  EXPECT_EQ(r.off_path.name, "off_path");
  ASSERT_EQ(r.rings_nearest_radius.size(), 3u);
  EXPECT_GT(r.rings_nearest_radius[0].voxels, 0u);
  // The wrist F200 sees only the carried box, nearer than its minimum range.
  EXPECT_GT(r.frames_empty, 80u);
  EXPECT_EQ(r.frames_integrated + r.frames_empty, r.frames);
  for (const auto& ring : r.rings) {
    if (ring.voxels == 0) continue;
    EXPECT_NEAR(ring.band_share[0] + ring.band_share[1] + ring.band_share[2], 1.0, 1e-9);
  }
  // No voxel stands where only the robot's own links were (the base column at 0.2-0.4 m
  // height, inside the shoulder): the self-filter keeps the robot out of the map.
  std::size_t in_base = 0;
  for (const auto& [k, c] : r.averaged) {
    const Eigen::Vector3d p = kernels::keyToPoint(k, r.resolution_m);
    if (p.head<2>().norm() < 0.04 && p.z() > 0.2 && p.z() < 0.4) ++in_base;
  }
  EXPECT_EQ(in_base, 0u);
  // Swept-footprint rings need the three circles.
  hw::sim::Scenario no_circles = scenario;
  no_circles.motion.segments.resize(1);
  EXPECT_THROW(hw::sim::runDangerMapTest(workcell, no_circles, cfg, 1, 0.5), Error);
  EXPECT_THROW(hw::sim::runDangerMapTest(
                   workcell, scenario,
                   [] {
                     hw::sim::DangerMapTestConfig bad;
                     bad.sample_period_s = 0.0;
                     return bad;
                   }(),
                   1, 1.0),
               Error);
}

// The arm starts at its rest pose, 0.5 m out, and reaches the inner circle about 1 s after
// the script starts running it (the 0.5 s approach is too short for the move from rest).
// Until the tool is on the circle the object's sweep is the lead-in, not the inner ring.
TEST_F(DangerMapTest, TheLeadInFromTheRestPoseMarksNoRing) {
  const auto early = hw::sim::runDangerMapTest(workcell, scenario, cfg, 1, 1.2);
  ASSERT_EQ(early.rings.size(), 3u);
  EXPECT_EQ(early.rings[0].voxels, 0u);  // still on its way: no voxel is the inner ring's
  EXPECT_GT(early.off_path.voxels + early.shared.voxels, 0u);  // but the object was mapped
  const auto later = hw::sim::runDangerMapTest(workcell, scenario, cfg, 1, 3.0);
  EXPECT_GT(later.rings[0].voxels, 10u);  // on the circle from about 1.5 s
  hw::sim::DangerMapTestConfig bad = cfg;
  bad.on_circle_tolerance_m = 0.0;
  EXPECT_THROW(hw::sim::runDangerMapTest(workcell, scenario, bad, 1, 0.5), Error);
}

TEST(PngImage, RoundTripAndErrors) {
  io::RgbImage img(7, 5, 10, 20, 30);
  img.set(3, 2, 200, 100, 50);
  img.fillRect(5, 0, 9, 2, 1, 2, 3);  // clipped at the right edge
  const auto path = (std::filesystem::temp_directory_path() / "dangermap_png_test.png").string();
  io::writePng(path, img);
  const io::RgbImage back = io::readPng(path);
  EXPECT_EQ(back.width, 7);
  EXPECT_EQ(back.height, 5);
  EXPECT_EQ(back.rgb, img.rgb);
  std::filesystem::remove(path);
  io::RgbImage broken;
  EXPECT_THROW(io::writePng(path, broken), Error);
  EXPECT_THROW(io::readPng("/nonexistent/dir/x.png"), Error);
  EXPECT_THROW(io::RgbImage(0, 3), Error);
}

}  // namespace
}  // namespace dangermap
