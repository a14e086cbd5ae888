// The robot self-filter on frames rendered in the workcell: the pixels that see the robot
// go, the others stay (issue acceptance: >= 99 % of robot pixels, < 0.5 % of the rest).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <iostream>

#include "dangermap/hw/sim/workcell.hpp"
#include "dangermap/kernels/capsule_scene.hpp"
#include "dangermap/kernels/capsules.hpp"

namespace dangermap::hw::sim {
namespace {

std::string urdf() {
  const char* dir = std::getenv("DANGERMAP_SOURCE_DIR");
  return std::string(dir ? dir : ".") + "/config/robots/ur5.urdf";
}

struct Counts {
  std::size_t robot = 0, robot_removed = 0, other = 0, other_removed = 0;
};

// Renders the fixed cameras while the arm moves and classifies every valid pixel by what its
// ray hits in the scene posed at the frame's stamp.
Counts run(bool noise, bool ray_mask) {
  WorkcellConfig cfg = paperWorkcell(urdf(), 5);
  for (WorkcellCamera& c : cfg.cameras) c.model.noise_enabled = noise;
  Scenario sc;
  MotionSegment move;
  move.kind = MotionKind::kJoint;
  move.q_rad = {-0.5, -1.1, 1.2, -1.7, -1.57, 0.3};
  move.duration_s = 1.2;
  sc.motion.segments.push_back(move);
  Workcell cell(cfg, sc);
  std::vector<kernels::Frame> frames;
  cell.advanceTo(0.9, frames);
  Counts n;
  kernels::CapsuleScene body_scene;
  for (const kernels::Frame& f : frames) {
    if (f.camera_id == 3 || f.stamp_s < 0.4) continue;
    const Joint6 q = cell.jointStateAt(f.stamp_s);
    const auto padded = cell.robot().collisionCapsules(
        Eigen::Map<const Eigen::Matrix<double, 6, 1>>(q.data()), 0.005);
    std::vector<kernels::Capsule> body;
    for (const auto& c : padded) body.push_back(c.cast<float>());
    std::vector<std::uint8_t> mask;
    if (ray_mask) {
      body_scene.build(body);
      body_scene.maskHitPoints(f.points, f.T_base_cam, 0.02, mask);
    }
    cell.poseSceneAt(f.stamp_s);
    const auto& robot_solids = cell.robotSolids();
    for (std::size_t i = 0; i < f.points.size(); ++i) {
      if (!std::isfinite(f.points.z[i])) continue;
      const Eigen::Vector3d p_cam = f.points.point(i).cast<double>();
      const Eigen::Vector3d dir = f.T_base_cam.linear() * p_cam.normalized();
      const RayHit hit = cell.scene().intersect(f.T_base_cam.translation(), dir);
      const bool is_robot = hit.hit && std::find(robot_solids.begin(), robot_solids.end(),
                                                 hit.solid) != robot_solids.end();
      bool removed;
      if (ray_mask) {
        removed = mask[i] != 0;
      } else {
        const Eigen::Vector3f p = (f.T_base_cam * p_cam).cast<float>();
        removed = false;
        for (const auto& c : body)
          removed = removed || kernels::pointInCapsule(c, p.x(), p.y(), p.z());
      }
      (is_robot ? n.robot : n.other) += 1;
      (is_robot ? n.robot_removed : n.other_removed) += removed ? 1 : 0;
    }
  }
  return n;
}

TEST(WorkcellSelfFilter, CapsulesRemoveTheRobotsPixelsOnExactFrames) {
  const Counts n = run(false, false);
  std::cout << "capsules, exact frames: robot " << n.robot_removed << " / " << n.robot
            << " removed, others " << n.other_removed << " / " << n.other << "\n";
  ASSERT_GT(n.robot, 5000u);
  EXPECT_GE(n.robot_removed, 0.99 * n.robot) << n.robot_removed << " of " << n.robot;
  EXPECT_LT(n.other_removed, 0.005 * n.other) << n.other_removed << " of " << n.other;
}

TEST(WorkcellSelfFilter, RayMaskRemovesTheRobotsPixelsOnNoisyFrames) {
  const Counts n = run(true, true);
  std::cout << "ray mask, noisy frames: robot " << n.robot_removed << " / " << n.robot
            << " removed, others " << n.other_removed << " / " << n.other << "\n";
  ASSERT_GT(n.robot, 5000u);
  EXPECT_GE(n.robot_removed, 0.99 * n.robot) << n.robot_removed << " of " << n.robot;
  EXPECT_LT(n.other_removed, 0.005 * n.other) << n.other_removed << " of " << n.other;
}

}  // namespace
}  // namespace dangermap::hw::sim
