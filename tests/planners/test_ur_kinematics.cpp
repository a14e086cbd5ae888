#include <gtest/gtest.h>

#include <random>

#include "dangermap/planners/ur_kinematics.hpp"
#include "planners_test_support.hpp"

namespace dangermap::planners {
namespace {

using test::equalModulo2Pi;
using test::poseError;

TEST(UrKinematics, ZeroPoseFlangeIsWhereTheDhParametersPutIt) {
  const UrDhParameters dh = UrDhParameters::ur5();
  const Eigen::Isometry3d T = urForwardKinematics(dh, Vector6d::Zero());
  // Arm stretched along −x: x = a2 + a3, y = −(d4 + d6), z = d1 − d5; flange z along −y.
  EXPECT_NEAR(T.translation().x(), -0.81725, 1e-12);
  EXPECT_NEAR(T.translation().y(), -0.19145, 1e-12);
  EXPECT_NEAR(T.translation().z(), 0.089159 - 0.09465, 1e-12);
  EXPECT_NEAR((T.linear().col(2) - Eigen::Vector3d(0, -1, 0)).norm(), 0.0, 1e-12);
}

TEST(UrKinematics, InverseOfRandomPosesGivesValidSolutionsIncludingTheOriginal) {
  const UrDhParameters dh = UrDhParameters::ur5();
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  std::size_t total = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    Vector6d q;
    for (int j = 0; j < 6; ++j) q(j) = u(rng);
    const Eigen::Isometry3d T = urForwardKinematics(dh, q);
    const std::vector<Vector6d> solutions = urInverseKinematics(dh, T, q(5));
    ASSERT_FALSE(solutions.empty()) << q.transpose();
    ASSERT_LE(solutions.size(), 8u);
    total += solutions.size();
    bool found = false;
    for (const Vector6d& s : solutions) {
      EXPECT_LT(poseError(urForwardKinematics(dh, s), T), 1e-9) << s.transpose();
      for (int j = 0; j < 6; ++j) {
        EXPECT_GT(s(j), -M_PI - 1e-15);
        EXPECT_LE(s(j), M_PI);
      }
      found = found || equalModulo2Pi(s, q, 1e-7);
    }
    EXPECT_TRUE(found) << "q = " << q.transpose();
  }
  // Generic poses have all eight solutions.
  EXPECT_GT(total, 2000u * 7u);
}

TEST(UrKinematics, WristSingularityTakesQ6FromTheSeed) {
  const UrDhParameters dh = UrDhParameters::ur5();
  Vector6d q;
  q << 0.4, -1.2, 1.5, -0.9, 0.0, 0.7;  // q5 = 0: joints 4 and 6 aligned
  const Eigen::Isometry3d T = urForwardKinematics(dh, q);
  for (const double seed : {0.7, -2.0}) {
    const std::vector<Vector6d> solutions = urInverseKinematics(dh, T, seed);
    ASSERT_FALSE(solutions.empty());
    bool with_seed = false;
    for (const Vector6d& s : solutions) {
      EXPECT_LT(poseError(urForwardKinematics(dh, s), T), 1e-9);
      if (std::abs(std::sin(s(4))) < 1e-9) with_seed = with_seed || std::abs(s(5) - seed) < 1e-12;
    }
    EXPECT_TRUE(with_seed) << seed;
  }
}

TEST(UrKinematics, UnreachablePosesHaveNoSolution) {
  const UrDhParameters dh = UrDhParameters::ur5();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(1.2, 0.3, 0.4);  // beyond the 0.85 m reach
  EXPECT_TRUE(urInverseKinematics(dh, T).empty());
  T.translation() = Eigen::Vector3d(0.0, 0.0, 0.3);  // wrist centre on the base axis
  T.linear() = Eigen::Matrix3d::Identity();
  EXPECT_TRUE(urInverseKinematics(dh, T).empty());
}

TEST(UrKinematics, WrapToPi) {
  EXPECT_DOUBLE_EQ(wrapToPi(0.5), 0.5);
  EXPECT_NEAR(wrapToPi(0.5 + 4 * M_PI), 0.5, 1e-12);
  EXPECT_NEAR(wrapToPi(-0.5 - 2 * M_PI), -0.5, 1e-12);
  EXPECT_DOUBLE_EQ(wrapToPi(M_PI), M_PI);
  EXPECT_DOUBLE_EQ(wrapToPi(-M_PI), M_PI);
}

}  // namespace
}  // namespace dangermap::planners
