// The robot self-filter inside the integrator: the body's own points never reach the map,
// and a frame whose robot pose is unknown is rejected without touching the map.
#include <gtest/gtest.h>

#include "common/synthetic.hpp"
#include "dangermap/engine/integrator.hpp"

namespace dangermap {
namespace {

using engine::FrameStatus;
using engine::FreeSpaceBackend;
using engine::Integrator;
using engine::IntegratorConfig;
using kernels::Capsule;
using kernels::Frame;
using kernels::VoxelKey;
using testing::Box;

// A floor and a 10 cm × 10 cm × 60 cm "link" standing on it; the capsule covers the link
// with a 5 mm pad (half-diagonal of the section 7.07 cm).
const Box kLink{{0.30, -0.05, 0.0}, {0.40, 0.05, 0.60}};
const Capsule kBody{{0.35f, 0.0f, 0.0f}, {0.35f, 0.0f, 0.60f}, 0.0707f + 0.005f};

Frame linkFrame(double stamp, bool organised) {
  const std::vector<Box> boxes{{{-1.4, -1.4, -0.05}, {1.4, 1.4, 0.0}}, kLink};
  Frame f = testing::renderBoxes(boxes, testing::lookAt({1.3, 0.8, 0.9}, {0.3, 0.0, 0.2}), 160, 120,
                                 120.0, stamp, 0);
  f.organised = organised;
  return f;
}

// Occupied voxels whose centre lies inside the link box (grown by one voxel).
std::size_t linkVoxels(const Integrator& integ) {
  std::size_t n = 0;
  const double res = integ.config().map.resolution_m;
  integ.map().forEachCosted([&](const VoxelKey& k, float) {
    const Eigen::Vector3d c = kernels::keyToPoint(k, res);
    if ((c.array() > kLink.lo.array() - res).all() && (c.array() < kLink.hi.array() + res).all() &&
        c.z() > 0.05) {
      ++n;
    }
  });
  return n;
}

class SelfFilter : public ::testing::TestWithParam<bool> {};

TEST_P(SelfFilter, RemovesTheBodysPointsAndKeepsTheRest) {
  const bool organised = GetParam();
  IntegratorConfig cfg;
  cfg.num_threads = 1;
  Integrator plain(cfg), filtered(cfg);
  std::vector<double> asked;
  filtered.setRobotBody([&](double stamp_s, std::vector<Capsule>& out) {
    asked.push_back(stamp_s);
    out.push_back(kBody);
    return true;
  });
  const Frame f = linkFrame(1.0, organised);
  const auto a = plain.integrate(f);
  const auto b = filtered.integrate(f);
  ASSERT_EQ(a.status, FrameStatus::kIntegrated);
  ASSERT_EQ(b.status, FrameStatus::kIntegrated);
  EXPECT_EQ(asked, std::vector<double>{1.0});
  EXPECT_EQ(a.self_filtered, 0u);
  EXPECT_GT(b.self_filtered, 200u);
  EXPECT_EQ(filtered.counters().points_self_filtered, b.self_filtered);
  EXPECT_GT(linkVoxels(plain), 10u);  // without the filter the link is an obstacle
  EXPECT_EQ(linkVoxels(filtered), 0u);
  // The floor is the same in both maps, away from the link's footprint and shadow.
  std::size_t floor_plain = 0, floor_filtered = 0;
  plain.map().forEachCosted([&](const VoxelKey& k, float) { floor_plain += k.z < 0 ? 1 : 0; });
  filtered.map().forEachCosted(
      [&](const VoxelKey& k, float) { floor_filtered += k.z < 0 ? 1 : 0; });
  EXPECT_GT(floor_plain, 100u);
  EXPECT_GE(floor_filtered + 5, floor_plain);
  if (organised) {
    EXPECT_EQ(b.backend, FreeSpaceBackend::kProjective);
  }
}

TEST_P(SelfFilter, FreeSpaceThroughTheFilteredBodyStillClearsItsOldCost) {
  // Frame 1 without the filter puts cost on the link; once the filter knows the body, the
  // next frame does not mark it occupied again (its old cost holds or decays where rays
  // graze it), while the floor is refreshed.
  const bool organised = GetParam();
  IntegratorConfig cfg;
  cfg.num_threads = 1;
  Integrator integ(cfg);
  integ.integrate(linkFrame(1.0, organised));
  const std::size_t before = linkVoxels(integ);
  ASSERT_GT(before, 10u);
  integ.setRobotBody([](double, std::vector<Capsule>& out) {
    out.push_back(kBody);
    return true;
  });
  const auto st = integ.integrate(linkFrame(2.0, organised));
  EXPECT_EQ(st.status, FrameStatus::kIntegrated);
  EXPECT_GT(st.self_filtered, 200u);
  EXPECT_EQ(st.apply.reset > 0, true);
  // No link voxel is occupied at t = 2 (the occupied-now window is 0.25 s), the floor is.
  std::size_t link_now = 0, floor_now = 0;
  const double res = cfg.map.resolution_m;
  integ.map().forEachCosted([&](const VoxelKey& k, float) {
    const Eigen::Vector3d c = kernels::keyToPoint(k, res);
    if (!integ.map().isOccupiedNow(k, 2.0)) return;
    if ((c.array() > kLink.lo.array()).all() && (c.array() < kLink.hi.array()).all()) ++link_now;
    if (k.z < 0) ++floor_now;
  });
  EXPECT_EQ(link_now, 0u);
  EXPECT_GT(floor_now, 100u);
}

TEST_P(SelfFilter, RayMaskRemovesNoisyPointsBehindTheBody) {
  // Depth noise (σ = 5 mm) pushes some of the link's points behind its surface along their
  // rays; with a capsule that only just covers the link the capsule test keeps a few, the ray
  // mask (2 cm tolerance, 4σ) none.
  const bool organised = GetParam();
  const std::vector<Box> boxes{{{-1.4, -1.4, -0.05}, {1.4, 1.4, 0.0}}, kLink};
  Frame f = testing::renderBoxes(boxes, testing::lookAt({1.3, 0.8, 0.9}, {0.3, 0.0, 0.2}), 160, 120,
                                 120.0, 1.0, 0, 0.005, 7);
  f.organised = organised;
  const Capsule tight{kBody.a, kBody.b, 0.0708f};
  IntegratorConfig cfg;
  cfg.num_threads = 1;
  cfg.preprocess.downsample = false;
  cfg.preprocess.outlier_stage = engine::OutlierStage::kOff;
  Integrator caps(cfg);
  cfg.self_filter = engine::SelfFilterMode::kRayMask;
  Integrator mask(cfg);
  const auto body = [&](double, std::vector<Capsule>& out) {
    out.push_back(tight);
    return true;
  };
  caps.setRobotBody(body);
  mask.setRobotBody(body);
  const auto a = caps.integrate(f);
  const auto b = mask.integrate(f);
  ASSERT_EQ(b.status, FrameStatus::kIntegrated);
  EXPECT_GT(b.self_filtered, a.self_filtered);
  EXPECT_GT(linkVoxels(caps), 0u);
  EXPECT_EQ(linkVoxels(mask), 0u);
}

INSTANTIATE_TEST_SUITE_P(OrganisedAndNot, SelfFilter, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& i) {
                           return i.param ? "organised" : "unorganised";
                         });

TEST(SelfFilterFailSafe, UnknownRobotPoseRejectsTheFrameAndKeepsTheMap) {
  IntegratorConfig cfg;
  cfg.num_threads = 1;
  Integrator integ(cfg);
  bool known = true;
  integ.setRobotBody([&](double, std::vector<Capsule>& out) {
    if (!known) return false;
    out.push_back(kBody);
    return true;
  });
  ASSERT_EQ(integ.integrate(linkFrame(1.0, true)).status, FrameStatus::kIntegrated);
  const std::size_t costed = integ.map().costedCount();
  const auto seq = integ.snapshot()->sequence();
  known = false;
  const auto st = integ.integrate(linkFrame(2.0, true));
  EXPECT_EQ(st.status, FrameStatus::kNoRobotState);
  EXPECT_STREQ(engine::toString(st.status), "no_robot_state");
  EXPECT_EQ(integ.map().costedCount(), costed);
  EXPECT_EQ(integ.snapshot()->sequence(), seq);  // nothing published
  EXPECT_EQ(integ.counters().frames_no_robot_state, 1u);
  EXPECT_EQ(integ.map().cameraStamp(0), 1.0);
  // In a batch the other cameras' frames still go in.
  std::vector<Frame> batch{linkFrame(3.0, true), linkFrame(3.0, true)};
  batch[1].camera_id = 1;
  int calls = 0;
  integ.setRobotBody([&](double, std::vector<Capsule>& out) {
    out.push_back(kBody);
    return ++calls != 1;  // the first frame asked has no pose
  });
  const auto sts = integ.integrateBatch(batch);
  EXPECT_EQ(calls, 2);
  EXPECT_EQ(sts[0].status, FrameStatus::kNoRobotState);
  EXPECT_EQ(sts[1].status, FrameStatus::kIntegrated);
  EXPECT_GT(sts[1].self_filtered, 200u);
  // Turning the filter off integrates the robot's points again.
  integ.setRobotBody({});
  const auto off = integ.integrate(linkFrame(4.0, true));
  EXPECT_EQ(off.status, FrameStatus::kIntegrated);
  EXPECT_EQ(off.self_filtered, 0u);
}

}  // namespace
}  // namespace dangermap
