#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "dangermap/error.hpp"
#include "dangermap/planners/robot_model.hpp"
#include "planners_test_support.hpp"

namespace dangermap::planners {
namespace {

// The message of the Error that loading `xml` throws ("" when it loads).
std::string loadError(const std::string& xml, const RobotModelConfig& config = {}) {
  try {
    RobotModel::fromString(xml, config);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// A two-link chain with one joint whose attributes the cases vary.
std::string oneJoint(const std::string& joint_type, const std::string& limit,
                     const std::string& child = "arm") {
  return R"(<robot name="r"><link name="base"/><link name="arm"/>
    <joint name="j1" type=")" +
         joint_type + R"("><parent link="base"/><child link=")" + child +
         R"("/><axis xyz="0 0 1"/>)" + limit + "</joint></robot>";
}

const std::string kGoodLimit = R"(<limit lower="-1" upper="1" velocity="1" effort="1"/>)";

#define EXPECT_MESSAGE_HAS(message, part) \
  EXPECT_NE((message).find(part), std::string::npos) << "message: " << (message)

TEST(UrdfErrors, TheGoodCaseLoads) { EXPECT_EQ(loadError(oneJoint("revolute", kGoodLimit)), ""); }

TEST(UrdfErrors, MalformedXml) {
  const std::string m = loadError(R"(<robot name="r"><link name="base"></robot>)");
  EXPECT_MESSAGE_HAS(m, "cannot load URDF string: malformed XML at line 1");
  EXPECT_MESSAGE_HAS(loadError("not xml at all"), "cannot load URDF");
  EXPECT_MESSAGE_HAS(loadError(R"(<robut name="r"><link name="a"/></robut>)"), "robot");
}

TEST(UrdfErrors, MissingFileNamesThePath) {
  try {
    RobotModel::fromFile("/nonexistent/dir/arm.urdf");
    FAIL();
  } catch (const Error& e) {
    EXPECT_MESSAGE_HAS(std::string(e.what()), "/nonexistent/dir/arm.urdf");
  }
}

TEST(UrdfErrors, MissingLinkNamesIt) {
  EXPECT_MESSAGE_HAS(loadError(oneJoint("revolute", kGoodLimit, "no_such_link")), "no_such_link");
}

TEST(UrdfErrors, BranchingTreeNamesTheLinkAndItsJoints) {
  const std::string xml = R"(<robot name="r"><link name="base"/><link name="a"/><link name="b"/>
    <joint name="left" type="fixed"><parent link="base"/><child link="a"/></joint>
    <joint name="right" type="fixed"><parent link="base"/><child link="b"/></joint></robot>)";
  const std::string m = loadError(xml);
  EXPECT_MESSAGE_HAS(m, "link 'base'");
  EXPECT_MESSAGE_HAS(m, "'left'");
  EXPECT_MESSAGE_HAS(m, "'right'");
  EXPECT_MESSAGE_HAS(m, "serial");
}

TEST(UrdfErrors, UnsupportedJointTypesNameTheJoint) {
  for (const char* type : {"floating", "planar"}) {
    const std::string m = loadError(oneJoint(type, kGoodLimit));
    EXPECT_MESSAGE_HAS(m, "joint 'j1'");
    EXPECT_MESSAGE_HAS(m, type);
  }
  EXPECT_MESSAGE_HAS(loadError(oneJoint("ball", kGoodLimit)), "j1");  // urdfdom's own check
}

TEST(UrdfErrors, BadLimitsNameTheJointAndTheValues) {
  std::string m =
      loadError(oneJoint("revolute", R"(<limit lower="1" upper="-1" velocity="1" effort="1"/>)"));
  EXPECT_MESSAGE_HAS(m, "joint 'j1'");
  EXPECT_MESSAGE_HAS(m, "position limits");
  EXPECT_MESSAGE_HAS(m, "lower=\"1\"");
  m = loadError(oneJoint("revolute", R"(<limit lower="-1" upper="1" velocity="0" effort="1"/>)"));
  EXPECT_MESSAGE_HAS(m, "joint 'j1'");
  EXPECT_MESSAGE_HAS(m, "velocity");
  m = loadError(oneJoint("prismatic", R"(<limit lower="-1" upper="1" velocity="1" effort="-5"/>)"));
  EXPECT_MESSAGE_HAS(m, "effort");
  m = loadError(oneJoint("revolute", ""));  // revolute without <limit>
  EXPECT_MESSAGE_HAS(m, "j1");
  m = loadError(oneJoint("revolute", R"(<limit lower="-1" upper="1" velocity="abc" effort="1"/>)"));
  EXPECT_MESSAGE_HAS(m, "velocity");
}

TEST(UrdfErrors, ZeroAxisAndMeshCollisionNameTheElement) {
  std::string xml = oneJoint("revolute", kGoodLimit);
  xml.replace(xml.find("0 0 1"), 5, "0 0 0");
  EXPECT_MESSAGE_HAS(loadError(xml), "joint 'j1'");
  const std::string mesh = R"(<robot name="r"><link name="base">
    <collision><geometry><mesh filename="package://x/base.stl"/></geometry></collision>
    </link></robot>)";
  const std::string m = loadError(mesh);
  EXPECT_MESSAGE_HAS(m, "link 'base'");
  EXPECT_MESSAGE_HAS(m, "mesh");
}

TEST(UrdfErrors, BadConfigurationNamesTheValue) {
  RobotModelConfig config;
  config.tool_link = "gripper";
  EXPECT_MESSAGE_HAS(loadError(oneJoint("revolute", kGoodLimit), config), "'gripper'");
  config = {};
  config.acceleration_rad_s2 = 0.0;
  EXPECT_MESSAGE_HAS(loadError(oneJoint("revolute", kGoodLimit), config), "acceleration_rad_s2");
  config = {};
  config.ur_dh = UrDhParameters::ur5();
  EXPECT_MESSAGE_HAS(loadError(oneJoint("revolute", kGoodLimit), config), "6 revolute");
}

TEST(UrdfErrors, AUrdfThatDoesNotFollowTheDhParametersHasNoIkOrIsRejected) {
  std::ifstream in(test::ur5UrdfPath());
  std::stringstream text;
  text << in.rdbuf();
  std::string xml = text.str();
  const std::string shoulder = R"(<origin xyz="0 0 0.089159" rpy="1.5707963267948966 0 0"/>)";
  ASSERT_NE(xml.find(shoulder), std::string::npos);
  xml.replace(xml.find(shoulder), shoulder.size(),
              R"(<origin xyz="0 0 0.1" rpy="1.5707963267948966 0 0"/>)");
  EXPECT_FALSE(RobotModel::fromString(xml).hasAnalyticIk());
  RobotModelConfig config;
  config.ur_dh = UrDhParameters::ur5();
  EXPECT_MESSAGE_HAS(loadError(xml, config), "DH");
}

}  // namespace
}  // namespace dangermap::planners
