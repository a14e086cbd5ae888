#pragma once
/// @file
/// Time parameterisation of joint paths and their sampling into joint-velocity commands
/// (what URScript's speedj takes).

#include <Eigen/Core>
#include <vector>

#include "dangermap/planners/robot_model.hpp"

namespace dangermap::planners {

/// Execution limits as fractions of the model's joint limits (Table I: 50 % / 60 %).
struct TimeParameterizationConfig {
  double velocity_scale = 0.5;      ///< of each joint's velocity limit
  double acceleration_scale = 0.6;  ///< of each joint's acceleration limit
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// A timed joint trajectory: the path's waypoints, each motion between two of them a
/// synchronised minimum-jerk (quintic) profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ that starts and ends
/// at rest with zero acceleration, so the acceleration is continuous everywhere. The robot
/// stops at each waypoint: a joint path has corners there, and following it exactly needs a
/// stop (shortcut paths have few waypoints). The duration of a motion is the shortest for
/// which every joint stays within its scaled velocity (peak 1.875·Δq/T) and acceleration
/// (peak 5.7735·Δq/T²) limits.
class JointTrajectory {
 public:
  JointTrajectory() = default;
  /// Throws dangermap::Error for an empty path, wrong joint counts or non-positive limits.
  JointTrajectory(const std::vector<Eigen::VectorXd>& path, const std::vector<double>& max_velocity,
                  const std::vector<double>& max_acceleration);
  /// Total duration, seconds.
  double duration() const noexcept { return start_s_.empty() ? 0.0 : start_s_.back(); }
  /// Position, velocity and acceleration at time t (clamped to [0, duration]).
  void sample(double t, Eigen::VectorXd& q, Eigen::VectorXd& qd, Eigen::VectorXd& qdd) const;
  /// Position at t.
  Eigen::VectorXd position(double t) const;
  /// Start time of each waypoint (the last entry is the duration).
  const std::vector<double>& waypointTimes() const noexcept { return start_s_; }

 private:
  std::vector<Eigen::VectorXd> waypoints_;
  std::vector<double> start_s_;
};

/// Times `path` within the model's limits scaled by `config`.
JointTrajectory parameterizeTime(const RobotModel& model, const std::vector<Eigen::VectorXd>& path,
                                 const TimeParameterizationConfig& config = {});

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
