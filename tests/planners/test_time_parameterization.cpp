#include <gtest/gtest.h>

#include <random>

#include "dangermap/error.hpp"
#include "dangermap/planners/time_parameterization.hpp"
#include "planners_test_support.hpp"

namespace dangermap::planners {
namespace {

TEST(TimeParameterization, NeverExceedsScaledLimitsAndReachesEveryWaypoint) {
  const auto model = RobotModel::fromFile(test::ur5UrdfPath());
  std::mt19937 rng(5);
  for (int trial = 0; trial < 10; ++trial) {
    std::vector<Eigen::VectorXd> path;
    for (int i = 0; i < 4; ++i) path.push_back(0.5 * test::randomJoints(model, rng));
    const JointTrajectory traj = parameterizeTime(model, path);
    ASSERT_GT(traj.duration(), 0.0);
    for (std::size_t i = 0; i < path.size(); ++i) {
      EXPECT_LT((traj.position(traj.waypointTimes()[i]) - path[i]).norm(), 1e-9);
    }
    for (double rate : {125.0, 500.0}) {
      const auto cmds = velocityCommands(traj, rate);
      Eigen::VectorXd q = path.front();
      Eigen::VectorXd prev = Eigen::VectorXd::Zero(6);
      double worst_v = 0.0, worst_a = 0.0;
      for (const auto& c : cmds) {
        for (int j = 0; j < 6; ++j) {
          const auto& lim = model.limits()[static_cast<std::size_t>(j)];
          worst_v = std::max(worst_v, std::abs(c.qd(j)) / (0.5 * lim.velocity));
          worst_a =
              std::max(worst_a, std::abs(c.qd(j) - prev(j)) * rate / (0.6 * lim.acceleration));
        }
        EXPECT_LT((q - c.q).norm(), 1e-9);  // integrating the commands follows the trajectory
        q += c.qd / rate;
        prev = c.qd;
      }
      EXPECT_LE(worst_v, 1.0 + 1e-9);
      EXPECT_LE(worst_a, 1.0 + 1e-9);
      EXPECT_GT(worst_v, 0.3);  // limits used, not a crawl
      EXPECT_LT((q - path.back()).norm(), 1e-9);
      EXPECT_EQ(cmds.back().qd.norm(), 0.0);
    }
    // The continuous profile: velocity and acceleration within the limits, acceleration
    // continuous (zero at each waypoint).
    Eigen::VectorXd q, qd, qdd;
    for (double t = 0.0; t <= traj.duration(); t += 0.001) {
      traj.sample(t, q, qd, qdd);
      for (int j = 0; j < 6; ++j) {
        const auto& lim = model.limits()[static_cast<std::size_t>(j)];
        EXPECT_LE(std::abs(qd(j)), 0.5 * lim.velocity * (1 + 1e-9));
        EXPECT_LE(std::abs(qdd(j)), 0.6 * lim.acceleration * (1 + 1e-9));
      }
    }
    for (double tw : traj.waypointTimes()) {
      traj.sample(tw, q, qd, qdd);
      EXPECT_LT(qdd.norm(), 1e-9);
      EXPECT_LT(qd.norm(), 1e-9);
    }
  }
}

TEST(TimeParameterization, RejectsBadInput) {
  const auto model = RobotModel::fromFile(test::ur5UrdfPath());
  EXPECT_THROW(parameterizeTime(model, {}), Error);
  TimeParameterizationConfig cfg;
  cfg.velocity_scale = 1.5;
  EXPECT_THROW(parameterizeTime(model, {Eigen::VectorXd::Zero(6)}, cfg), Error);
  const auto traj = parameterizeTime(model, {Eigen::VectorXd::Zero(6), Eigen::VectorXd::Ones(6)});
  EXPECT_THROW(velocityCommands(traj, 100.0), Error);
}

}  // namespace
}  // namespace dangermap::planners
