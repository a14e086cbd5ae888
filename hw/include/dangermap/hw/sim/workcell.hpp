#pragma once
/// @file
/// The simulated workcell of the paper: a UR5 on a table, posed from the joint state of a
/// simulated controller, obstacles from a scenario, and depth cameras (fixed, or mounted on
/// a robot link like the wrist F200) rendering organised frames at their own rates.
///
/// Time is injected: `advanceTo(t)` steps the controller cycle by cycle (500 Hz by default),
/// streaming `speedj` commands that track the scenario's motion script, and then renders
/// every camera frame stamped up to t with the robot, the carried boxes and the humans posed
/// as they were at that frame's stamp. Everything is a function of the configuration, the
/// scenario and the seeds: no wall clock, no dependence on thread count or call pattern.
///
/// Frames: the robot base frame (z up, origin at the base on the table top, x towards the
/// person in front of the table), metres, radians, seconds.

#include <Eigen/Geometry>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dangermap/hw/robot.hpp"
#include "dangermap/hw/sim/depth_camera.hpp"
#include "dangermap/hw/sim/scenario.hpp"
#include "dangermap/hw/sim/scene.hpp"
#include "dangermap/hw/sim/ur5_controller.hpp"
#include "dangermap/kernels/capsules.hpp"
#include "dangermap/kernels/types.hpp"
#include "dangermap/planners/robot_model.hpp"

namespace dangermap::hw::sim {

/// One camera of the workcell: fixed (`mount_link` empty, pose `T_base_cam`) or carried by
/// a robot link (pose FK(link)·`T_link_cam` at each frame's stamp).
struct WorkcellCamera {
  int id = 0;                   ///< Frame::camera_id
  std::string name = "camera";  ///< for reports
  /// Intrinsics, rate, noise; its seed is replaced by one derived from WorkcellConfig::seed
  /// and `id`.
  DepthCameraModel model;
  Eigen::Isometry3d T_base_cam = Eigen::Isometry3d::Identity();  ///< fixed optical pose
  std::string mount_link;  ///< URDF link carrying the camera; empty: fixed
  Eigen::Isometry3d T_link_cam = Eigen::Isometry3d::Identity();  ///< optical frame in the link
  double phase_s = 0.0;  ///< stamp of frame k is phase_s + k / model.rate_hz
};

/// The static layout: environment, robot, cameras and controller. Aggregate with defaults
/// equal to the paper's workcell without cameras (see `paperWorkcell`).
struct WorkcellConfig {
  std::string name = "workcell";  ///< for reports
  std::string urdf_path;          ///< the robot description (required)
  /// Table top at z = 0 spanning [table_min_xy, table_max_xy] (DefaultScene's table); the
  /// floor is `table_height_m` below it.
  Eigen::Vector2d table_min_xy{-0.4, -0.8};
  Eigen::Vector2d table_max_xy{1.2, 0.8};  ///< metres
  double table_height_m = 0.75;            ///< table top above the floor, metres
  bool floor = true;                       ///< an 8 m × 8 m floor plane
  bool back_wall = true;                   ///< a 3 m × 6 m wall behind the robot
  double back_wall_x_m = -1.6;             ///< its x, metres
  std::vector<StaticBox> fixtures;         ///< boxes that are part of the cell
  std::vector<WorkcellCamera> cameras;     ///< ids unique
  Ur5ControllerConfig controller;          ///< the simulated UR5 controller
  /// Camera noise seeds derive from this and the camera id (as `paperRig` does).
  std::uint64_t seed = 0;
  /// Joint states are kept this long behind the controller's time, seconds.
  double joint_history_s = 30.0;

  /// Throws dangermap::Error naming the bad field and value.
  void validate() const;
};

/// The paper's workcell (`config/workcells/paper.yaml` describes the same): DefaultScene's
/// floor, table and wall, no fixtures, and `paperRig(seed)`'s cameras, the F200 (id 3) on
/// `wrist_camera_link` instead of its fixed stand-in pose.
WorkcellConfig paperWorkcell(const std::string& urdf_path, std::uint64_t seed = 0);

/// Ground truth of one scenario obstacle at an instant.
struct ObstacleTruth {
  enum class Shape { kBox, kSphere, kCapsule };
  std::string name;           ///< obstacle name (humans: name + "/forearm", name + "/hand")
  Shape shape = Shape::kBox;  ///< what the parameters below describe
  /// Box: its centre pose. Sphere: translation = centre. Capsule: `segmentPose(a, b)`.
  Eigen::Isometry3d T_base_obstacle = Eigen::Isometry3d::Identity();
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();  ///< box edge lengths
  double radius_m = 0.0;                             ///< sphere, capsule
  Eigen::Vector3d a_base = Eigen::Vector3d::Zero();  ///< capsule axis ends
  Eigen::Vector3d b_base = Eigen::Vector3d::Zero();  ///<
  /// Velocity of the centre (boxes carried by the robot: by central differences of the
  /// interpolated joint states over ±1 ms), m/s.
  Eigen::Vector3d velocity_base = Eigen::Vector3d::Zero();
  bool attached = false;  ///< carried by a robot link
};

/// The state of human `index` (into `Scenario::humans`) at `t_s`: replaces the scripted
/// path, for humans whose motion depends on the robot's (see `CautiousHumans`).
using HumanMotionFn = std::function<HumanArmState(std::size_t index, double t_s)>;

/// Timings and counts of the last `advanceTo`.
struct WorkcellStepStats {
  std::uint64_t cycles = 0;  ///< controller cycles stepped
  std::uint64_t frames = 0;  ///< frames rendered
};

/// The simulated workcell. Not copyable or movable (the controller's distance model refers
/// to it). Not thread-safe: one owner advances it; renders use the caller's TBB arena.
class Workcell {
 public:
  /// Loads the robot, builds the scene, the controller (initial pose from
  /// `config.controller.q_initial_rad`) and the scripted reference. Throws dangermap::Error
  /// for an invalid configuration or scenario, an unknown link or camera id, or an
  /// unreachable motion script.
  Workcell(WorkcellConfig config, Scenario scenario = {});
  ~Workcell();
  Workcell(const Workcell&) = delete;
  Workcell& operator=(const Workcell&) = delete;

  /// Steps the controller until its time reaches `t_end_s` (streaming the tracking
  /// commands), then renders into `frames` (resized; pass the same vector every call) every
  /// active camera's frame stamped in (previous t_end, t_end] — frames stamped 0 included
  /// on the first call — in stamp order, ties by camera order. Throws Error if t_end is
  /// earlier than the previous call's or not finite.
  void advanceTo(double t_end_s, std::vector<kernels::Frame>& frames);

  /// As above without rendering (frames in the interval are skipped).
  void advanceTo(double t_end_s);

  /// The controller's simulated time, seconds.
  double time() const noexcept { return controller_->time(); }
  /// The scenario's duration (`Scenario::effectiveDuration`), seconds.
  double duration() const noexcept { return duration_s_; }
  /// True once `time()` has reached `duration()`.
  bool finished() const noexcept { return time() >= duration_s_ - 1e-9; }

  /// Joint angles at `t_s`, linearly interpolated between the recorded controller states.
  /// Throws Error for a time outside the kept history [oldest, time()].
  Joint6 jointStateAt(double t_s) const;
  /// The oldest time `jointStateAt` still answers, seconds.
  double historyStart() const noexcept;

  /// Minimum distance (metres; ≤ 0 is contact) between the robot's collision capsules at
  /// `q` and the obstacles at `t_s`: static boxes and fixtures (capsule–box), human forearms
  /// (capsule–capsule) and hands (capsule–sphere), and the table (capsule–rectangle, base
  /// link excluded). Exact. This is the controller's DistanceModel. +inf with nothing near.
  double distanceAt(const Joint6& q, double t_s) const;

  /// Ground truth of every scenario obstacle at `t_s` (attached boxes need `t_s` within the
  /// joint history).
  std::vector<ObstacleTruth> groundTruthAt(double t_s) const;

  /// Pose of camera `index` (into `cameras()`) at `t_s` (mounted cameras: from the joint
  /// history).
  Eigen::Isometry3d cameraPoseAt(std::size_t index, double t_s) const;

  /// The active cameras (the scenario's camera set), in configuration order.
  const std::vector<WorkcellCamera>& cameras() const noexcept { return cameras_; }
  const planners::RobotModel& robot() const noexcept { return robot_; }
  const Ur5Controller& controller() const noexcept { return *controller_; }
  /// The controller, for commands of your own (they compete with the script's tracking;
  /// use a scenario without segments to drive it alone) and protective-stop unlocks.
  Ur5Controller& controller() noexcept { return *controller_; }
  const ScriptedMotion& motion() const noexcept { return *motion_; }
  const Scenario& scenario() const noexcept { return scenario_; }
  const WorkcellConfig& config() const noexcept { return config_; }
  /// The scene as posed for the last rendered frame.
  const Scene& scene() const noexcept { return scene_; }
  /// Scene ids of the robot's capsules, in `robot().collisionModel()` order.
  const std::vector<SolidId>& robotSolids() const noexcept { return robot_solids_; }
  const WorkcellStepStats& lastStepStats() const noexcept { return stats_; }

  /// Replaces the humans' scripted paths (rendering, distance model, ground truth); empty
  /// restores them. The function is called with non-decreasing times within one cycle's
  /// rendering and for the cycle's own time by the distance model.
  void setHumanMotion(HumanMotionFn motion);
  /// Human `index`'s state at `t_s` (scripted, or from `setHumanMotion`).
  HumanArmState humanAt(std::size_t index, double t_s) const;
  /// Poses the scene (robot, carried boxes, humans) at `t_s` and commits it, as is done
  /// before rendering a frame stamped `t_s`.
  void poseSceneAt(double t_s);

 private:
  struct HistorySample {
    double t_s;
    Joint6 q;
  };
  void stepOneCycle();
  void recordState();
  void renderUntil(double t_end_s, std::vector<kernels::Frame>* frames);

  WorkcellConfig config_;
  Scenario scenario_;
  planners::RobotModel robot_;
  std::vector<WorkcellCamera> cameras_;
  std::vector<int> camera_links_;  ///< per camera, mount link index or −1
  std::vector<int> attached_links_;
  double duration_s_ = 0.0;
  Scene scene_;
  std::vector<SolidId> robot_solids_;
  std::vector<SolidId> attached_solids_;
  std::vector<SolidId> human_solids_;   ///< forearm, hand per human
  std::vector<bool> capsule_vs_table_;  ///< per collision capsule: checked against the table
  std::unique_ptr<ScriptedMotion> motion_;
  std::unique_ptr<Ur5Controller> controller_;  ///< built last: its distance model uses the rest
  std::deque<HistorySample> history_;
  HumanMotionFn human_motion_;
  std::vector<std::uint64_t> next_frame_;
  /// Per camera: the fixed cameras' static-scene depth, reused from frame to frame.
  std::vector<DepthRenderCache> render_caches_;
  double last_render_t_;
  WorkcellStepStats stats_;
  // Scratch of distanceAt (the controller calls it once per cycle).
  mutable std::vector<Eigen::Isometry3d> link_poses_;
  mutable std::vector<kernels::CapsuleD> capsules_;
};

}  // namespace dangermap::hw::sim
