#pragma once
/// @file
/// The robot self-filter's source of robot poses (paper III-E): a history of time-stamped
/// joint states, and `SelfFilter`, which poses the padded link capsules at a camera frame's
/// stamp for `engine::Integrator::setRobotBody`, re-fitting them only when the joints moved.

#include <Eigen/Core>
#include <cstddef>
#include <deque>
#include <optional>
#include <vector>

#include "dangermap/engine/integrator.hpp"
#include "dangermap/kernels/capsules.hpp"
#include "dangermap/planners/robot_model.hpp"

namespace dangermap::planners {

/// Settings of the self-filter. Defaults follow the paper (5 mm padding).
struct SelfFilterConfig {
  double padding_m = 0.005;  ///< capsules are this much larger than the links (paper: 5 mm)
  /// The capsules are re-posed only when some joint moved more than this since the last fit
  /// (rad, or m for prismatic joints). 1 mrad moves a point 0.85 m out by < 1 mm.
  double refit_threshold = 1e-3;
  /// A stamp may lie at most this far after the newest joint state (the state is held), or
  /// between two states at most this far apart (they are interpolated); else the robot's
  /// pose at the stamp is unknown. Seconds; RTDE streams states every 2–8 ms.
  double max_gap_s = 0.05;
  std::size_t history_size = 4096;  ///< joint states kept (at 500 Hz: 8 s)
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// Time-stamped joint states, oldest first, bounded in size. Not thread-safe.
class JointStateHistory {
 public:
  /// Throws dangermap::Error when `capacity` is 0.
  explicit JointStateHistory(std::size_t capacity = 4096);
  /// Appends q at time t_s. Returns false (and keeps nothing) when t_s is not finite, not
  /// newer than the newest state, or q is not finite or of another size than earlier states.
  bool add(double t_s, const Eigen::VectorXd& q);
  /// The joint state at t_s: linear interpolation between the two states around it when they
  /// are at most `max_gap_s` apart; the newest state when t_s lies at most `max_gap_s` after
  /// it; an exact hit returns that state. Otherwise (before the oldest state, in a gap, too
  /// far after the newest) nothing.
  std::optional<Eigen::VectorXd> at(double t_s, double max_gap_s) const;
  std::size_t size() const noexcept { return states_.size(); }
  bool empty() const noexcept { return states_.empty(); }
  /// Stamp of the newest state (−inf when empty).
  double newestStamp() const noexcept;
  void clear() noexcept { states_.clear(); }

 private:
  struct Sample {
    double t_s;
    Eigen::VectorXd q;
  };
  std::size_t capacity_;
  std::deque<Sample> states_;
};

/// Poses the robot body for the integrator's self-filter. Feed it the robot's joint states
/// (`addJointState`, e.g. from RTDE or the simulated controller) and hand `bodyFunction()`
/// to `engine::Integrator::setRobotBody`. Not thread-safe: joint states and frames must come
/// from the same thread (the integrator calls the body function from its calling thread).
class SelfFilter {
 public:
  /// Keeps a reference to `model`, which must outlive this object. Throws dangermap::Error
  /// for an invalid config.
  SelfFilter(const RobotModel& model, const SelfFilterConfig& config = {});

  /// Records the joint state q (size = model's joints) at time t_s; false when rejected
  /// (see JointStateHistory::add).
  bool addJointState(double t_s, const Eigen::VectorXd& q);

  /// The padded capsules (base frame) at t_s into `out` (replaced); false when the robot's
  /// pose at t_s is unknown (see JointStateHistory::at), `out` then empty.
  bool bodyAt(double t_s, std::vector<kernels::Capsule>& out);

  /// A function for `engine::Integrator::setRobotBody` calling `bodyAt`; it refers to this
  /// object, which must outlive its use.
  engine::RobotBodyFn bodyFunction();

  /// How many times the capsules were re-posed (FK run), and how many requests reused them.
  std::size_t refits() const noexcept { return refits_; }
  std::size_t reuses() const noexcept { return reuses_; }
  const JointStateHistory& history() const noexcept { return history_; }
  const SelfFilterConfig& config() const noexcept { return config_; }

 private:
  const RobotModel& model_;
  SelfFilterConfig config_;
  JointStateHistory history_;
  std::optional<Eigen::VectorXd> fitted_q_;
  std::vector<kernels::Capsule> fitted_;
  std::vector<Eigen::Isometry3d> link_poses_;
  std::vector<kernels::CapsuleD> posed_;
  std::size_t refits_ = 0;
  std::size_t reuses_ = 0;
};

}  // namespace dangermap::planners
