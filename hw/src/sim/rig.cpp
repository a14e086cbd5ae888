#include "dangermap/hw/sim/rig.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <tuple>
#include <utility>

#include "dangermap/error.hpp"
#include "depth_noise.hpp"

namespace dangermap::hw::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTableHeightM = 0.75;
constexpr double kForearmRadiusM = 0.04;
constexpr double kForearmLengthM = 0.26;
constexpr double kHandRadiusM = 0.05;
constexpr double kWristOffsetM = 0.07;  // hand centre → wrist end of the forearm

Eigen::Isometry3d translation(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

void placeObstacle(Scene& scene, SolidId forearm, SolidId hand, double t_s) {
  const ObstacleState s = DefaultScene::obstacleAt(t_s);
  scene.setPose(forearm, segmentPose(s.wrist_base, s.elbow_base));
  scene.setPose(
      hand, translation(s.hand_centre_base.x(), s.hand_centre_base.y(), s.hand_centre_base.z()));
}

}  // namespace

std::vector<RigCamera> paperRig(std::uint64_t seed) {
  const Eigen::Vector3d kinect_target(0.3, 0.0, 0.3);
  const double radius_m = 2.2;
  const double height_m = 1.2;
  std::vector<RigCamera> rig(4);
  for (int i = 0; i < 2; ++i) {
    const double azimuth = (i == 0 ? 1.0 : -1.0) * kPi / 4.0;
    rig[i].id = i;
    rig[i].model = kinectV2();
    rig[i].T_base_cam = lookAt(
        Eigen::Vector3d(radius_m * std::cos(azimuth), radius_m * std::sin(azimuth), height_m),
        kinect_target);
    rig[i].phase_s = i / 45.0;
  }
  rig[2].id = 2;
  rig[2].model = kinectV1();
  rig[2].T_base_cam = lookAt(Eigen::Vector3d(0.3, 0.0, 2.2), Eigen::Vector3d(0.3, 0.0, 0.0),
                             Eigen::Vector3d::UnitX());
  rig[2].phase_s = 2.0 / 45.0;
  // Stand-in for the wrist-mounted F200: a fixed pose above the workspace until the robot
  // model can drive it through `trajectory`.
  rig[3].id = 3;
  rig[3].model = intelF200();
  rig[3].T_base_cam = lookAt(Eigen::Vector3d(0.45, 0.0, 0.6), Eigen::Vector3d(0.45, 0.0, 0.0),
                             Eigen::Vector3d::UnitX());
  rig[3].phase_s = 1.0 / 120.0;
  for (RigCamera& camera : rig) {
    camera.model.seed = detail::mix64(seed ^ (0xA0761D6478BD642Full * (camera.id + 1)));
  }
  return rig;
}

ObstacleState DefaultScene::obstacleAt(double t_s) {
  const double reach = 0.5 - 0.5 * std::cos(2.0 * kPi * t_s / 8.0);  // 0 out … 1 in
  const double sway = std::sin(2.0 * kPi * t_s / 13.0);
  const double bob = std::sin(2.0 * kPi * t_s / 5.0);
  ObstacleState s;
  s.hand_centre_base =
      Eigen::Vector3d(1.15 - 0.65 * reach, 0.35 * sway, 0.35 - 0.10 * reach + 0.05 * bob);
  // The forearm points back and up towards a person standing in front of the table.
  const Eigen::Vector3d to_elbow = Eigen::Vector3d(1.0, 0.25 * sway, 0.35).normalized();
  s.wrist_base = s.hand_centre_base + kWristOffsetM * to_elbow;
  s.elbow_base = s.wrist_base + kForearmLengthM * to_elbow;
  return s;
}

void DefaultScene::updateScene(double t_s) {
  placeObstacle(scene, forearm, hand, t_s);
  scene.commit();
}

SceneAnimator DefaultScene::animator() const {
  const SolidId forearm_id = forearm;
  const SolidId hand_id = hand;
  return
      [forearm_id, hand_id](Scene& s, double t_s) { placeObstacle(s, forearm_id, hand_id, t_s); };
}

DefaultScene defaultScene() {
  DefaultScene d;
  Scene& s = d.scene;
  d.floor = s.addPlane(8.0, 8.0, translation(0.0, 0.0, -kTableHeightM));
  d.table = s.addPlane(1.6, 1.6, translation(0.4, 0.0, 0.0));
  Eigen::Isometry3d wall = translation(-1.6, 0.0, 1.5 - kTableHeightM);
  wall.linear() = Eigen::AngleAxisd(kPi / 2.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  d.back_wall = s.addPlane(3.0, 6.0, wall);
  // A parts bin, a fixture and a rotated block on the table.
  d.boxes.push_back(s.addAxisAlignedBox({0.15, -0.65, 0.0}, {0.45, -0.45, 0.15}));
  d.boxes.push_back(s.addAxisAlignedBox({0.19, 0.44, 0.0}, {0.31, 0.56, 0.25}));
  Eigen::Isometry3d block = translation(0.75, 0.0, 0.04);
  block.linear() = Eigen::AngleAxisd(kPi / 6.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  d.boxes.push_back(s.addBox({0.2, 0.1, 0.08}, block));
  const ObstacleState s0 = DefaultScene::obstacleAt(0.0);
  d.forearm =
      s.addCapsule(kForearmRadiusM, kForearmLengthM, segmentPose(s0.wrist_base, s0.elbow_base));
  d.hand = s.addSphere(kHandRadiusM, s0.hand_centre_base);
  s.commit();
  return d;
}

SimulatedRig::SimulatedRig(Scene scene, std::vector<RigCamera> cameras, SceneAnimator animate)
    : scene_(std::move(scene)),
      cameras_(std::move(cameras)),
      animate_(std::move(animate)),
      next_frame_(cameras_.size(), 0),
      last_t_(-std::numeric_limits<double>::infinity()) {
  std::set<int> ids;
  for (const RigCamera& camera : cameras_) {
    camera.model.validate();
    if (!ids.insert(camera.id).second) {
      throw makeError("SimulatedRig: duplicate camera id ", camera.id);
    }
    if (!(camera.phase_s >= 0.0) || !std::isfinite(camera.phase_s)) {
      throw makeError("SimulatedRig: camera ", camera.id, " phase_s must be >= 0, got ",
                      camera.phase_s);
    }
  }
  scene_.commit();
}

SimulatedRig SimulatedRig::paper(std::uint64_t seed) {
  DefaultScene world = defaultScene();
  SceneAnimator animate = world.animator();
  return SimulatedRig(std::move(world.scene), paperRig(seed), std::move(animate));
}

void SimulatedRig::framesUntil(double t_end, std::vector<kernels::Frame>& out) {
  if (!std::isfinite(t_end) || t_end < last_t_) {
    throw makeError("SimulatedRig::framesUntil: t_end must be finite and >= the previous t_end ",
                    last_t_, ", got ", t_end);
  }
  struct Pending {
    double stamp_s;
    std::size_t camera;
    std::uint64_t index;
  };
  std::vector<Pending> pending;
  for (std::size_t c = 0; c < cameras_.size(); ++c) {
    std::uint64_t& k = next_frame_[c];
    for (; cameras_[c].stampOf(k) <= t_end; ++k) pending.push_back({cameras_[c].stampOf(k), c, k});
  }
  std::sort(pending.begin(), pending.end(), [](const Pending& a, const Pending& b) {
    return std::tie(a.stamp_s, a.camera) < std::tie(b.stamp_s, b.camera);
  });
  out.resize(pending.size());
  double scene_time = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t i = 0; i < pending.size(); ++i) {
    const Pending& p = pending[i];
    if (animate_ && !(p.stamp_s == scene_time)) {
      animate_(scene_, p.stamp_s);
      scene_time = p.stamp_s;
    }
    scene_.commit();
    const RigCamera& camera = cameras_[p.camera];
    camera.model.renderDepth(scene_, camera.poseAt(p.stamp_s), p.stamp_s, p.index, out[i]);
    out[i].camera_id = camera.id;
  }
  last_t_ = t_end;
}

}  // namespace dangermap::hw::sim
