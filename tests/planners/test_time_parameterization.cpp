#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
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

// Distance (joint-space L2) from q to the piecewise-linear path.
double distanceToPath(const std::vector<Eigen::VectorXd>& path, const Eigen::VectorXd& q) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 1; i < path.size(); ++i) {
    const Eigen::VectorXd d = path[i] - path[i - 1];
    const double len2 = d.squaredNorm();
    const double t = len2 > 0.0 ? std::clamp((q - path[i - 1]).dot(d) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (path[i - 1] + t * d - q).norm());
  }
  return best;
}

TEST(TimeParameterization, RoundedCornersKeepTheLimitsAndStayNearThePath) {
  const auto model = RobotModel::fromFile(test::ur5UrdfPath());
  std::mt19937 rng(11);
  const auto always = [](const Eigen::VectorXd&, const Eigen::VectorXd&) { return true; };
  TimeParameterizationConfig cfg;
  EXPECT_EQ(cfg.blend_deviation_rad, 0.0);  // off unless asked for
  cfg.blend_deviation_rad = 0.05;
  int rounded = 0, corners = 0;
  for (int trial = 0; trial < 10; ++trial) {
    std::vector<Eigen::VectorXd> path;
    for (int i = 0; i < 6; ++i) path.push_back(0.5 * test::randomJoints(model, rng));
    const JointTrajectory stop = parameterizeTime(model, path, cfg);
    const JointTrajectory blend = parameterizeTime(model, path, cfg, always);
    for (std::size_t i = 1; i + 1 < path.size(); ++i) {
      ++corners;
      if (blend.cornerOverlap(i) > 0.0) ++rounded;
      EXPECT_EQ(stop.cornerOverlap(i), 0.0);  // no motion check: a stop at every corner
    }
    EXPECT_LE(blend.duration(), stop.duration());
    Eigen::VectorXd q, qd, qdd, prev_q = path.front();
    double worst_dev = 0.0;
    for (double t = 0.0; t <= blend.duration() + 1e-9; t += 5e-4) {
      blend.sample(t, q, qd, qdd);
      for (int j = 0; j < 6; ++j) {
        const auto& lim = model.limits()[static_cast<std::size_t>(j)];
        ASSERT_LE(std::abs(qd(j)), 0.5 * lim.velocity * (1 + 1e-9)) << "t " << t;
        ASSERT_LE(std::abs(qdd(j)), 0.6 * lim.acceleration * (1 + 1e-9)) << "t " << t;
        // Continuous: no step larger than the velocity limit allows.
        ASSERT_LE(std::abs(q(j) - prev_q(j)), 0.5 * lim.velocity * 5e-4 * (1 + 1e-6)) << t;
      }
      worst_dev = std::max(worst_dev, distanceToPath(path, q));
      prev_q = q;
    }
    EXPECT_LE(worst_dev, cfg.blend_deviation_rad + 1e-9);
    EXPECT_LT((blend.position(blend.duration()) - path.back()).norm(), 1e-12);
    blend.sample(0.0, q, qd, qdd);
    EXPECT_EQ(qd.norm(), 0.0);
    blend.sample(blend.duration(), q, qd, qdd);
    EXPECT_EQ(qd.norm(), 0.0);
    // The commands integrate to the rounded trajectory and stay within the limits.
    const auto cmds = velocityCommands(blend, 500.0);
    Eigen::VectorXd qi = path.front(), prev = Eigen::VectorXd::Zero(6);
    for (const auto& c : cmds) {
      EXPECT_LT((qi - c.q).norm(), 1e-9);
      for (int j = 0; j < 6; ++j) {
        const auto& lim = model.limits()[static_cast<std::size_t>(j)];
        EXPECT_LE(std::abs(c.qd(j) - prev(j)) * 500.0, 0.6 * lim.acceleration * (1 + 1e-9));
      }
      qi += c.qd / 500.0;
      prev = c.qd;
    }
    EXPECT_LT((qi - path.back()).norm(), 1e-9);
  }
  // Random corners are mostly rounded; the ones that are not break a limit or the
  // deviation even at a sixteenth of the longest overlap.
  EXPECT_GT(rounded, corners / 2);
}

TEST(TimeParameterization, ACornerTheMotionCheckRefusesIsNotRounded) {
  const auto model = RobotModel::fromFile(test::ur5UrdfPath());
  const Eigen::VectorXd a = Eigen::VectorXd::Zero(6);
  Eigen::VectorXd b = a, c = a, d = a;
  b(0) = 0.6;
  c(0) = 0.6;
  c(1) = -0.6;
  d(0) = 1.2;
  d(1) = -0.6;
  const std::vector<Eigen::VectorXd> path{a, b, c, d};
  // Everything within 0.2 rad of the corner at b is "blocked" (an obstacle inside the
  // corner), the corner at c is free to round.
  int checks = 0;
  const auto blocked_near_b = [&](const Eigen::VectorXd&, const Eigen::VectorXd& q1) {
    ++checks;
    return (q1 - b).norm() > 0.2 || std::abs(q1(1)) < 1e-12 || std::abs(q1(0) - 0.6) < 1e-12;
  };
  TimeParameterizationConfig on;
  on.blend_deviation_rad = 0.05;
  const JointTrajectory traj = parameterizeTime(model, path, on, blocked_near_b);
  EXPECT_GT(checks, 0);
  EXPECT_EQ(traj.cornerOverlap(1), 0.0);
  EXPECT_GT(traj.cornerOverlap(2), 0.0);
  // The unrounded corner is passed exactly, at rest.
  Eigen::VectorXd q, qd, qdd;
  traj.sample(traj.waypointTimes()[1], q, qd, qdd);
  EXPECT_LT((q - b).norm(), 1e-12);
  EXPECT_LT(qd.norm(), 1e-12);
  // Refusing every motion gives the trajectory that stops at every corner.
  const auto never = [](const Eigen::VectorXd&, const Eigen::VectorXd&) { return false; };
  const JointTrajectory stopped = parameterizeTime(model, path, on, never);
  EXPECT_DOUBLE_EQ(stopped.duration(), parameterizeTime(model, path).duration());
  EXPECT_LT(traj.duration(), stopped.duration());
  // Blending off: no motion check is asked for.
  TimeParameterizationConfig off;
  off.blend_deviation_rad = 0.0;
  checks = 0;
  EXPECT_DOUBLE_EQ(parameterizeTime(model, path, off, blocked_near_b).duration(),
                   stopped.duration());
  EXPECT_EQ(checks, 0);
}

TEST(TimeParameterization, RejectsBadInput) {
  const auto model = RobotModel::fromFile(test::ur5UrdfPath());
  EXPECT_THROW(parameterizeTime(model, {}), Error);
  TimeParameterizationConfig cfg;
  cfg.velocity_scale = 1.5;
  EXPECT_THROW(parameterizeTime(model, {Eigen::VectorXd::Zero(6)}, cfg), Error);
  cfg = TimeParameterizationConfig{};
  cfg.blend_deviation_rad = -0.1;
  EXPECT_THROW(parameterizeTime(model, {Eigen::VectorXd::Zero(6)}, cfg), Error);
  const auto traj = parameterizeTime(model, {Eigen::VectorXd::Zero(6), Eigen::VectorXd::Ones(6)});
  EXPECT_THROW(velocityCommands(traj, 100.0), Error);
}

}  // namespace
}  // namespace dangermap::planners
