#pragma once
/// @file
/// Time parameterisation of joint paths and their sampling into joint-velocity commands
/// (what URScript's speedj takes).

#include <Eigen/Core>
#include <functional>
#include <vector>

#include "dangermap/planners/robot_model.hpp"

namespace dangermap::planners {

/// Execution limits as fractions of the model's joint limits (Table I: 50 % / 60 %).
struct TimeParameterizationConfig {
  double velocity_scale = 0.5;      ///< of each joint's velocity limit
  double acceleration_scale = 0.6;  ///< of each joint's acceleration limit
  /// Corner blending: at an inner waypoint the next motion may start before the previous one
  /// has ended, so that the arm rounds the corner instead of stopping there, as long as the
  /// rounded motion stays within this distance of the path (rad, joint-space L2 norm), within
  /// the limits, and free by the caller's motion check (parameterizeTime's `motion_free`;
  /// without one the arm stops at every waypoint). 0 (the default): always stop at the
  /// waypoints. Off by default: with 0.05 rad one of the 20 seeded `sim intrusion` trials
  /// (seed 1, trial 13) ended in a contact (its reflex back-tracked, found the stretch
  /// blocked 22 ms later and escaped; the hand reached the arm), where the same trial with
  /// stops at the waypoints escaped at once without contact (see README).
  double blend_deviation_rad = 0.0;
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// A motion check for corner blending: whether the straight joint motion a → b is free.
using MotionFreeFn = std::function<bool(const Eigen::VectorXd& a, const Eigen::VectorXd& b)>;

/// A timed joint trajectory: the path's waypoints, each motion between two of them a
/// synchronised minimum-jerk (quintic) profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ that starts and ends
/// at rest with zero acceleration. The duration of a motion is the shortest for which every
/// joint stays within its scaled velocity (peak 1.875·Δq/T) and acceleration (peak
/// 5.7735·Δq/T²) limits. As constructed, the robot stops at each waypoint: a joint path has
/// corners there, and following it exactly needs a stop. blendCorner() lets the motion after
/// a waypoint start before the one into it has ended (the two profiles add up while both
/// run), which rounds the corner: position, velocity and acceleration stay continuous.
class JointTrajectory {
 public:
  JointTrajectory() = default;
  /// Throws dangermap::Error for an empty path, wrong joint counts or non-positive limits.
  JointTrajectory(const std::vector<Eigen::VectorXd>& path, const std::vector<double>& max_velocity,
                  const std::vector<double>& max_acceleration);
  /// Total duration, seconds.
  double duration() const noexcept { return duration_s_; }
  /// Position, velocity and acceleration at time t (clamped to [0, duration]).
  void sample(double t, Eigen::VectorXd& q, Eigen::VectorXd& qd, Eigen::VectorXd& qdd) const;
  /// Position at t.
  Eigen::VectorXd position(double t) const;
  /// The time at each waypoint (the first 0, the last the duration); for a rounded corner,
  /// the middle of its rounding, where the arm is nearest the waypoint.
  const std::vector<double>& waypointTimes() const noexcept { return waypoint_s_; }
  /// Rounds the corner at inner waypoint `i` (0 < i < waypoints − 1) if it can: the motion
  /// out of it starts the longest time before the motion into it ends (at most half of
  /// either, halved up to four times) for which the rounded stretch stays within the limits,
  /// within `max_deviation` (rad, L2) of the path, and passes `motion_free` between
  /// successive samples. Returns whether the corner was rounded. Corners are rounded in
  /// increasing order of `i`.
  bool blendCorner(std::size_t i, double max_deviation, const MotionFreeFn& motion_free);
  /// Time the motion into inner waypoint `i` overlaps the motion out of it (0: a stop).
  double cornerOverlap(std::size_t i) const noexcept {
    return i > 0 && i + 1 < waypoints_.size() ? overlap_s_[i] : 0.0;
  }

 private:
  void updateTimes();
  std::vector<Eigen::VectorXd> waypoints_;
  std::vector<double> max_velocity_, max_acceleration_;
  std::vector<double> motion_s_;   ///< duration of the motion into waypoint i (index 0: 0)
  std::vector<double> overlap_s_;  ///< overlap at waypoint i (0 at the ends)
  std::vector<double> begin_s_;    ///< start of the motion into waypoint i
  std::vector<double> waypoint_s_;
  double duration_s_ = 0.0;
};

/// Times `path` within the model's limits scaled by `config`; with `motion_free` and
/// `config.blend_deviation_rad` > 0, every inner corner is rounded where
/// JointTrajectory::blendCorner can (else the arm stops there).
JointTrajectory parameterizeTime(const RobotModel& model, const std::vector<Eigen::VectorXd>& path,
                                 const TimeParameterizationConfig& config = {},
                                 const MotionFreeFn& motion_free = {});

/// One speedj command: hold velocity qd over [t_s, t_s + 1/rate).
struct VelocityCommand {
  double t_s = 0.0;           ///< start of the control cycle
  Eigen::VectorXd q;          ///< position at t_s
  Eigen::VectorXd qd;         ///< joint velocities, rad/s: the mean over the cycle, so integrating
                              ///< the commands reproduces the trajectory at every cycle boundary
  double acceleration = 0.0;  ///< speedj's a: the largest |Δqd|·rate to reach qd, rad/s²
};

/// Samples the trajectory every 1/rate_hz seconds into velocity commands, ending with one
/// zero-velocity command at the goal. Throws dangermap::Error unless rate_hz is 125 or 500.
std::vector<VelocityCommand> velocityCommands(const JointTrajectory& trajectory, double rate_hz);

}  // namespace dangermap::planners
