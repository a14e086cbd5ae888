// The simulated workcell: the robot posed from the controller's joint state in rendered
// frames, the wrist camera on forward kinematics, the exact distance model, contacts and
// protective stops, scripted circles, joint-state interpolation and determinism; the
// engine's flying-pixel filter on the workcell's rendered frames.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "dangermap/error.hpp"
#include "dangermap/hw/sim/scenario.hpp"
#include "dangermap/hw/sim/workcell.hpp"
#include "dangermap/kernels/flying_pixels.hpp"
#include "hw_test_support.hpp"

namespace dangermap::hw::sim {
namespace {

using hw::test::urdfPath;
using hw::test::vec;

Eigen::Isometry3d at(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

// The paper's workcell with noise off (exact surfaces) and without floor and wall.
WorkcellConfig exactCell() {
  WorkcellConfig c = paperWorkcell(urdfPath(), 3);
  for (WorkcellCamera& cam : c.cameras) cam.model.noise_enabled = false;
  c.floor = false;
  c.back_wall = false;
  return c;
}

MotionSegment jointMove(const Joint6& q, double duration_s) {
  MotionSegment s;
  s.kind = MotionKind::kJoint;
  s.q_rad = q;
  s.duration_s = duration_s;
  return s;
}

std::size_t cameraIndex(const Workcell& cell, int id) {
  for (std::size_t i = 0; i < cell.cameras().size(); ++i) {
    if (cell.cameras()[i].id == id) return i;
  }
  ADD_FAILURE() << "no camera " << id;
  return 0;
}

TEST(Workcell, WristCameraFollowsForwardKinematicsTimesMount) {
  WorkcellConfig config = exactCell();
  config.cameras[3].T_link_cam = at(0.0, 0.0, 0.004);
  Scenario scenario;
  scenario.motion.segments.push_back(jointMove({0.6, -1.3, 1.4, -1.7, -1.57, 0.3}, 2.0));
  Workcell cell(config, scenario);
  std::vector<kernels::Frame> frames;
  cell.advanceTo(1.0, frames);
  const std::size_t wrist = cameraIndex(cell, 3);
  const int link = cell.robot().linkIndex("wrist_camera_link");
  int wrist_frames = 0;
  for (const kernels::Frame& f : frames) {
    if (f.camera_id != 3) continue;
    ++wrist_frames;
    const Eigen::Isometry3d expected =
        cell.robot().forwardKinematics(vec(cell.jointStateAt(f.stamp_s)))[link] * at(0, 0, 0.004);
    EXPECT_TRUE(f.T_base_cam.isApprox(expected, 1e-12)) << "stamp " << f.stamp_s;
    EXPECT_TRUE(cell.cameraPoseAt(wrist, f.stamp_s).isApprox(expected, 1e-12));
  }
  EXPECT_EQ(wrist_frames, 30);  // 30 FPS, phase 1/120 s
  // It moved with the arm.
  EXPECT_GT(
      (cell.cameraPoseAt(wrist, 0.9).translation() - cell.cameraPoseAt(wrist, 0.0).translation())
          .norm(),
      0.05);
  // Fixed cameras stay put.
  EXPECT_TRUE(cell.cameraPoseAt(cameraIndex(cell, 0), 0.9).isApprox(config.cameras[0].T_base_cam));
}

// Every valid point of a noiseless frame lies on the table, the static box, the hand sphere
// or one of the robot's capsules posed by forward kinematics at the frame's stamp.
TEST(Workcell, RenderedRobotIsWhereForwardKinematicsPutsIt) {
  Scenario scenario;
  StaticBox box;
  box.size_m = {0.2, 0.2, 0.3};
  box.T_base_box = at(0.5, -0.45, 0.15);
  scenario.static_boxes.push_back(box);
  HumanArm human;
  human.waypoints = {{0.0, {0.7, 0.4, 0.3}}};
  scenario.humans.push_back(human);
  scenario.motion.segments.push_back(jointMove({-0.4, -1.2, 1.3, -1.6, -1.57, 0.0}, 1.5));
  Workcell cell(exactCell(), scenario);
  std::vector<kernels::Frame> frames;
  cell.advanceTo(1.0, frames);
  std::size_t checked_frames = 0;
  for (const kernels::Frame& f : frames) {
    if (f.camera_id == 3 || f.stamp_s < 0.5) continue;  // fixed cameras, mid-motion
    ++checked_frames;
    const std::vector<kernels::CapsuleD> capsules =
        cell.robot().collisionCapsules(vec(cell.jointStateAt(f.stamp_s)));
    const HumanArmState hs = humanArmAt(cell.scenario().humans[0], f.stamp_s);
    std::size_t on_robot = 0;
    std::size_t on_sphere = 0;
    std::size_t valid = 0;
    double worst = 0.0;
    for (std::size_t i = 0; i < f.points.size(); ++i) {
      if (!std::isfinite(f.points.z[i])) continue;
      ++valid;
      const Eigen::Vector3d p = f.T_base_cam * f.points.point(i).cast<double>();
      double d = std::abs(p.z());  // table top
      d = std::min(d, std::abs(kernels::capsuleBoxDistance(kernels::CapsuleD{p, p, 0.0}, box.size_m,
                                                           box.T_base_box)));
      const double d_sphere = std::abs((p - hs.hand_centre_base).norm() - human.hand_radius_m);
      const double d_forearm = std::abs(
          kernels::capsulePointDistance(kernels::CapsuleD{hs.wrist_base, hs.elbow_base, 0.04}, p));
      double d_robot = std::numeric_limits<double>::infinity();
      for (const kernels::CapsuleD& c : capsules) {
        d_robot = std::min(d_robot, std::abs(kernels::capsulePointDistance(c, p)));
      }
      on_robot += d_robot < 1e-5 ? 1 : 0;
      on_sphere += d_sphere < 1e-5 ? 1 : 0;
      worst = std::max(worst, std::min({d, d_sphere, d_forearm, d_robot}));
    }
    // Points are float camera coordinates: 1e-5 m covers their rounding at ≈ 3 m.
    EXPECT_LT(worst, 1e-5) << "camera " << f.camera_id << " stamp " << f.stamp_s;
    EXPECT_GT(on_robot, 1000u) << "camera " << f.camera_id;
    EXPECT_GT(on_sphere, 50u) << "camera " << f.camera_id;
    EXPECT_GT(valid, on_robot);
  }
  EXPECT_GE(checked_frames, 20u);
}

// Brute force: the distance from sampled points of each robot capsule axis to each obstacle.
double sampledDistance(const Workcell& cell, const Joint6& q, double t) {
  const std::vector<kernels::CapsuleD> capsules = cell.robot().collisionCapsules(vec(q));
  const Scenario& sc = cell.scenario();
  const WorkcellConfig& cfg = cell.config();
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t ci = 0; ci < capsules.size(); ++ci) {
    const kernels::CapsuleD& c = capsules[ci];
    const bool vs_table = cell.robot().collisionModel()[ci].link != 0;
    for (int k = 0; k <= 4000; ++k) {
      const Eigen::Vector3d p = c.a + (k / 4000.0) * (c.b - c.a);
      for (const StaticBox& b : sc.static_boxes) {
        const Eigen::Vector3d local = b.T_base_box.inverse() * p;
        best = std::min(best, kernels::pointBoxDistance<double>(local, 0.5 * b.size_m) - c.radius);
      }
      for (const HumanArm& h : sc.humans) {
        const HumanArmState s = humanArmAt(h, t);
        best = std::min(best, (p - s.hand_centre_base).norm() - h.hand_radius_m - c.radius);
        best = std::min(best, kernels::pointSegmentDistance<double>(p, s.wrist_base, s.elbow_base) -
                                  h.forearm_radius_m - c.radius);
      }
      if (vs_table) {
        const Eigen::Vector3d lo(cfg.table_min_xy.x(), cfg.table_min_xy.y(), 0.0);
        const Eigen::Vector3d hi(cfg.table_max_xy.x(), cfg.table_max_xy.y(), 0.0);
        best = std::min(best, (p - p.cwiseMax(lo).cwiseMin(hi)).norm() - c.radius);
      }
    }
  }
  return best;
}

TEST(Workcell, DistanceModelEqualsBruteForceSampling) {
  Scenario scenario;
  StaticBox box;
  box.size_m = {0.15, 0.3, 0.2};
  box.T_base_box = at(0.45, 0.1, 0.25);
  box.T_base_box.linear() =
      Eigen::AngleAxisd(0.5, Eigen::Vector3d(0.2, 0.3, 1).normalized()).toRotationMatrix();
  scenario.static_boxes.push_back(box);
  HumanArm human;
  human.waypoints = {{0.0, {0.9, -0.3, 0.3}}, {4.0, {0.4, 0.1, 0.35}}};
  scenario.humans.push_back(human);
  Workcell cell(exactCell(), scenario);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> angle(-3.0, 3.0);
  int near = 0;
  for (int trial = 0; trial < 40; ++trial) {
    Joint6 q{};
    for (double& v : q) v = angle(rng);
    const double t = 0.1 * trial;
    const double exact = cell.distanceAt(q, t);
    const double sampled = sampledDistance(cell, q, t);
    // Sampling 4001 points of axes ≤ 0.45 m long overestimates by ≤ 0.45 / 8000 m.
    EXPECT_LE(exact, sampled + 1e-9) << "trial " << trial;
    EXPECT_GE(exact, sampled - 0.45 / 8000.0 - 1e-9) << "trial " << trial;
    near += exact < 0.05 ? 1 : 0;
  }
  EXPECT_GT(near, 3);  // the random poses come close to (or into) the obstacles too
}

TEST(Workcell, ArmDrivenIntoABoxRecordsAContactAndProtectiveStops) {
  // A base-joint sweep from 0 to 2 rad; the box stands where forward kinematics puts the tool
  // at 1 rad.
  WorkcellConfig config = exactCell();
  config.controller.q_initial_rad = {0.0, -1.2, 1.2, -1.57, -1.57, 0.0};
  const planners::RobotModel robot = planners::RobotModel::fromFile(config.urdf_path);
  Joint6 q_mid = config.controller.q_initial_rad;
  q_mid[0] = 1.0;
  Scenario scenario;
  StaticBox box;
  box.size_m = {0.12, 0.12, 0.12};
  box.T_base_box.translation() = robot.toolPose(vec(q_mid)).translation();
  scenario.static_boxes.push_back(box);
  Joint6 q_goal = config.controller.q_initial_rad;
  q_goal[0] = 2.0;
  scenario.motion.segments.push_back(jointMove(q_goal, 3.0));
  Workcell cell(config, scenario);
  ASSERT_GT(cell.distanceAt(config.controller.q_initial_rad, 0.0),
            0.02);  // the shoulder above the table
  cell.advanceTo(5.0);
  const Ur5ControllerStatus& s = cell.controller().status();
  ASSERT_FALSE(cell.controller().contacts().empty());
  EXPECT_LE(cell.controller().contacts().front().distance_m, 0.0);
  EXPECT_GT(cell.controller().contacts().front().q[0], 0.3);
  EXPECT_LT(cell.controller().contacts().front().q[0], 1.0);
  EXPECT_GE(s.protective_stops, 1u);
  EXPECT_EQ(s.safety_mode, SafetyMode::kProtectiveStop);
  EXPECT_EQ(s.last_stop_cause, StopCause::kContact);
  for (double v : s.qd) EXPECT_EQ(v, 0.0);
  EXPECT_LT(s.q[0], 1.0);  // stopped at the box, far short of the goal
  EXPECT_LE(s.min_distance_m, 0.0);
}

TEST(Workcell, CircleScriptKeepsTheToolOnTheCircle) {
  Scenario scenario;
  MotionSegment circle;
  circle.kind = MotionKind::kCircle;
  circle.centre_base = {0.0, 0.0, 0.45};
  circle.radius_m = 0.32;
  circle.period_s = 14.69;
  circle.approach_s = 3.0;
  scenario.motion.segments.push_back(circle);
  Workcell cell(exactCell(), scenario);
  EXPECT_NEAR(cell.duration(), 3.0 + 14.69, 1e-12);
  const double omega = 2.0 * kPi / circle.period_s;
  double worst_radial = 0.0;
  double worst_height = 0.0;
  double worst_ccw = 0.0;  // direction 0 runs whichever way fits the joint limits
  double worst_cw = 0.0;
  for (double t = 3.5; t < cell.duration(); t += 0.25) {
    cell.advanceTo(t);
    const Eigen::Vector3d p =
        cell.robot().toolPose(vec(cell.controller().status().q)).translation();
    worst_radial = std::max(worst_radial, std::abs(p.head<2>().norm() - 0.32));
    worst_height = std::max(worst_height, std::abs(p.z() - 0.45));
    worst_ccw =
        std::max(worst_ccw, (p - circleToolPose(circle, omega * (t - 3.0)).translation()).norm());
    worst_cw =
        std::max(worst_cw, (p - circleToolPose(circle, -omega * (t - 3.0)).translation()).norm());
  }
  const double worst_along = std::min(worst_ccw, worst_cw);
  EXPECT_LT(worst_radial, 0.005);
  EXPECT_LT(worst_height, 0.005);
  EXPECT_LT(worst_along, 0.01);  // keeps pace with the reference angle
  EXPECT_EQ(cell.controller().status().protective_stops, 0u)
      << toString(cell.controller().status().last_stop_cause) << " at "
      << (cell.controller().contacts().empty() ? -1.0 : cell.controller().contacts()[0].t_s);
}

TEST(Workcell, JointStateIsInterpolatedBetweenControllerCycles) {
  Scenario scenario;
  scenario.motion.segments.push_back(jointMove({1.0, -1.0, 1.0, -1.0, -1.0, 1.0}, 1.0));
  WorkcellConfig config = exactCell();
  config.joint_history_s = 0.5;
  Workcell cell(config, scenario);
  cell.advanceTo(0.4);
  const Joint6 q_a = cell.controller().status().q;
  const double t_a = cell.time();
  cell.advanceTo(t_a + 1e-6);  // exactly one more cycle
  const Joint6 q_b = cell.controller().status().q;
  const double t_b = cell.time();
  ASSERT_NEAR(t_b - t_a, 0.002, 1e-12);
  const Joint6 q_mid = cell.jointStateAt(t_a + 0.25 * (t_b - t_a));
  double moved = 0.0;
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(cell.jointStateAt(t_a)[i], q_a[i], 1e-15);
    EXPECT_NEAR(cell.jointStateAt(t_b)[i], q_b[i], 1e-15);
    EXPECT_NEAR(q_mid[i], 0.75 * q_a[i] + 0.25 * q_b[i], 1e-12);
    moved += std::abs(q_b[i] - q_a[i]);
  }
  EXPECT_GT(moved, 1e-4);
  EXPECT_THROW(cell.jointStateAt(t_b + 0.01), Error);
  cell.advanceTo(1.5);
  EXPECT_NEAR(cell.historyStart(), 1.0, 0.01);  // half a second kept
  EXPECT_THROW(cell.jointStateAt(0.4), Error);
}

bool sameFrames(const std::vector<kernels::Frame>& a, const std::vector<kernels::Frame>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const std::size_t n = a[i].points.size();
    if (a[i].camera_id != b[i].camera_id || a[i].stamp_s != b[i].stamp_s ||
        n != b[i].points.size() ||
        std::memcmp(a[i].points.z.data(), b[i].points.z.data(), n * sizeof(float)) != 0) {
      return false;
    }
  }
  return true;
}

TEST(Workcell, DeterministicForASeedWhateverTheCallPattern) {
  Scenario scenario;
  HumanArm human;
  human.random_reach = RandomReach{};
  human.random_reach->seed = 5;
  scenario.humans.push_back(human);
  scenario.motion.segments.push_back(jointMove({0.5, -1.3, 1.3, -1.6, -1.57, 0.0}, 1.0));
  scenario.active_cameras = {0, 3};
  WorkcellConfig config = paperWorkcell(urdfPath(), 9);
  Workcell one(config, scenario);
  Workcell two(config, scenario);
  std::vector<kernels::Frame> all;
  one.advanceTo(0.4, all);
  std::vector<kernels::Frame> pieces;
  std::vector<kernels::Frame> part;
  for (double t : {0.05, 0.1, 0.1, 0.27, 0.4}) {
    two.advanceTo(t, part);
    pieces.insert(pieces.end(), part.begin(), part.end());
  }
  EXPECT_EQ(all.size(), 7u + 12u);  // camera 0 at 15 FPS from 0, camera 3 at 30 FPS
  EXPECT_TRUE(sameFrames(all, pieces));
  config.seed = 10;
  Workcell other(config, scenario);
  std::vector<kernels::Frame> reseeded;
  other.advanceTo(0.4, reseeded);
  EXPECT_FALSE(sameFrames(all, reseeded));
}

TEST(Workcell, GroundTruthPositionsAndVelocities) {
  Scenario scenario;
  AttachedBox carried;
  carried.T_link_box = at(0.0, 0.0, 0.06);
  scenario.attached_boxes.push_back(carried);
  HumanArm human;
  human.waypoints = {{0.0, {1.1, 0.0, 0.35}}, {2.0, {0.6, 0.2, 0.3}}};
  scenario.humans.push_back(human);
  scenario.motion.segments.push_back(jointMove({0.8, -1.3, 1.3, -1.6, -1.57, 0.0}, 2.0));
  Workcell cell(exactCell(), scenario);
  cell.advanceTo(1.5);
  const double t = 1.0;
  const double h = 1e-4;
  const std::vector<ObstacleTruth> now = cell.groundTruthAt(t);
  const std::vector<ObstacleTruth> before = cell.groundTruthAt(t - h);
  const std::vector<ObstacleTruth> after = cell.groundTruthAt(t + h);
  ASSERT_EQ(now.size(), 3u);
  EXPECT_TRUE(now[0].attached);
  const Eigen::Isometry3d tool = cell.robot().toolPose(vec(cell.jointStateAt(t)));
  EXPECT_TRUE(now[0].T_base_obstacle.isApprox(tool * at(0, 0, 0.06), 1e-12));
  EXPECT_EQ(now[2].name, "human/hand");
  EXPECT_NEAR((now[2].T_base_obstacle.translation() - Eigen::Vector3d(0.85, 0.1, 0.325)).norm(),
              0.0,
              1e-12);  // half way along, at the cosine profile's midpoint
  for (std::size_t i = 0; i < now.size(); ++i) {
    const Eigen::Vector3d fd =
        (after[i].T_base_obstacle.translation() - before[i].T_base_obstacle.translation()) /
        (2 * h);
    EXPECT_LT((fd - now[i].velocity_base).norm(), 2e-3) << now[i].name;
    EXPECT_GT(now[i].velocity_base.norm(), 0.05) << now[i].name;
  }
}

TEST(Workcell, RejectsBadSetups) {
  Scenario scenario;
  scenario.active_cameras = {7};
  EXPECT_THROW(Workcell(exactCell(), scenario), Error);
  scenario = {};
  AttachedBox box;
  box.link = "no_such_link";
  scenario.attached_boxes.push_back(box);
  EXPECT_THROW(Workcell(exactCell(), scenario), Error);
  scenario = {};
  MotionSegment far;
  far.kind = MotionKind::kCartesian;
  far.T_base_tool = at(2.0, 0.0, 0.3);
  scenario.motion.segments.push_back(far);
  try {
    Workcell cell(exactCell(), scenario);
    ADD_FAILURE() << "an unreachable Cartesian goal was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("segments[0]"), std::string::npos) << e.what();
  }
  WorkcellConfig config = exactCell();
  config.cameras[1].id = config.cameras[0].id;
  EXPECT_THROW(Workcell(config, {}), Error);
}

// The danger-map test's frames (config/scenarios/danger_map_test.yaml: the 10 x 20 x 10 cm
// box on tool0 around the three circles) rendered twice with the same seeds, once with the
// Kinect V2s' flying pixels and once without, differ in the flying pixels only. In the
// workspace (1.5 m around the base, above the table top) the engine's filter (its default
// jumps, 4 cm or 2 %) must drop the flying pixels that float off every surface and keep the
// true surface pixels. Much of the arm is seen against the back wall, about 4.7 m from a
// Kinect V2 and past its 4.5 m range, where the mixed pixels have no farther neighbour; the
// test of a nearer and a farther neighbour alone lets too many through.
TEST(Workcell, FlyingPixelFilterDropsFloatingPixelsAndKeepsSurfaces) {
  WorkcellConfig with_flying = paperWorkcell(urdfPath(), 0);
  WorkcellConfig without = with_flying;
  for (WorkcellCamera& cam : without.cameras) cam.model.noise.flying_pixel_probability = 0.0;
  Scenario scenario;
  AttachedBox carried;
  carried.size_m = {0.10, 0.20, 0.10};
  carried.T_link_box = at(0.0, 0.0, 0.06);
  scenario.attached_boxes.push_back(carried);
  for (const auto& [radius, period] : {std::pair{0.20, 9.1}, {0.32, 14.69}, {0.46, 21.06}}) {
    MotionSegment circle;
    circle.kind = MotionKind::kCircle;
    circle.centre_base = {0.0, 0.0, 0.45};
    circle.radius_m = radius;
    circle.period_s = period;
    circle.approach_s = 0.5;
    scenario.motion.segments.push_back(circle);
  }
  scenario.active_cameras = {0, 1, 2};  // the fixed cameras: two Kinect V2, the Kinect V1
  Workcell a(with_flying, scenario), b(without, scenario);
  const auto oldTest = [](const float* z, int w, std::size_t i) {  // nearer and farther only
    const float d = z[i];
    const float jump = std::max(0.04f, 0.02f * d);
    bool nearer = false, farther = false;
    for (int dv = -1; dv <= 1; ++dv) {
      for (int du = -1; du <= 1; ++du) {
        const float e = z[static_cast<std::ptrdiff_t>(i) + dv * w + du];
        nearer |= e < d - jump;
        farther |= e > d + jump;
      }
    }
    return nearer && farther;
  };
  std::size_t floating = 0, floating_dropped = 0, floating_dropped_old = 0;
  std::size_t true_v2 = 0, true_v2_dropped = 0, true_v1 = 0, true_v1_dropped = 0;
  std::vector<kernels::Frame> fa, fb;
  std::vector<std::uint8_t> mask;
  for (double t = 1.0; t < a.duration(); t += 1.5) {  // one frame of each camera every 1.5 s
    a.advanceTo(t - 0.07);
    b.advanceTo(t - 0.07);
    a.advanceTo(t, fa);
    b.advanceTo(t, fb);
    ASSERT_EQ(fa.size(), fb.size());
    for (std::size_t k = 0; k < fa.size(); ++k) {
      const kernels::Frame& A = fa[k];
      const kernels::Frame& B = fb[k];
      const int w = A.camera.width, h = A.camera.height;
      kernels::markFlyingPixels(A.points, w, h, 0.04f, 0.02f, mask);
      const float* za = A.points.z.data();
      const float* zb = B.points.z.data();
      for (int v = 1; v + 1 < h; ++v) {
        for (int u = 1; u + 1 < w; ++u) {
          const std::size_t i = static_cast<std::size_t>(v) * w + u;
          if (!std::isfinite(za[i])) continue;
          const Eigen::Vector3d p = A.T_base_cam * A.points.point(i).cast<double>();
          if (!(p.norm() < 1.5 && p.z() > 0.05)) continue;
          if (za[i] == zb[i]) {  // a true surface pixel (with the Gaussian noise)
            (A.camera_id == 2 ? true_v1 : true_v2) += 1;
            (A.camera_id == 2 ? true_v1_dropped : true_v2_dropped) += mask[i];
            continue;
          }
          ASSERT_NE(A.camera_id, 2) << "the Kinect V1 has no flying pixels";
          // Floating: more than a voxel (5 cm) from every true depth around it.
          float nearest = std::numeric_limits<float>::infinity();
          for (int dv = -1; dv <= 1; ++dv) {
            for (int du = -1; du <= 1; ++du) {
              const float e = zb[i + static_cast<std::size_t>(dv * w) + du];
              if (std::isfinite(e)) nearest = std::min(nearest, std::abs(e - za[i]));
            }
          }
          if (!(nearest > 0.05f)) continue;
          ++floating;
          floating_dropped += mask[i];
          floating_dropped_old += oldTest(za, w, i) ? 1 : 0;
        }
      }
    }
  }
  ASSERT_GT(floating, 1000u);
  ASSERT_GT(true_v2, 100000u);
  ASSERT_GT(true_v1, 100000u);
  const auto share = [](std::size_t n, std::size_t of) { return static_cast<double>(n) / of; };
  EXPECT_GE(share(floating_dropped, floating), 0.95) << floating << " floating flying pixels";
  EXPECT_LT(share(floating_dropped_old, floating), 0.95);  // what the old test left
  EXPECT_GE(1.0 - share(true_v2_dropped, true_v2), 0.99) << true_v2 << " Kinect V2 pixels";
  EXPECT_GE(1.0 - share(true_v1_dropped, true_v1), 0.99) << true_v1 << " Kinect V1 pixels";
  std::cout << "floating flying pixels " << floating << ": dropped "
            << share(floating_dropped, floating) << " (nearer/farther alone "
            << share(floating_dropped_old, floating) << "); true pixels kept: Kinect V2 "
            << 1.0 - share(true_v2_dropped, true_v2) << " of " << true_v2 << ", Kinect V1 "
            << 1.0 - share(true_v1_dropped, true_v1) << " of " << true_v1 << "\n";
}

}  // namespace
}  // namespace dangermap::hw::sim
