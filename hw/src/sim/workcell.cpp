#include "dangermap/hw/sim/workcell.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <tuple>
#include <utility>

#include "dangermap/error.hpp"
#include "dangermap/hw/sim/rig.hpp"
#include "depth_noise.hpp"

namespace dangermap::hw::sim {
namespace {

Eigen::Isometry3d translation(const Eigen::Vector3d& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = p;
  return T;
}

// Pose of a capsule solid for the segment a–b; zero-length capsules (spheres) have no axis.
Eigen::Isometry3d capsulePose(const kernels::CapsuleD& c) {
  return (c.b - c.a).norm() > 1e-12 ? segmentPose(c.a, c.b) : translation(c.a);
}

Eigen::VectorXd toVector(const Joint6& q) {
  return Eigen::Map<const Eigen::Matrix<double, 6, 1>>(q.data());
}

void requireRigid(const Eigen::Isometry3d& T, const std::string& what) {
  const Eigen::Matrix3d R = T.linear();
  const double err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (!T.matrix().allFinite() || err > 1e-6 || R.determinant() <= 0.0) {
    throw makeError("WorkcellConfig: ", what, " must be a finite rigid pose, got matrix\n",
                    T.matrix());
  }
}

WorkcellConfig validated(WorkcellConfig config) {
  config.validate();
  return config;
}

}  // namespace

void WorkcellConfig::validate() const {
  if (urdf_path.empty()) throw makeError("WorkcellConfig: urdf_path must name a URDF file");
  if (!table_min_xy.allFinite() || !table_max_xy.allFinite() ||
      !((table_max_xy - table_min_xy).minCoeff() > 0.0)) {
    throw makeError("WorkcellConfig: table needs min < max on x and y, got min [",
                    table_min_xy.transpose(), "] max [", table_max_xy.transpose(), "]");
  }
  if (!(table_height_m > 0.0) || !std::isfinite(table_height_m)) {
    throw makeError("WorkcellConfig: table_height_m must be > 0, got ", table_height_m);
  }
  if (!std::isfinite(back_wall_x_m)) {
    throw makeError("WorkcellConfig: back_wall_x_m must be finite, got ", back_wall_x_m);
  }
  if (!(joint_history_s > 0.0) || !std::isfinite(joint_history_s)) {
    throw makeError("WorkcellConfig: joint_history_s must be > 0, got ", joint_history_s);
  }
  for (std::size_t i = 0; i < fixtures.size(); ++i) {
    const StaticBox& b = fixtures[i];
    if (!b.size_m.allFinite() || !(b.size_m.minCoeff() > 0.0)) {
      throw makeError("WorkcellConfig: fixtures[", i, "].size_m must be positive, got [",
                      b.size_m.transpose(), "]");
    }
    requireRigid(b.T_base_box, "fixtures[" + std::to_string(i) + "].pose");
  }
  std::set<int> ids;
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const WorkcellCamera& c = cameras[i];
    if (!ids.insert(c.id).second) throw makeError("WorkcellConfig: duplicate camera id ", c.id);
    try {
      c.model.validate();
    } catch (const Error& e) {
      throw makeError("WorkcellConfig: cameras[", i, "] ('", c.name, "'): ", e.what());
    }
    if (!(c.phase_s >= 0.0) || !std::isfinite(c.phase_s)) {
      throw makeError("WorkcellConfig: cameras[", i, "].phase_s must be >= 0, got ", c.phase_s);
    }
    requireRigid(c.T_base_cam, "cameras[" + std::to_string(i) + "].pose");
    requireRigid(c.T_link_cam, "cameras[" + std::to_string(i) + "].mount pose");
  }
  controller.validate();
}

WorkcellConfig paperWorkcell(const std::string& urdf_path, std::uint64_t seed) {
  WorkcellConfig config;
  config.name = "paper";
  config.urdf_path = urdf_path;
  config.seed = seed;
  const char* names[] = {"kinect_v2_left", "kinect_v2_right", "kinect_v1_overhead", "f200_wrist"};
  for (const RigCamera& rc : paperRig(seed)) {
    WorkcellCamera c;
    c.id = rc.id;
    c.name = names[rc.id];
    c.model = rc.model;
    c.T_base_cam = rc.T_base_cam;
    c.phase_s = rc.phase_s;
    if (rc.id == 3) {
      c.mount_link = "wrist_camera_link";
      c.T_base_cam = Eigen::Isometry3d::Identity();
    }
    config.cameras.push_back(c);
  }
  return config;
}

Workcell::Workcell(WorkcellConfig config, Scenario scenario)
    : config_(validated(std::move(config))),
      robot_(planners::RobotModel::fromFile(config_.urdf_path)),
      last_render_t_(-std::numeric_limits<double>::infinity()) {
  scenario.validate();
  scenario_ = scenario.expanded();
  duration_s_ = scenario_.effectiveDuration();
  if (robot_.numJoints() != 6) {
    throw makeError("Workcell: the robot must have 6 joints, '", config_.urdf_path, "' has ",
                    robot_.numJoints());
  }

  // The camera set, with camera seeds derived from the workcell seed (as paperRig does).
  std::set<int> known;
  for (const WorkcellCamera& c : config_.cameras) known.insert(c.id);
  for (int id : scenario_.active_cameras) {
    if (!known.count(id)) {
      throw makeError("Workcell: scenario '", scenario_.name, "' activates camera ", id,
                      ", which workcell '", config_.name, "' does not have");
    }
  }
  for (const WorkcellCamera& c : config_.cameras) {
    const auto& active = scenario_.active_cameras;
    if (!active.empty() && std::find(active.begin(), active.end(), c.id) == active.end()) continue;
    cameras_.push_back(c);
    cameras_.back().model.seed = detail::mix64(
        config_.seed ^ (0xA0761D6478BD642Full * static_cast<std::uint64_t>(c.id + 1)));
    int link = -1;
    if (!c.mount_link.empty()) {
      link = robot_.linkIndex(c.mount_link);
      if (link < 0) {
        throw makeError("Workcell: camera '", c.name, "' is mounted on link '", c.mount_link,
                        "', which robot '", robot_.name(), "' does not have");
      }
    }
    camera_links_.push_back(link);
  }
  next_frame_.assign(cameras_.size(), 0);
  render_caches_.resize(cameras_.size());
  for (const AttachedBox& b : scenario_.attached_boxes) {
    const int link = robot_.linkIndex(b.link);
    if (link < 0) {
      throw makeError("Workcell: attached box '", b.name, "' hangs from link '", b.link,
                      "', which robot '", robot_.name(), "' does not have");
    }
    attached_links_.push_back(link);
  }

  // The scene: environment, fixtures, obstacles, robot at its initial pose.
  const double h = config_.table_height_m;
  if (config_.floor) scene_.addPlane(8.0, 8.0, translation({0.0, 0.0, -h}));
  const Eigen::Vector2d table_size = config_.table_max_xy - config_.table_min_xy;
  const Eigen::Vector2d table_centre = 0.5 * (config_.table_max_xy + config_.table_min_xy);
  scene_.addPlane(table_size.x(), table_size.y(),
                  translation({table_centre.x(), table_centre.y(), 0.0}));
  if (config_.back_wall) {
    Eigen::Isometry3d wall = translation({config_.back_wall_x_m, 0.0, 1.5 - h});
    wall.linear() = Eigen::AngleAxisd(kPi / 2.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
    scene_.addPlane(3.0, 6.0, wall);
  }
  for (const StaticBox& b : config_.fixtures) scene_.addBox(b.size_m, b.T_base_box);
  for (const StaticBox& b : scenario_.static_boxes) scene_.addBox(b.size_m, b.T_base_box);
  const Joint6 q0 = config_.controller.q_initial_rad;
  robot_.forwardKinematics(toVector(q0), link_poses_);
  for (std::size_t i = 0; i < scenario_.attached_boxes.size(); ++i) {
    const AttachedBox& b = scenario_.attached_boxes[i];
    attached_solids_.push_back(
        scene_.addBox(b.size_m, link_poses_[attached_links_[i]] * b.T_link_box));
  }
  for (const HumanArm& arm : scenario_.humans) {
    const HumanArmState s = humanArmAt(arm, 0.0);
    human_solids_.push_back(scene_.addCapsule(arm.forearm_radius_m, arm.forearm_length_m,
                                              segmentPose(s.wrist_base, s.elbow_base)));
    human_solids_.push_back(scene_.addSphere(arm.hand_radius_m, s.hand_centre_base));
  }
  robot_.collisionCapsules(link_poses_, 0.0, capsules_);
  for (std::size_t i = 0; i < capsules_.size(); ++i) {
    const kernels::CapsuleD& c = capsules_[i];
    robot_solids_.push_back(scene_.addCapsule(c.radius, (c.b - c.a).norm(), capsulePose(c)));
    capsule_vs_table_.push_back(robot_.collisionModel()[i].link != 0);
  }
  scene_.commit();

  motion_ = std::make_unique<ScriptedMotion>(scenario_.motion, robot_, q0);
  controller_ = std::make_unique<Ur5Controller>(
      config_.controller, [this](const Joint6& q, double t_s) { return distanceAt(q, t_s); });
  recordState();
}

Workcell::~Workcell() = default;

void Workcell::recordState() {
  const Ur5ControllerStatus& s = controller_->status();
  history_.push_back({s.t_s, s.q});
  while (history_.size() > 2 && history_[1].t_s < s.t_s - config_.joint_history_s) {
    history_.pop_front();
  }
}

void Workcell::stepOneCycle() {
  const MotionScript& script = scenario_.motion;
  if (!script.segments.empty()) {
    // Aim at the reference for the moment the command takes effect (after the latency).
    const Ur5ControllerConfig& cc = controller_->config();
    const double t = controller_->time();
    const double t_effect = t + cc.command_latency_s;
    const Joint6 q_ref = motion_->position(t_effect);
    const Joint6 qd_ref = motion_->velocity(t_effect);
    const Joint6& q = controller_->status().q;
    Joint6 qd{};
    double scale = 1.0;
    for (int i = 0; i < 6; ++i) {
      qd[i] = qd_ref[i] + script.position_gain_per_s * (q_ref[i] - q[i]);
      scale = std::max(scale, std::abs(qd[i]) / (script.speed_fraction * cc.qd_max_rad_s[i]));
    }
    for (double& v : qd) v /= scale;
    const double a = script.accel_fraction *
                     *std::min_element(cc.qdd_max_rad_s2.begin(), cc.qdd_max_rad_s2.end());
    controller_->speedj(qd, a, 0.0, t);
  }
  controller_->step();
  ++stats_.cycles;
  recordState();
}

void Workcell::advanceTo(double t_end_s, std::vector<kernels::Frame>& frames) {
  if (!std::isfinite(t_end_s) || t_end_s < last_render_t_) {
    throw makeError("Workcell::advanceTo: t_end must be finite and >= the previous t_end ",
                    last_render_t_, ", got ", t_end_s);
  }
  stats_ = {};
  while (controller_->time() < t_end_s - 1e-9) stepOneCycle();
  renderUntil(t_end_s, &frames);
}

void Workcell::advanceTo(double t_end_s) {
  if (!std::isfinite(t_end_s) || t_end_s < last_render_t_) {
    throw makeError("Workcell::advanceTo: t_end must be finite and >= the previous t_end ",
                    last_render_t_, ", got ", t_end_s);
  }
  stats_ = {};
  while (controller_->time() < t_end_s - 1e-9) stepOneCycle();
  renderUntil(t_end_s, nullptr);
}

void Workcell::renderUntil(double t_end_s, std::vector<kernels::Frame>* frames) {
  struct Pending {
    double stamp_s;
    std::size_t camera;
    std::uint64_t index;
  };
  std::vector<Pending> pending;
  for (std::size_t c = 0; c < cameras_.size(); ++c) {
    const WorkcellCamera& cam = cameras_[c];
    std::uint64_t& k = next_frame_[c];
    for (;; ++k) {
      const double stamp = cam.phase_s + static_cast<double>(k) / cam.model.rate_hz;
      if (stamp > t_end_s) break;
      pending.push_back({stamp, c, k});
    }
  }
  last_render_t_ = t_end_s;
  if (!frames) return;
  std::sort(pending.begin(), pending.end(), [](const Pending& a, const Pending& b) {
    return std::tie(a.stamp_s, a.camera) < std::tie(b.stamp_s, b.camera);
  });
  frames->resize(pending.size());
  double posed_t = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t i = 0; i < pending.size(); ++i) {
    const Pending& p = pending[i];
    if (!(p.stamp_s == posed_t)) {
      poseSceneAt(p.stamp_s);
      posed_t = p.stamp_s;
    }
    const WorkcellCamera& cam = cameras_[p.camera];
    kernels::Frame& f = (*frames)[i];
    if (camera_links_[p.camera] < 0) {
      // A fixed camera: only the moving solids are traced; same frame to the bit.
      cam.model.renderDepth(scene_, cam.T_base_cam, p.stamp_s, p.index, f,
                            render_caches_[p.camera]);
    } else {
      cam.model.renderDepth(scene_, cameraPoseAt(p.camera, p.stamp_s), p.stamp_s, p.index, f);
    }
    f.camera_id = cam.id;
  }
  stats_.frames = pending.size();
}

void Workcell::poseSceneAt(double t_s) {
  robot_.forwardKinematics(toVector(jointStateAt(t_s)), link_poses_);
  robot_.collisionCapsules(link_poses_, 0.0, capsules_);
  for (std::size_t i = 0; i < capsules_.size(); ++i) {
    scene_.setPose(robot_solids_[i], capsulePose(capsules_[i]));
  }
  for (std::size_t i = 0; i < attached_solids_.size(); ++i) {
    scene_.setPose(attached_solids_[i],
                   link_poses_[attached_links_[i]] * scenario_.attached_boxes[i].T_link_box);
  }
  for (std::size_t i = 0; i < scenario_.humans.size(); ++i) {
    const HumanArmState s = humanAt(i, t_s);
    scene_.setPose(human_solids_[2 * i], segmentPose(s.wrist_base, s.elbow_base));
    scene_.setPose(human_solids_[2 * i + 1], translation(s.hand_centre_base));
  }
  scene_.commit();
}

void Workcell::setHumanMotion(HumanMotionFn motion) { human_motion_ = std::move(motion); }

HumanArmState Workcell::humanAt(std::size_t i, double t_s) const {
  return human_motion_ ? human_motion_(i, t_s) : humanArmAt(scenario_.humans[i], t_s);
}

double Workcell::historyStart() const noexcept { return history_.front().t_s; }

Joint6 Workcell::jointStateAt(double t_s) const {
  // Frame stamps may exceed the last cycle's time by rounding of the stamp arithmetic.
  constexpr double kSlack = 1e-6;
  if (!(t_s >= history_.front().t_s - kSlack && t_s <= history_.back().t_s + kSlack)) {
    throw makeError("Workcell::jointStateAt: t = ", t_s, " s is outside the joint history [",
                    history_.front().t_s, ", ", history_.back().t_s, "] s");
  }
  if (t_s <= history_.front().t_s) return history_.front().q;
  if (t_s >= history_.back().t_s) return history_.back().q;
  const auto it = std::upper_bound(history_.begin(), history_.end(), t_s,
                                   [](double t, const HistorySample& s) { return t < s.t_s; });
  const HistorySample& a = *(it - 1);
  const HistorySample& b = *it;
  const double w = (t_s - a.t_s) / (b.t_s - a.t_s);
  Joint6 q{};
  for (int i = 0; i < 6; ++i) q[i] = a.q[i] + w * (b.q[i] - a.q[i]);
  return q;
}

double Workcell::distanceAt(const Joint6& q, double t_s) const {
  robot_.forwardKinematics(toVector(q), link_poses_);
  robot_.collisionCapsules(link_poses_, 0.0, capsules_);
  double best = std::numeric_limits<double>::infinity();
  // Humans first (their state once per call).
  for (std::size_t i = 0; i < scenario_.humans.size(); ++i) {
    const HumanArm& arm = scenario_.humans[i];
    const HumanArmState s = humanAt(i, t_s);
    const kernels::CapsuleD forearm{s.wrist_base, s.elbow_base, arm.forearm_radius_m};
    for (const kernels::CapsuleD& c : capsules_) {
      best = std::min({best, kernels::capsuleCapsuleDistance(c, forearm),
                       kernels::capsuleSphereDistance(c, s.hand_centre_base, arm.hand_radius_m)});
    }
  }
  for (const auto* boxes : {&config_.fixtures, &scenario_.static_boxes}) {
    for (const StaticBox& b : *boxes) {
      for (const kernels::CapsuleD& c : capsules_) {
        best = std::min(best, kernels::capsuleBoxDistance(c, b.size_m, b.T_base_box));
      }
    }
  }
  const Eigen::Vector2d table_size = config_.table_max_xy - config_.table_min_xy;
  const Eigen::Vector2d table_centre = 0.5 * (config_.table_max_xy + config_.table_min_xy);
  const Eigen::Vector3d table_half(0.5 * table_size.x(), 0.5 * table_size.y(), 0.0);
  const Eigen::Vector3d table_origin(table_centre.x(), table_centre.y(), 0.0);
  for (std::size_t i = 0; i < capsules_.size(); ++i) {
    if (!capsule_vs_table_[i]) continue;
    const kernels::CapsuleD& c = capsules_[i];
    best = std::min(best, kernels::segmentBoxDistance<double>(c.a - table_origin,
                                                              c.b - table_origin, table_half) -
                              c.radius);
  }
  return best;
}

std::vector<ObstacleTruth> Workcell::groundTruthAt(double t_s) const {
  std::vector<ObstacleTruth> out;
  if (!scenario_.attached_boxes.empty()) {
    // Central differences over ±1 ms, one-sided at the ends of the history.
    const double h = 1e-3;
    const double t0 = std::max(t_s - h, history_.front().t_s);
    const double t1 = std::min(t_s + h, history_.back().t_s);
    const std::vector<Eigen::Isometry3d> now =
        robot_.forwardKinematics(toVector(jointStateAt(t_s)));
    const std::vector<Eigen::Isometry3d> before =
        robot_.forwardKinematics(toVector(jointStateAt(t0)));
    const std::vector<Eigen::Isometry3d> after =
        robot_.forwardKinematics(toVector(jointStateAt(t1)));
    for (std::size_t i = 0; i < scenario_.attached_boxes.size(); ++i) {
      const AttachedBox& b = scenario_.attached_boxes[i];
      const int link = attached_links_[i];
      ObstacleTruth o;
      o.name = b.name;
      o.shape = ObstacleTruth::Shape::kBox;
      o.T_base_obstacle = now[link] * b.T_link_box;
      o.size_m = b.size_m;
      o.attached = true;
      if (t1 > t0) {
        o.velocity_base = ((after[link] * b.T_link_box).translation() -
                           (before[link] * b.T_link_box).translation()) /
                          (t1 - t0);
      }
      out.push_back(o);
    }
  }
  for (const auto* boxes : {&config_.fixtures, &scenario_.static_boxes}) {
    for (const StaticBox& b : *boxes) {
      ObstacleTruth o;
      o.name = b.name;
      o.shape = ObstacleTruth::Shape::kBox;
      o.T_base_obstacle = b.T_base_box;
      o.size_m = b.size_m;
      out.push_back(o);
    }
  }
  for (std::size_t i = 0; i < scenario_.humans.size(); ++i) {
    const HumanArm& arm = scenario_.humans[i];
    const HumanArmState s = humanAt(i, t_s);
    ObstacleTruth forearm;
    forearm.name = arm.name + "/forearm";
    forearm.shape = ObstacleTruth::Shape::kCapsule;
    forearm.T_base_obstacle = segmentPose(s.wrist_base, s.elbow_base);
    forearm.radius_m = arm.forearm_radius_m;
    forearm.a_base = s.wrist_base;
    forearm.b_base = s.elbow_base;
    forearm.velocity_base = s.hand_velocity_base;
    out.push_back(forearm);
    ObstacleTruth hand;
    hand.name = arm.name + "/hand";
    hand.shape = ObstacleTruth::Shape::kSphere;
    hand.T_base_obstacle = translation(s.hand_centre_base);
    hand.radius_m = arm.hand_radius_m;
    hand.velocity_base = s.hand_velocity_base;
    out.push_back(hand);
  }
  return out;
}

Eigen::Isometry3d Workcell::cameraPoseAt(std::size_t index, double t_s) const {
  const WorkcellCamera& cam = cameras_.at(index);
  const int link = camera_links_[index];
  if (link < 0) return cam.T_base_cam;
  return robot_.forwardKinematics(toVector(jointStateAt(t_s)))[link] * cam.T_link_cam;
}

}  // namespace dangermap::hw::sim
