#pragma once
/// @file
/// Scenarios for the simulated workcell: the obstacles (boxes carried by a robot link, static
/// boxes, human forearms and hands on scripted or seeded random reach paths), the robot's
/// motion script (joint moves, Cartesian moves through the UR analytic IK, circles), which
/// cameras are active, and the duration. Plain data with `validate()`; `io/scenario_yaml.hpp`
/// reads them from YAML.
///
/// Frames and units: poses and points in the robot base frame unless a name says otherwise
/// (`T_link_box`), metres, radians, seconds of simulated time from the start of the run.

#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "dangermap/hw/robot.hpp"

namespace dangermap::planners {
class RobotModel;
}  // namespace dangermap::planners

namespace dangermap::hw::sim {

/// A box rigidly attached to a robot link (the paper's 10 cm × 20 cm object on the end
/// effector). It is seen by the cameras and not removed by the robot self-filter; it is not
/// part of the controller's distance model (it touches the link carrying it).
struct AttachedBox {
  std::string name = "attached box";                             ///< for ground truth
  std::string link = "tool0";                                    ///< URDF link carrying it
  Eigen::Vector3d size_m{0.10, 0.20, 0.10};                      ///< edge lengths, link axes
  Eigen::Isometry3d T_link_box = Eigen::Isometry3d::Identity();  ///< box centre in the link
};

/// A box that does not move (base frame).
struct StaticBox {
  std::string name = "box";                                      ///< for ground truth
  Eigen::Vector3d size_m{0.1, 0.1, 0.1};                         ///< edge lengths, box axes
  Eigen::Isometry3d T_base_box = Eigen::Isometry3d::Identity();  ///< box centre
};

/// The hand centre at a time on a scripted path.
struct HandWaypoint {
  double t_s = 0.0;                                     ///< time of arrival, seconds
  Eigen::Vector3d hand_base = Eigen::Vector3d::Zero();  ///< hand-sphere centre, metres
};

/// A seeded random reach path: the hand waits at `rest_base`, reaches to a point drawn
/// uniformly in the target box, holds there, returns, pauses, and so on until the scenario
/// ends. Durations are drawn uniformly from their [min, max] ranges.
struct RandomReach {
  std::uint64_t seed = 0;                              ///< same seed → same path
  Eigen::Vector3d rest_base{1.15, 0.0, 0.35};          ///< resting hand position
  Eigen::Vector3d target_min_base{0.35, -0.40, 0.10};  ///< reach target box, low corner
  Eigen::Vector3d target_max_base{0.80, 0.40, 0.50};   ///< reach target box, high corner
  double reach_s_min = 1.0;                            ///< travel time each way, seconds
  double reach_s_max = 2.5;                            ///<
  double hold_s_min = 0.3;                             ///< time at the target, seconds
  double hold_s_max = 1.5;                             ///<
  double pause_s_min = 1.0;                            ///< time at rest between reaches
  double pause_s_max = 4.0;                            ///<
};

/// A human forearm (capsule) and hand (sphere). The hand follows its path; the forearm runs
/// from the wrist (`wrist_offset_m` from the hand centre along `elbow_direction_base`) a
/// further `forearm_length_m` towards the elbow. Between waypoints the hand moves on the
/// straight line with a cosine speed profile (at rest at every waypoint); before the first
/// waypoint and after the last it holds (or, with `loop`, the path repeats with the last
/// waypoint's time as its period, the last waypoint joining the first).
struct HumanArm {
  std::string name = "human";      ///< for ground truth
  double forearm_radius_m = 0.04;  ///< capsule radius
  double forearm_length_m = 0.26;  ///< capsule axis length
  double hand_radius_m = 0.05;     ///< sphere radius
  double wrist_offset_m = 0.07;    ///< hand centre → wrist
  Eigen::Vector3d elbow_direction_base = Eigen::Vector3d(1.0, 0.0, 0.35).normalized();
  std::vector<HandWaypoint> waypoints;      ///< scripted path (times increasing, first ≥ 0)
  bool loop = false;                        ///< repeat the scripted path
  std::optional<RandomReach> random_reach;  ///< set: the path is generated, waypoints unused
};

/// Ground truth of a human arm at an instant.
struct HumanArmState {
  Eigen::Vector3d hand_centre_base = Eigen::Vector3d::Zero();    ///< metres
  Eigen::Vector3d hand_velocity_base = Eigen::Vector3d::Zero();  ///< m/s (forearm: same)
  Eigen::Vector3d wrist_base = Eigen::Vector3d::Zero();          ///< forearm end at the hand
  Eigen::Vector3d elbow_base = Eigen::Vector3d::Zero();          ///< forearm far end
};

/// The hand waypoints of a random reach path covering [0, duration_s]. Deterministic.
std::vector<HandWaypoint> randomReachWaypoints(const RandomReach& reach, double duration_s);

/// The arm's state at `t_s` on its scripted `waypoints` (a random reach must have been
/// expanded into waypoints first: see `Scenario::expanded`). Throws Error without waypoints.
HumanArmState humanArmAt(const HumanArm& arm, double t_s);

/// One step of a motion script.
enum class MotionKind {
  kHold,       ///< stay at the current reference for `duration_s`
  kJoint,      ///< joint-space move to `q_rad` in `duration_s` (cosine speed profile)
  kCartesian,  ///< joint-space move to the IK solution of `T_base_tool` nearest to the
               ///< current reference, in `duration_s`
  kCircle,     ///< `approach_s` joint move to the circle's start, then `turns` turns of
               ///< `period_s` each at constant angular speed
};

/// A step of the robot's motion. Fields not used by `kind` are ignored.
struct MotionSegment {
  MotionKind kind = MotionKind::kHold;  ///< what this step does
  double duration_s = 1.0;              ///< kHold, kJoint, kCartesian: seconds
  Joint6 q_rad{};                       ///< kJoint: goal joint angles
  Eigen::Isometry3d T_base_tool = Eigen::Isometry3d::Identity();  ///< kCartesian: goal
  /// kCircle: the tool origin runs around `centre_base` at `radius_m` in the plane normal to
  /// `normal_base`, counter-clockwise about the normal, from `start_angle_rad` (measured from
  /// the plane's first axis, the projection of base x, or of base y when x is normal). The
  /// tool's z axis points along −normal and its x axis radially outwards, so for a circle
  /// about the base axis only the base joint turns.
  Eigen::Vector3d centre_base{0.0, 0.0, 0.4};
  double radius_m = 0.3;                                   ///< kCircle: metres
  Eigen::Vector3d normal_base = Eigen::Vector3d::UnitZ();  ///< kCircle: plane normal
  double period_s = 10.0;                                  ///< kCircle: seconds per turn
  double turns = 1.0;                                      ///< kCircle: number of turns
  double start_angle_rad = 0.0;                            ///< kCircle: start angle
  /// kCircle: +1 counter-clockwise about the normal, −1 clockwise, 0 counter-clockwise
  /// unless the turn would leave the joint limits (a full turn about the base axis fits the
  /// base joint's ±2π only one way round from a given start), then clockwise.
  int direction = 0;
  /// kCircle: seconds of the joint move to the start; 0 jumps the reference there (the
  /// tracking law then closes the gap at the speed limit).
  double approach_s = 2.0;

  /// Seconds this step takes.
  double totalDuration() const noexcept;
};

/// The robot's motion: the segments run in order, the whole list `repetitions` times, then
/// the robot holds the last reference. Executed through the controller's `speedj` with a
/// tracking law: feed-forward reference velocity plus `position_gain_per_s` × position
/// error, scaled uniformly to `speed_fraction` of the joint speed limits, at
/// `accel_fraction` of the smallest joint acceleration limit (DESIGN.md: 50 %, 60 %).
struct MotionScript {
  std::vector<MotionSegment> segments;  ///< empty: the robot holds its initial pose
  int repetitions = 1;                  ///< times the segment list runs (>= 1)
  double speed_fraction = 0.5;          ///< of the controller's joint speed limits
  double accel_fraction = 0.6;          ///< of the controller's joint acceleration limits
  double position_gain_per_s = 8.0;     ///< P gain on the position error, 1/s
  double sample_period_s = 0.01;        ///< the reference is sampled at this step, seconds

  /// Seconds of the whole script (all repetitions).
  double totalDuration() const noexcept;
};

/// Everything that happens in one simulated run of a workcell.
struct Scenario {
  std::string name = "scenario";            ///< for reports
  std::string workcell_path;                ///< workcell YAML (io resolves it); may be empty
  std::vector<AttachedBox> attached_boxes;  ///< carried by robot links
  std::vector<StaticBox> static_boxes;      ///< obstacles that do not move
  std::vector<HumanArm> humans;             ///< moving forearms and hands
  MotionScript motion;                      ///< what the robot does
  std::vector<int> active_cameras;          ///< camera ids rendering frames; empty: all
  double duration_s = 0.0;                  ///< seconds; 0: the motion script's length

  /// Throws dangermap::Error naming the bad field and value.
  void validate() const;

  /// The duration of the run: `duration_s`, or the script's length when it is 0.
  double effectiveDuration() const noexcept;

  /// A copy whose random reach paths are expanded into waypoints over the run.
  Scenario expanded() const;
};

/// The reference joint trajectory of a motion script, sampled every `sample_period_s` from
/// the start pose `q_start`, linear between samples. Immutable and thread-safe once built.
class ScriptedMotion {
 public:
  /// Builds the reference: Cartesian goals and circles through the robot's analytic IK,
  /// each IK solution the one nearest to the previous reference. Throws Error naming the
  /// segment for an unreachable pose or a circle on which the IK jumps between branches.
  ScriptedMotion(const MotionScript& script, const planners::RobotModel& robot,
                 const Joint6& q_start);

  /// Reference joint angles at `t_s` (held before 0 and after the end).
  Joint6 position(double t_s) const noexcept;
  /// Reference joint speeds at `t_s` (0 outside the script).
  Joint6 velocity(double t_s) const noexcept;
  /// Seconds covered by the reference.
  double duration() const noexcept { return duration_s_; }
  /// Start time of every executed segment (segment i of repetition r at index
  /// r·segments + i), seconds.
  const std::vector<double>& segmentStarts() const noexcept { return segment_starts_; }

 private:
  double dt_s_ = 0.01;
  double duration_s_ = 0.0;
  std::vector<Joint6> samples_;
  std::vector<double> segment_starts_;
};

/// The tool pose on a circle segment at angle `angle_rad` (see MotionSegment::kCircle).
Eigen::Isometry3d circleToolPose(const MotionSegment& circle, double angle_rad);

}  // namespace dangermap::hw::sim
