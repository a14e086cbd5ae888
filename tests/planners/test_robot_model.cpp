#include <gtest/gtest.h>

#include <random>

#include "dangermap/error.hpp"
#include "dangermap/planners/robot_model.hpp"
#include "planners_test_support.hpp"

namespace dangermap::planners {
namespace {

using test::equalModulo2Pi;
using test::poseError;
using test::randomJoints;

const RobotModel& ur5() {
  static const RobotModel model = RobotModel::fromFile(test::ur5UrdfPath());
  return model;
}

TEST(RobotModel, Ur5JointsLinksAndLimits) {
  const RobotModel& m = ur5();
  EXPECT_EQ(m.name(), "ur5");
  ASSERT_EQ(m.numJoints(), 6);
  const std::vector<std::string> joints = {"shoulder_pan_joint", "shoulder_lift_joint",
                                           "elbow_joint",        "wrist_1_joint",
                                           "wrist_2_joint",      "wrist_3_joint"};
  EXPECT_EQ(m.jointNames(), joints);
  const std::vector<std::string> links = {"base_link",    "shoulder_link", "upper_arm_link",
                                          "forearm_link", "wrist_1_link",  "wrist_2_link",
                                          "wrist_3_link", "tool0",         "wrist_camera_link"};
  EXPECT_EQ(m.linkNames(), links);
  EXPECT_EQ(m.toolLink(), m.linkIndex("tool0"));
  EXPECT_EQ(m.linkIndex("no_such_link"), -1);
  for (int j = 0; j < 6; ++j) {
    const JointLimits& l = m.limits()[j];
    EXPECT_EQ(m.jointType(j), JointType::kRevolute);
    const double range = j == 2 ? M_PI : 2.0 * M_PI;
    EXPECT_DOUBLE_EQ(l.position_min, -range) << j;
    EXPECT_DOUBLE_EQ(l.position_max, range) << j;
    EXPECT_DOUBLE_EQ(l.velocity, M_PI) << j;  // 180 °/s
    EXPECT_DOUBLE_EQ(l.acceleration, 8.0) << j;
    EXPECT_DOUBLE_EQ(l.effort, j < 3 ? 150.0 : 28.0) << j;
  }
  EXPECT_TRUE(m.hasAnalyticIk());
  RobotModelConfig config;
  config.acceleration_rad_s2 = 4.8;
  EXPECT_DOUBLE_EQ(RobotModel::fromFile(test::ur5UrdfPath(), config).limits()[3].acceleration, 4.8);
}

TEST(RobotModel, UrdfForwardKinematicsEqualsTheDhChain) {
  const RobotModel& m = ur5();
  const UrDhParameters dh = UrDhParameters::ur5();
  std::mt19937 rng(7);
  std::vector<Eigen::Isometry3d> poses;
  for (int trial = 0; trial < 500; ++trial) {
    const Eigen::VectorXd q = randomJoints(m, rng);
    m.forwardKinematics(q, poses);
    ASSERT_EQ(poses.size(), 9u);
    const auto frames = urDhFrames(dh, q);
    EXPECT_LT(poseError(poses[m.linkIndex("tool0")], frames[5]), 1e-9);
    EXPECT_LT(poseError(m.toolPose(q), urForwardKinematics(dh, q)), 1e-9);
    // Link i + 1 sits on joint i + 1's axis: DH frame i turned by q(i + 1).
    for (int i = 1; i < 6; ++i) {
      const Eigen::Isometry3d expected =
          frames[i - 1] * Eigen::AngleAxisd(q(i), Eigen::Vector3d::UnitZ());
      EXPECT_LT(poseError(poses[i + 1], expected), 1e-9) << m.linkNames()[i + 1];
    }
    EXPECT_LT(poseError(poses[0], Eigen::Isometry3d::Identity()), 0.0 + 1e-300);
  }
}

TEST(RobotModel, InverseKinematicsRoundTripsWithinLimits) {
  const RobotModel& m = ur5();
  std::mt19937 rng(9);
  for (int trial = 0; trial < 1000; ++trial) {
    const Eigen::VectorXd q = randomJoints(m, rng);
    const Eigen::Isometry3d T = m.toolPose(q);
    const std::vector<Eigen::VectorXd> solutions = m.inverseKinematics(T, q);
    ASSERT_FALSE(solutions.empty());
    bool found = false;
    for (const Eigen::VectorXd& s : solutions) {
      EXPECT_TRUE(m.withinLimits(s)) << s.transpose();
      EXPECT_LT(poseError(m.toolPose(s), T), 1e-9) << s.transpose();
      found = found || equalModulo2Pi(s, q, 1e-7);
    }
    EXPECT_TRUE(found) << q.transpose();
    // The solution nearest to q is q itself, with q's own multiples of 2π.
    const std::optional<Eigen::VectorXd> nearest = m.nearestInverseKinematics(T, q);
    ASSERT_TRUE(nearest.has_value());
    EXPECT_LT((*nearest - q).cwiseAbs().maxCoeff(), 1e-7) << q.transpose();
  }
}

TEST(RobotModel, InverseKinematicsForAToolAfterTheFlange) {
  RobotModelConfig config;
  config.tool_link = "wrist_camera_link";
  const RobotModel m = RobotModel::fromFile(test::ur5UrdfPath(), config);
  ASSERT_TRUE(m.hasAnalyticIk());
  std::mt19937 rng(13);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::VectorXd q = randomJoints(m, rng);
    const Eigen::Isometry3d T = m.toolPose(q);
    EXPECT_GT((T.translation() - ur5().toolPose(q).translation()).norm(), 0.07);
    const auto solutions = m.inverseKinematics(T, q);
    ASSERT_FALSE(solutions.empty());
    for (const auto& s : solutions) EXPECT_LT(poseError(m.toolPose(s), T), 1e-9);
  }
}

TEST(RobotModel, ElbowLimitDropsSolutionsAndNearestShiftsByTwoPi) {
  const RobotModel& m = ur5();
  Eigen::VectorXd q(6);
  q << -0.3, -1.0, 1.2, -1.4, 1.1, 0.4;
  const auto solutions = m.inverseKinematics(m.toolPose(q));
  for (const auto& s : solutions) EXPECT_LE(std::abs(s(2)), M_PI);
  // A seed near q + 2π on joint 1 gets the solution shifted by 2π there (within ±2π).
  Eigen::VectorXd seed = q;
  seed(0) += 2.0 * M_PI - 0.1;
  const auto nearest = m.nearestSolution(solutions, seed);
  ASSERT_TRUE(nearest.has_value());
  EXPECT_NEAR((*nearest)(0), q(0) + 2.0 * M_PI, 1e-9);
  EXPECT_TRUE(m.withinLimits(*nearest));
  EXPECT_FALSE(m.nearestSolution({}, seed).has_value());
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(2.0, 0.0, 0.0);
  EXPECT_TRUE(m.inverseKinematics(far).empty());
  EXPECT_FALSE(m.nearestInverseKinematics(far, q).has_value());
}

TEST(RobotModel, CollisionCapsulesFromTheCylindersAndPadding) {
  const RobotModel& m = ur5();
  const auto& model = m.collisionModel();
  ASSERT_EQ(model.size(), 9u);  // base, shoulder, upper arm, elbow, forearm, 3 wrists, camera
  const auto length = [](const kernels::CapsuleD& c) { return (c.b - c.a).norm(); };
  EXPECT_EQ(m.linkNames()[model[2].link], "upper_arm_link");
  EXPECT_NEAR(length(model[2].capsule), 0.425, 1e-12);
  EXPECT_DOUBLE_EQ(model[2].capsule.radius, 0.054);
  EXPECT_NEAR(length(model[4].capsule), 0.39225, 1e-12);
  EXPECT_DOUBLE_EQ(model[4].capsule.radius, 0.040);
  // The upper-arm segment runs from the shoulder (0.13585 m out) to the elbow axis.
  EXPECT_LT((model[2].capsule.a - Eigen::Vector3d(-0.425, 0, 0.13585)).norm() *
                (model[2].capsule.b - Eigen::Vector3d(0, 0, 0.13585)).norm(),
            1e-20);

  std::mt19937 rng(3);
  const Eigen::VectorXd q = randomJoints(m, rng);
  const auto poses = m.forwardKinematics(q);
  const auto plain = m.collisionCapsules(q);
  const auto padded = m.collisionCapsules(q, 0.005);
  ASSERT_EQ(plain.size(), model.size());
  ASSERT_EQ(padded.size(), model.size());
  for (std::size_t i = 0; i < model.size(); ++i) {
    const Eigen::Isometry3d& T = poses[model[i].link];
    EXPECT_LT((plain[i].a - T * model[i].capsule.a).norm(), 1e-12);
    EXPECT_LT((plain[i].b - T * model[i].capsule.b).norm(), 1e-12);
    EXPECT_DOUBLE_EQ(padded[i].radius, plain[i].radius + 0.005);
    EXPECT_EQ(padded[i].a, plain[i].a);
    EXPECT_EQ(padded[i].b, plain[i].b);
  }
  EXPECT_THROW(m.collisionCapsules(q, -0.01), Error);
}

TEST(RobotModel, JointVectorOfTheWrongSizeIsAnError) {
  EXPECT_THROW(ur5().forwardKinematics(Eigen::VectorXd::Zero(5)), Error);
  try {
    ur5().toolPose(Eigen::VectorXd::Zero(7));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("7 values"), std::string::npos) << e.what();
  }
}

// A non-UR chain: a continuous joint, a prismatic joint and a fixed tip.
constexpr const char* kTwoJointUrdf = R"(<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="turntable"><collision><geometry><sphere radius="0.1"/></geometry></collision></link>
  <link name="carriage">
    <collision><origin xyz="0 0 0.1"/><geometry><box size="0.1 0.2 0.6"/></geometry></collision>
  </link>
  <link name="tip"/>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="turntable"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 2"/><limit velocity="1.0" effort="10"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="turntable"/><child link="carriage"/>
    <origin xyz="0.2 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.4" velocity="0.5" effort="100"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="carriage"/><child link="tip"/><origin xyz="0 0 0.3"/>
  </joint>
</robot>)";

TEST(RobotModel, AnySerialChainWithContinuousPrismaticAndFixedJoints) {
  const RobotModel m = RobotModel::fromString(kTwoJointUrdf);
  ASSERT_EQ(m.numJoints(), 2);
  EXPECT_EQ(m.jointType(0), JointType::kContinuous);
  EXPECT_EQ(m.jointType(1), JointType::kPrismatic);
  EXPECT_TRUE(std::isinf(m.limits()[0].position_max));
  EXPECT_DOUBLE_EQ(m.limits()[1].position_max, 0.4);
  EXPECT_EQ(m.toolLink(), m.linkIndex("tip"));  // no tool0: the chain's last link
  EXPECT_FALSE(m.hasAnalyticIk());
  EXPECT_THROW(m.inverseKinematics(Eigen::Isometry3d::Identity()), Error);
  Eigen::VectorXd q(2);
  q << M_PI / 2, 0.1;
  // Turn 90° about z at height 0.5, slide to x = 0.3 in the turned frame: tip at (0, 0.3, 0.8).
  EXPECT_LT((m.toolPose(q).translation() - Eigen::Vector3d(0, 0.3, 0.8)).norm(), 1e-12);
  // Sphere: a zero-length capsule; box 0.1 × 0.2 × 0.6: along z, radius half the xy diagonal.
  const auto& cm = m.collisionModel();
  ASSERT_EQ(cm.size(), 2u);
  EXPECT_EQ(cm[0].capsule.a, cm[0].capsule.b);
  EXPECT_DOUBLE_EQ(cm[0].capsule.radius, 0.1);
  EXPECT_LT((cm[1].capsule.a - Eigen::Vector3d(0, 0, -0.2)).norm(), 1e-12);
  EXPECT_LT((cm[1].capsule.b - Eigen::Vector3d(0, 0, 0.4)).norm(), 1e-12);
  EXPECT_NEAR(cm[1].capsule.radius, 0.5 * std::hypot(0.1, 0.2), 1e-12);
}

}  // namespace
}  // namespace dangermap::planners
