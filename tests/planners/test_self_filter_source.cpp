// The self-filter's pose source: joint-state history, capsule re-fitting, and the integrator
// dropping the robot's own points with it.
#include <gtest/gtest.h>

#include <random>

#include "dangermap/error.hpp"
#include "dangermap/planners/self_filter.hpp"
#include "planners_test_support.hpp"

namespace dangermap::planners {
namespace {

Eigen::VectorXd vec(std::initializer_list<double> v) {
  Eigen::VectorXd q(static_cast<Eigen::Index>(v.size()));
  Eigen::Index i = 0;
  for (const double x : v) q(i++) = x;
  return q;
}

TEST(JointStateHistory, InterpolatesHoldsAndRefusesGaps) {
  JointStateHistory h(8);
  EXPECT_FALSE(h.at(0.0, 1.0));
  ASSERT_TRUE(h.add(1.0, vec({0.0, 1.0})));
  ASSERT_TRUE(h.add(1.01, vec({1.0, 3.0})));
  ASSERT_TRUE(h.add(2.0, vec({2.0, 3.0})));            // 0.99 s after the previous state
  EXPECT_FALSE(h.add(2.0, vec({5.0, 5.0})));           // not newer
  EXPECT_FALSE(h.add(1.5, vec({5.0, 5.0})));           // older
  EXPECT_FALSE(h.add(3.0, vec({5.0})));                // other size
  EXPECT_FALSE(h.add(3.0, vec({std::nan(""), 0.0})));  // not finite
  EXPECT_FALSE(h.add(std::numeric_limits<double>::infinity(), vec({0.0, 0.0})));
  EXPECT_EQ(h.size(), 3u);
  EXPECT_TRUE(h.at(1.005, 0.05)->isApprox(vec({0.5, 2.0})));
  EXPECT_EQ(*h.at(1.0, 0.05), vec({0.0, 1.0}));  // exact hit
  EXPECT_FALSE(h.at(0.99, 0.05));                // before the oldest
  EXPECT_FALSE(h.at(1.5, 0.05));                 // in the 0.99 s gap
  EXPECT_TRUE(h.at(1.5, 1.0)->isApprox(vec({1.0 + 0.49 / 0.99, 3.0}), 1e-12));
  EXPECT_EQ(*h.at(2.04, 0.05), vec({2.0, 3.0}));  // held just after the newest
  EXPECT_FALSE(h.at(2.06, 0.05));                 // stale
  EXPECT_FALSE(h.at(std::nan(""), 1.0));
  for (int k = 0; k < 20; ++k) ASSERT_TRUE(h.add(3.0 + k, vec({0.0, 0.0})));
  EXPECT_EQ(h.size(), 8u);  // bounded
  EXPECT_EQ(h.newestStamp(), 22.0);
  EXPECT_THROW(JointStateHistory(0), Error);
}

TEST(SelfFilterConfig, RejectsBadValues) {
  const RobotModel model = RobotModel::fromFile(test::ur5UrdfPath());
  SelfFilterConfig c;
  c.padding_m = -0.001;
  EXPECT_THROW(SelfFilter(model, c), Error);
  c = {};
  c.max_gap_s = 0.0;
  EXPECT_THROW(SelfFilter(model, c), Error);
  c = {};
  c.refit_threshold = std::nan("");
  EXPECT_THROW(SelfFilter(model, c), Error);
  c = {};
  c.history_size = 1;
  EXPECT_THROW(SelfFilter(model, c), Error);
}

TEST(SelfFilter, PosesPaddedCapsulesAtTheStampAndRefitsOnlyOnMotion) {
  const RobotModel model = RobotModel::fromFile(test::ur5UrdfPath());
  SelfFilter sf(model);
  std::vector<kernels::Capsule> body;
  EXPECT_FALSE(sf.bodyAt(0.0, body));  // no joint state yet: unknown
  const Eigen::VectorXd q0 = vec({0.1, -1.2, 1.3, -0.4, 1.5, 0.2});
  const Eigen::VectorXd q1 = vec({0.3, -1.0, 1.1, -0.6, 1.5, 0.2});
  ASSERT_TRUE(sf.addJointState(1.0, q0));
  ASSERT_TRUE(sf.addJointState(1.02, q1));
  EXPECT_FALSE(sf.addJointState(1.03, vec({0.0, 0.0})));  // wrong size

  ASSERT_TRUE(sf.bodyAt(1.01, body));
  const Eigen::VectorXd mid = 0.5 * (q0 + q1);
  const auto expected = model.collisionCapsules(mid, 0.005);
  ASSERT_EQ(body.size(), expected.size());
  for (std::size_t i = 0; i < body.size(); ++i) {
    EXPECT_LT((body[i].a.cast<double>() - expected[i].a).norm(), 1e-6);
    EXPECT_LT((body[i].b.cast<double>() - expected[i].b).norm(), 1e-6);
    EXPECT_NEAR(body[i].radius, expected[i].radius, 1e-7);
  }
  EXPECT_EQ(sf.refits(), 1u);
  // A stamp whose interpolated joints moved less than the threshold reuses the fit.
  ASSERT_TRUE(sf.bodyAt(1.01 + 1e-5, body));
  EXPECT_EQ(sf.refits(), 1u);
  EXPECT_EQ(sf.reuses(), 1u);
  ASSERT_TRUE(sf.bodyAt(1.02, body));  // moved 0.1 rad
  EXPECT_EQ(sf.refits(), 2u);
  EXPECT_FALSE(sf.bodyAt(1.2, body));  // 0.18 s after the newest state: unknown
  EXPECT_TRUE(body.empty());
}

TEST(SelfFilter, TheIntegratorDropsTheRobotsSurfaceButNotTheScene) {
  const RobotModel model = RobotModel::fromFile(test::ur5UrdfPath());
  const Eigen::VectorXd q = vec({0.4, -1.3, 1.6, -1.9, -1.57, 0.0});
  // Points on the unpadded links' surfaces (the robot as a camera sees it), and scene
  // points on a table 1 cm below the base and 2–20 cm away from every link.
  const auto links = model.collisionCapsules(q, 0.0);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  kernels::Frame f;
  f.camera_id = 0;
  f.stamp_s = 2.0;
  std::size_t robot_points = 0;
  for (const auto& c : links) {
    for (int k = 0; k < 400; ++k) {
      // A direction across the axis: the point then lies on the capsule's side surface.
      Eigen::Vector3d dir(u(rng), u(rng), u(rng));
      const Eigen::Vector3d axis = (c.b - c.a).normalized();
      dir -= dir.dot(axis) * axis;
      if (dir.norm() < 1e-3) continue;
      const double t = 0.5 * (u(rng) + 1.0);
      const Eigen::Vector3d p = c.a + t * (c.b - c.a) + c.radius * dir.normalized();
      if (p.z() < 0.0 ||
          kernels::minCapsuleSetDistance(links, {kernels::CapsuleD{p, p, 0.0}}) < -1e-6) {
        continue;  // below the table, or inside another link (not visible)
      }
      f.points.push_back(float(p.x()), float(p.y()), float(p.z()));
      ++robot_points;
    }
  }
  std::size_t scene_points = 0;
  while (scene_points < 3000) {
    const Eigen::Vector3d p(0.9 * u(rng), 0.9 * u(rng), 0.2 * (u(rng) + 1.0));
    const double d = kernels::minCapsuleSetDistance(links, {kernels::CapsuleD{p, p, 0.0}});
    if (d < 0.02 || d > 0.2) continue;
    f.points.push_back(float(p.x()), float(p.y()), float(p.z()));
    ++scene_points;
  }
  ASSERT_GT(robot_points, 2000u);

  engine::IntegratorConfig cfg;
  cfg.num_threads = 1;
  cfg.preprocess.downsample = false;
  cfg.preprocess.outlier_stage = engine::OutlierStage::kOff;
  engine::Integrator integ(cfg);
  SelfFilter sf(model);
  ASSERT_TRUE(sf.addJointState(1.99, q));
  integ.setRobotBody(sf.bodyFunction());
  const auto st = integ.integrate(f);
  ASSERT_EQ(st.status, engine::FrameStatus::kIntegrated);
  EXPECT_EQ(st.self_filtered, robot_points);
  // With 5 mm padding nothing 2 cm away goes.
  EXPECT_EQ(st.points_in - st.self_filtered - st.cropped, scene_points);
}

}  // namespace
}  // namespace dangermap::planners
