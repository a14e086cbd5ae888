// Joint trajectory files and the tracking law of `dangermap robot`.

#include <gtest/gtest.h>

#include "dangermap/error.hpp"
#include "dangermap/hw/joint_trajectory.hpp"

namespace dangermap::hw {
namespace {

TEST(JointTrajectory, ParsesCsvWithHeaderAndCommentsAndInterpolates) {
  const auto t = JointTrajectory::parseCsv(
      "# a comment\nt,q1,q2,q3,q4,q5,q6\n0, 0,0,0,0,0,0\n\n2, 1,0,0,0,0,-2\n3,1,0,0,0,0,-2\n",
      "test.csv");
  ASSERT_EQ(t.waypoints().size(), 3u);
  EXPECT_DOUBLE_EQ(t.duration(), 3.0);
  EXPECT_DOUBLE_EQ(t.position(1.0)[0], 0.5);
  EXPECT_DOUBLE_EQ(t.position(1.0)[5], -1.0);
  EXPECT_DOUBLE_EQ(t.velocity(1.0)[0], 0.5);
  EXPECT_DOUBLE_EQ(t.velocity(2.5)[0], 0.0);
  EXPECT_DOUBLE_EQ(t.position(10.0)[0], 1.0);
  EXPECT_DOUBLE_EQ(t.velocity(10.0)[5], 0.0);
  EXPECT_DOUBLE_EQ(t.maxSpeed(), 1.0);
  const Joint6 qd = trackingVelocity(t, 1.0, Joint6{0.4, 0, 0, 0, 0, -1}, 5.0);
  EXPECT_NEAR(qd[0], 0.5 + 5.0 * 0.1, 1e-12);
  EXPECT_NEAR(qd[5], -1.0, 1e-12);
}

TEST(JointTrajectory, BadFilesGiveErrorsNamingTheLine) {
  try {
    JointTrajectory::parseCsv("0,0,0,0,0,0,0\n1,0,0,0\n", "bad.csv");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv:2"), std::string::npos) << e.what();
  }
  EXPECT_THROW(JointTrajectory::parseCsv("0,0,0,0,0,0,0\n0,0,0,0,0,0,1\n", "x"), Error);
  EXPECT_THROW(JointTrajectory::parseCsv("0,0,0,0,0,0,0\n", "x"), Error);
  EXPECT_THROW(JointTrajectory::parseCsv("0,0,0,0,0,0,0\n1,0,0,nan,0,0,0\n", "x"), Error);
  EXPECT_THROW(JointTrajectory::loadCsv("/nonexistent/traj.csv"), Error);
}

}  // namespace
}  // namespace dangermap::hw
