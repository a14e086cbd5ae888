#pragma once
/// @file
/// Joint trajectories for the velocity controller: a CSV file format, interpolation, and a
/// tracking law that turns the trajectory into `speedJ` commands.
///
/// File format (`dangermap robot --trajectory FILE`): one waypoint per line,
///   t,q1,q2,q3,q4,q5,q6
/// with t in seconds from the start (first ≥ 0, strictly increasing) and the six joint
/// angles in radians (base … wrist 3). Blank lines and lines starting with '#' are
/// skipped; a first line that is not numeric is a header and skipped too. Between
/// waypoints the path is linear in joint space.

#include <string>
#include <vector>

#include "dangermap/hw/robot.hpp"

namespace dangermap::hw {

struct JointWaypoint {
  double t_s = 0.0;
  Joint6 q{};
};

class JointTrajectory {
 public:
  /// Throws dangermap::Error for fewer than two waypoints, non-increasing or negative
  /// times, or non-finite values.
  explicit JointTrajectory(std::vector<JointWaypoint> waypoints);

  /// Reads the CSV format above; errors name the file and line.
  static JointTrajectory loadCsv(const std::string& path);
  /// Parses CSV text (`source` names it in errors).
  static JointTrajectory parseCsv(const std::string& text, const std::string& source);

  double duration() const noexcept { return points_.back().t_s; }
  const std::vector<JointWaypoint>& waypoints() const noexcept { return points_; }

  /// Position at time t (clamped to the ends).
  Joint6 position(double t_s) const noexcept;
  /// Feed-forward velocity at time t (segment slope; zero outside the trajectory).
  Joint6 velocity(double t_s) const noexcept;
  /// Largest joint speed of any segment, rad/s.
  double maxSpeed() const noexcept;

 private:
  std::size_t segment(double t_s) const noexcept;
  std::vector<JointWaypoint> points_;
};

/// Velocity command that tracks the trajectory: qd = v_ff(t) + gain · (q_ref(t) − q).
Joint6 trackingVelocity(const JointTrajectory& trajectory, double t_s, const Joint6& q,
                        double gain_per_s) noexcept;

}  // namespace dangermap::hw
