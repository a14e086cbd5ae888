#pragma once
/// @file
/// How far the robot's body can move in a joint-space step: the bound that ties motion
/// validation and the Eq. 4 sampling to the voxel size.

#include <Eigen/Core>
#include <vector>

#include "dangermap/planners/robot_model.hpp"

namespace dangermap::planners {

/// For a straight joint-space motion q0 → q1, an upper bound on the distance any point of
/// any (padded) collision capsule moves: Σ_j R_j·|q1_j − q0_j|, where R_j bounds the distance
/// of every capsule point moved by joint j from joint j's axis over all configurations (the
/// chain's link offsets after joint j plus the capsule's extent and radius). The motion is
/// sampled at the same fraction of the way for every joint, so each intermediate step moves
/// no point farther than the bound of that step. Revolute and continuous joints only.
/// Immutable after construction; thread-safe.
class SweepBound {
 public:
  /// Throws dangermap::Error for a model with prismatic joints or a negative padding.
  SweepBound(const RobotModel& model, double padding_m);

  /// R_j per movable joint, metres per radian.
  const std::vector<double>& jointRadii() const noexcept { return joint_radii_; }
  /// Σ_j R_j·|Δq_j|, metres.
  double displacementBound(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1) const noexcept;
  /// Number of equal joint-space steps (≥ 1) after which no point moves more than
  /// `max_step_m` within one step.
  int steps(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1, double max_step_m) const noexcept;
  /// Per collision capsule (collisionModel() order), the rigid body it belongs to: the number
  /// of movable joints between the root and its link (links joined by fixed joints share a
  /// body).
  const std::vector<int>& capsuleBodies() const noexcept { return capsule_bodies_; }

 private:
  std::vector<double> joint_radii_;
  std::vector<int> capsule_bodies_;
};

}  // namespace dangermap::planners
