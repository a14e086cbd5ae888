// Workcell and scenario YAML: the shipped files load (and match the built-in paper
// workcell), and bad files give errors naming the key path and the value.

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "dangermap/error.hpp"
#include "dangermap/hw/sim/workcell.hpp"
#include "dangermap/io/scenario_yaml.hpp"

namespace dangermap::io {
namespace {

namespace sim = hw::sim;

std::string sourceDir() {
  const char* dir = std::getenv("DANGERMAP_SOURCE_DIR");
  return dir ? dir : ".";
}

// The message of the Error `f` throws ("" and a failure when it does not throw).
template <typename F>
std::string errorOf(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no dangermap::Error thrown";
  return "";
}

#define EXPECT_CONTAINS(text, part) \
  EXPECT_NE(std::string(text).find(part), std::string::npos) << "message: " << (text)

TEST(ScenarioYaml, PaperWorkcellFileMatchesTheBuiltInPaperWorkcell) {
  const sim::WorkcellConfig c = loadWorkcellConfig(sourceDir() + "/config/workcells/paper.yaml");
  EXPECT_TRUE(std::filesystem::exists(c.urdf_path)) << c.urdf_path;
  const sim::WorkcellConfig ref = sim::paperWorkcell(c.urdf_path, 0);
  ASSERT_EQ(c.cameras.size(), ref.cameras.size());
  for (std::size_t i = 0; i < c.cameras.size(); ++i) {
    const sim::WorkcellCamera& a = c.cameras[i];
    const sim::WorkcellCamera& b = ref.cameras[i];
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.model.name, b.model.name);
    EXPECT_EQ(a.model.rate_hz, b.model.rate_hz);
    EXPECT_EQ(a.mount_link, b.mount_link);
    EXPECT_NEAR(a.phase_s, b.phase_s, 1e-15);
    EXPECT_TRUE(a.T_base_cam.isApprox(b.T_base_cam, 1e-12)) << a.name;
    EXPECT_TRUE(a.T_link_cam.isApprox(b.T_link_cam, 1e-12)) << a.name;
  }
  EXPECT_EQ(c.cameras[3].mount_link, "wrist_camera_link");
  EXPECT_EQ(c.controller.rate_hz, 500.0);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(c.controller.q_initial_rad[i], ref.controller.q_initial_rad[i], 1e-15);
  }
  EXPECT_EQ(c.table_min_xy, ref.table_min_xy);
  EXPECT_EQ(c.table_max_xy, ref.table_max_xy);
}

TEST(ScenarioYaml, DangerMapTestLoadsAndRunsInThePaperWorkcell) {
  sim::Scenario s = loadScenario(sourceDir() + "/config/scenarios/danger_map_test.yaml");
  EXPECT_EQ(s.name, "danger_map_test");
  ASSERT_EQ(s.motion.segments.size(), 3u);
  EXPECT_EQ(s.motion.repetitions, 20);
  const double radii[] = {0.20, 0.32, 0.46};
  const double periods[] = {9.1, 14.69, 21.06};
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(s.motion.segments[i].kind, sim::MotionKind::kCircle);
    EXPECT_EQ(s.motion.segments[i].radius_m, radii[i]);
    EXPECT_EQ(s.motion.segments[i].period_s, periods[i]);
  }
  ASSERT_EQ(s.attached_boxes.size(), 1u);
  EXPECT_EQ(s.attached_boxes[0].link, "tool0");
  EXPECT_NEAR(s.effectiveDuration(), 20 * (44.85 + 1.5), 1e-9);
  ASSERT_TRUE(std::filesystem::exists(s.workcell_path)) << s.workcell_path;
  // The repetitions are overridable; every circle is reachable (IK) in the paper workcell.
  s.motion.repetitions = 1;
  EXPECT_NEAR(s.effectiveDuration(), 46.35, 1e-9);
  sim::Workcell cell(loadWorkcellConfig(s.workcell_path), s);
  cell.advanceTo(s.effectiveDuration());  // no frames: the controller and the script only
  EXPECT_EQ(cell.controller().status().protective_stops, 0u);
  EXPECT_GT(cell.controller().status().min_distance_m, 0.0);
}

TEST(ScenarioYaml, ParsesEveryObstacleAndSegmentKind) {
  const sim::Scenario s = scenarioFromYaml(R"(
name: mixed
duration_s: 12
cameras: [0, 2]
obstacles:
  static_boxes:
    - {name: crate, size_m: [0.2, 0.3, 0.4], pose: {xyz: [0.5, 0.2, 0.2], rpy: [0, 0, 1.5707963267948966]}}
  humans:
    - name: alice
      loop: true
      waypoints: [{t_s: 0, hand: [1.1, 0, 0.35]}, {t_s: 2, hand: [0.6, 0.1, 0.3]}]
    - name: bob
      random_reach: {seed: 4, reach_s: [1, 2], hold_s: [0, 1], pause_s: [1, 3]}
motion:
  segments:
    - hold: {duration_s: 0.5}
    - joint: {q_rad: [0.1, -1.2, 1.2, -1.5, -1.5, 0], duration_s: 2}
    - cartesian: {pose: {xyz: [0.4, 0.1, 0.3], rpy: [3.141592653589793, 0, 0]}, duration_s: 2}
    - circle: {centre: [0, 0, 0.3], radius_m: 0.3, period_s: 5, turns: 0.5}
)");
  EXPECT_EQ(s.duration_s, 12.0);
  EXPECT_EQ(s.active_cameras, (std::vector<int>{0, 2}));
  ASSERT_EQ(s.static_boxes.size(), 1u);
  EXPECT_NEAR(
      (s.static_boxes[0].T_base_box.linear() * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY())
          .norm(),
      0.0, 1e-12);  // yaw 90°
  ASSERT_EQ(s.humans.size(), 2u);
  EXPECT_TRUE(s.humans[0].loop);
  EXPECT_EQ(s.humans[0].waypoints.size(), 2u);
  ASSERT_TRUE(s.humans[1].random_reach.has_value());
  EXPECT_EQ(s.humans[1].random_reach->seed, 4u);
  EXPECT_EQ(s.humans[1].random_reach->reach_s_max, 2.0);
  ASSERT_EQ(s.motion.segments.size(), 4u);
  EXPECT_EQ(s.motion.segments[0].kind, sim::MotionKind::kHold);
  EXPECT_EQ(s.motion.segments[1].q_rad[1], -1.2);
  EXPECT_EQ(s.motion.segments[2].kind, sim::MotionKind::kCartesian);
  EXPECT_NEAR(s.motion.segments[2].T_base_tool.linear()(2, 2), -1.0, 1e-12);  // tool down
  EXPECT_EQ(s.motion.segments[3].turns, 0.5);
}

TEST(ScenarioYaml, BadScenariosNameTheKeyAndTheValue) {
  // Unknown key, with the valid ones listed.
  std::string m = errorOf([] {
    scenarioFromYaml(
        "motion:\n  segments:\n    - circle: {radius_m: 0.2, period_s: 3, radios: 1}\n");
  });
  EXPECT_CONTAINS(m, "unknown key 'motion.segments[0].circle.radios'");
  EXPECT_CONTAINS(m, "radius_m");
  // Wrong type.
  m = errorOf([] { scenarioFromYaml("motion: {repetitions: many}\n"); });
  EXPECT_CONTAINS(m, "'motion.repetitions' must be an integer, got 'many'");
  // Out of range.
  m = errorOf([] {
    scenarioFromYaml("motion:\n  segments:\n    - circle: {radius_m: -0.2, period_s: 3}\n");
  });
  EXPECT_CONTAINS(m,
                  "'motion.segments[0].circle.radius_m' must be a finite number > 0, got '-0.2'");
  m = errorOf([] { scenarioFromYaml("motion: {repetitions: 0}\n"); });
  EXPECT_CONTAINS(m, "'motion.repetitions' must be >= 1, got 0");
  // Wrong vector length.
  m = errorOf([] {
    scenarioFromYaml(
        "motion:\n  segments:\n    - circle: {centre: [0, 0], radius_m: 0.2, period_s: 3}\n");
  });
  EXPECT_CONTAINS(m,
                  "'motion.segments[0].circle.centre' must be a sequence of 3 numbers, got [0, 0]");
  // Unknown segment kind and two kinds at once.
  m = errorOf([] { scenarioFromYaml("motion:\n  segments:\n    - spiral: {radius_m: 0.2}\n"); });
  EXPECT_CONTAINS(m, "unknown key 'motion.segments[0].spiral'");
  m = errorOf([] {
    scenarioFromYaml(
        "motion:\n  segments:\n    - {hold: {duration_s: 1}, joint: {q_rad: [0,0,0,0,0,0]}}\n");
  });
  EXPECT_CONTAINS(m, "'motion.segments[0]' must have exactly one key");
  // Waypoints out of order.
  m = errorOf([] {
    scenarioFromYaml(
        "obstacles:\n  humans:\n    - waypoints: [{t_s: 2, hand: [1, 0, 0.3]}, {t_s: 1, hand: "
        "[0.5, 0, 0.3]}]\n");
  });
  EXPECT_CONTAINS(
      m,
      "'obstacles.humans[0].waypoints[1].t_s' must be later than the previous waypoint's 2, got 1");
  // A quoted number is a string.
  m = errorOf([] { scenarioFromYaml("duration_s: \"10\"\n"); });
  EXPECT_CONTAINS(m, "'duration_s' must be a number, got the quoted string '10'");
  // Not YAML at all.
  m = errorOf([] { scenarioFromYaml("motion: [1, 2\n"); });
  EXPECT_CONTAINS(m, "not valid YAML at line");
  // Duplicate keys.
  m = errorOf([] { scenarioFromYaml("duration_s: 1\nduration_s: 2\n"); });
  EXPECT_CONTAINS(m, "duplicate key 'duration_s'");
  // Duplicate camera ids (from validate()).
  m = errorOf([] { scenarioFromYaml("cameras: [1, 1]\n"); });
  EXPECT_CONTAINS(m, "active_cameras lists camera 1 twice");
}

TEST(ScenarioYaml, BadWorkcellsNameTheKeyAndTheValue) {
  const std::string urdf = "robot: {urdf: /nonexistent.urdf}\n";
  std::string m = errorOf([] { workcellConfigFromYaml("seed: 1\n"); });
  EXPECT_CONTAINS(m, "'robot.urdf' must name the robot's URDF file");
  m = errorOf([&] {
    workcellConfigFromYaml(urdf +
                           "cameras:\n  - {id: 0, model: kinect_v3, pose: {xyz: [0, 0, 1]}}\n");
  });
  EXPECT_CONTAINS(
      m, "'cameras[0].model' must be one of kinect_v2, kinect_v1, intel_f200, got 'kinect_v3'");
  m = errorOf([&] {
    workcellConfigFromYaml(urdf +
                           "cameras:\n  - {id: 0, model: kinect_v2, pose: {eye: [1, 0, 1]}}\n");
  });
  EXPECT_CONTAINS(m, "'cameras[0].pose' needs both eye and target");
  m = errorOf([&] { workcellConfigFromYaml(urdf + "cameras:\n  - {id: 0, model: kinect_v2}\n"); });
  EXPECT_CONTAINS(m, "'cameras[0]' needs exactly one of pose (fixed) and mount");
  m = errorOf([&] { workcellConfigFromYaml(urdf + "controller: {rate_hz: 0}\n"); });
  EXPECT_CONTAINS(m, "'controller.rate_hz' must be a finite number > 0, got '0'");
  m = errorOf([&] { workcellConfigFromYaml(urdf + "table: {min_xy: [1, 0], max_xy: [0, 1]}\n"); });
  EXPECT_CONTAINS(m, "'table' needs min_xy < max_xy");
  m = errorOf([&] { workcellConfigFromYaml(urdf + "controller: {q_initial_rad: [0, 0, 0]}\n"); });
  EXPECT_CONTAINS(m, "'controller.q_initial_rad' must be a sequence of 6 numbers, got [0, 0, 0]");
  m = errorOf([&] {
    workcellConfigFromYaml(urdf +
                           "cameras:\n  - {id: 0, model: kinect_v2, pose: {xyz: [0, 0, 1]}}\n"
                           "  - {id: 0, model: kinect_v1, pose: {xyz: [0, 0, 2]}}\n");
  });
  EXPECT_CONTAINS(m, "duplicate camera id 0");
  m = errorOf([] { loadWorkcellConfig("/nonexistent/workcell.yaml"); });
  EXPECT_CONTAINS(m, "/nonexistent/workcell.yaml");
}

}  // namespace
}  // namespace dangermap::io
