// removeWaypointsNotRaisingValue, the planners' optional last step of smoothing
// (PlannerConfig::remove_waypoints), on paths in a plane, against what each case must leave.
#include <gtest/gtest.h>

#include <cmath>

#include "path_smoothing.hpp"

namespace dangermap::planners::detail {
namespace {

using Path = std::vector<Eigen::VectorXd>;

Eigen::VectorXd q(double x, double y) {
  Eigen::VectorXd v(2);
  v << x, y;
  return v;
}

double length(const Eigen::VectorXd& a, const Eigen::VectorXd& b) { return (b - a).norm(); }

bool everywhereFree(const Eigen::VectorXd&, const Eigen::VectorXd&) { return true; }

// Two walls, along x = 0.5 and x = 1.5 for y < 2: a motion is blocked when it crosses
// either, sampled.
bool aroundTheWalls(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  for (int k = 0; k <= 400; ++k) {
    const Eigen::VectorXd p = a + (k / 400.0) * (b - a);
    if ((std::abs(p.x() - 0.5) < 0.01 || std::abs(p.x() - 1.5) < 0.01) && p.y() < 2.0) {
      return false;
    }
  }
  return true;
}

// Length plus 10× the length inside the disc of radius 0.6 at (1, 0), sampled.
double lengthWithDanger(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  constexpr int kSteps = 400;
  double inside = 0.0;
  for (int k = 0; k < kSteps; ++k) {
    const Eigen::VectorXd p = a + ((k + 0.5) / kSteps) * (b - a);
    if ((p - q(1.0, 0.0)).norm() < 0.6) inside += 1.0;
  }
  return length(a, b) * (1.0 + 10.0 * inside / kSteps);
}

TEST(RemoveWaypoints, TheDirectMotionReplacesAPathWhenFreeAndNoCostlier) {
  Path p = {q(0, 0), q(1, 0.001), q(2, 0), q(3, 0)};
  EXPECT_EQ(removeWaypointsNotRaisingValue(p, everywhereFree, length), 2);
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p.front(), q(0, 0));
  EXPECT_EQ(p.back(), q(3, 0));
}

TEST(RemoveWaypoints, OnlyWaypointsWhoseNeighboursConnectFreelyGo) {
  // Up over the walls' ends, across, and down: (1, 2.5) lies on the crossing and goes; the
  // corners stay, since cutting either crosses a wall, and so does the direct motion.
  Path p = {q(0, 0), q(0, 2.5), q(1, 2.5), q(2, 2.5), q(2, 0)};
  EXPECT_EQ(removeWaypointsNotRaisingValue(p, aroundTheWalls, length), 1);
  const Path expected = {q(0, 0), q(0, 2.5), q(2, 2.5), q(2, 0)};
  EXPECT_EQ(p, expected);
}

TEST(RemoveWaypoints, ADetourThatCostsLessThanTheDirectMotionStays) {
  // Round the danger disc: the direct motion is free but crosses it and costs more, and so
  // does cutting either corner; the waypoint halfway along the top goes.
  Path p = {q(0, 0), q(0.2, 0.7), q(1.0, 0.7), q(1.8, 0.7), q(2, 0)};
  const double before = lengthWithDanger(p[0], p[1]) + lengthWithDanger(p[1], p[2]) +
                        lengthWithDanger(p[2], p[3]) + lengthWithDanger(p[3], p[4]);
  ASSERT_GT(lengthWithDanger(p.front(), p.back()), before);
  EXPECT_EQ(removeWaypointsNotRaisingValue(p, everywhereFree, lengthWithDanger), 1);
  const Path expected = {q(0, 0), q(0.2, 0.7), q(1.8, 0.7), q(2, 0)};
  EXPECT_EQ(p, expected);
}

TEST(RemoveWaypoints, TiesGoAndTwoWaypointPathsAreLeftAlone) {
  // (1, 0) lies on the straight line between its neighbours: joining them costs exactly the
  // two motions through it, and it goes. The direct motion is blocked, so (2, 0) stays.
  const auto all_but_direct = [](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
    return !(a == q(0, 0) && b == q(2, 1));
  };
  Path p = {q(0, 0), q(1, 0), q(2, 0), q(2, 1)};
  EXPECT_EQ(removeWaypointsNotRaisingValue(p, all_but_direct, length), 1);
  const Path expected = {q(0, 0), q(2, 0), q(2, 1)};
  EXPECT_EQ(p, expected);
  // With nothing blocked, the direct motion, shorter, replaces it.
  EXPECT_EQ(removeWaypointsNotRaisingValue(p, everywhereFree, length), 1);
  EXPECT_EQ(p.size(), 2u);
  Path two = {q(0, 0), q(1, 1)};
  EXPECT_EQ(removeWaypointsNotRaisingValue(two, everywhereFree, length), 0);
  EXPECT_EQ(two.size(), 2u);
}

}  // namespace
}  // namespace dangermap::planners::detail
