#pragma once
/// @file
/// Collision checking of the robot's capsules against the danger map's obstacle voxels, the
/// static workcell (table and floor) and itself, by two paths: FCL (an `fcl::OcTree` of the
/// obstacle voxels, the reference MoveIt uses) and a fast own path over a dense copy of the
/// voxels around the robot. FCL and OctoMap types stay out of this header.

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "dangermap/engine/snapshot.hpp"
#include "dangermap/planners/robot_model.hpp"
#include "dangermap/planners/sweep_bound.hpp"

namespace dangermap::planners {

/// What counts as an obstacle and how closely motions are checked.
struct CollisionCheckerConfig {
  double padding_m = 0.0;  ///< added to every capsule radius (both paths)
  /// Further radius against the obstacle voxels only (not the table, floor or the robot
  /// itself): the clearance a path keeps from obstacles (both paths).
  double map_clearance_m = 0.0;
  /// Voxels occupied now (`MapReader::isOccupiedNow` at the map's newest stamp) are obstacles.
  bool occupied_now_obstacles = true;
  /// Voxels with cost >= this are obstacles as well (danger-avoiding checks); > 1 disables.
  float obstacle_min_cost = 2.0f;
  /// Voxels that are obstacles only through obstacle_min_cost stay free where the capsules
  /// (plus one voxel) of these configurations lie: a danger-avoiding check for a motion that
  /// starts or ends inside danger.
  std::vector<Eigen::VectorXd> keep_free_configurations;
  /// The fast path reports a collision when a capsule comes within this of an obstacle voxel,
  /// the table or another link, so that it stays conservative against FCL's GJK tolerance.
  double fast_margin_m = 1e-3;
  bool check_self = true;      ///< capsule pairs of non-adjacent bodies (see below)
  bool check_workcell = true;  ///< table and floor
  double table_z_m = 0.0;      ///< table top: the half-space z <= table_z_m is solid for every
                               ///< capsule except those of the base (body 0)
  double floor_z_m = -0.8;     ///< floor: z <= floor_z_m is solid for every capsule
  /// Motion validation: no point of the body moves more than this fraction of the voxel edge
  /// between two checked states (0.5: half a voxel).
  double motion_step_fraction = 0.5;
  /// Self-collision pairs found colliding in at least this fraction of `self_samples` random
  /// configurations (seeded) are always in contact by construction and are not checked
  /// (MoveIt's "always in collision"); adjacent bodies are never checked.
  double self_always_fraction = 0.95;
  int self_samples = 2000;  ///< random configurations for the always-colliding test
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// Which part of the scene a configuration hits first (checked in this order).
enum class Contact : std::uint8_t {
  kNone,      ///< collision-free
  kWorkcell,  ///< table or floor
  kSelf,      ///< two non-adjacent links
  kMap,       ///< an obstacle voxel
};

/// Which checker to run.
enum class CheckerBackend : std::uint8_t {
  kFast,  ///< own path over the dense voxel copy (conservative by `fast_margin_m`)
  kFcl,   ///< FCL: capsules vs fcl::OcTree, fcl::Halfspace and each other
};

/// Collision checking against one map state. Built from a MapReader (a Snapshot) in one go:
/// the obstacle voxels are copied, so the map may change afterwards. The RobotModel must
/// outlive the checker. The fast path: each capsule's axis is sampled at most one voxel apart;
/// a sample whose cell lies farther from every obstacle voxel than the capsule radius plus
/// half the sample spacing (a precomputed lower-bound field) clears that part of the capsule,
/// otherwise the exact segment–box distance to every obstacle voxel near that part decides.
/// Obstacle voxels beyond the robot's reach are ignored by both paths. Const member
/// functions are thread-safe (per-thread scratch).
class CollisionChecker {
 public:
  /// Throws dangermap::Error for a bad config.
  CollisionChecker(const RobotModel& model, const engine::MapReader& map,
                   const CollisionCheckerConfig& config = {});
  ~CollisionChecker();
  CollisionChecker(CollisionChecker&&) noexcept;
  CollisionChecker& operator=(CollisionChecker&&) noexcept;

  /// The contact of configuration q (first found in the order of `Contact`), kNone if free.
  /// q must have numJoints() entries.
  Contact check(const Eigen::VectorXd& q, CheckerBackend backend = CheckerBackend::kFast) const;
  /// True when q is collision-free (fast path).
  bool isFree(const Eigen::VectorXd& q) const { return check(q) == Contact::kNone; }

  /// Number of equal steps of the motion q0 → q1 such that no body point moves more than
  /// motion_step_fraction × resolution in a step.
  int motionSteps(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1) const noexcept;
  /// True when every state q0 + (k/n)(q1 − q0), k = 1..n (n = motionSteps) is free; q0 itself
  /// is not required to be free (the planners check states before motions). The fast path
  /// gives the answer of checking every state but checks fewer: q1 first, then by bisection,
  /// and none that a checked state's margins (its distances to the obstacles, the table and
  /// floor, and between self pairs, against how far each capsule can move per step) prove free.
  bool motionFree(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1,
                  CheckerBackend backend = CheckerBackend::kFast) const;
  /// As motionFree; on a collision also the fraction (k−1)/n of the last free state.
  bool motionFree(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1, double& last_free_fraction,
                  CheckerBackend backend = CheckerBackend::kFast) const;

  /// Number of obstacle voxels within the robot's reach (the ones both paths see).
  std::size_t obstacleVoxelCount() const noexcept;
  /// The capsule pairs (collisionModel() indices) checked for self-collision.
  const std::vector<std::pair<int, int>>& selfPairs() const noexcept;
  /// The sweep bound used for motion steps.
  const SweepBound& sweepBound() const noexcept;
  /// Voxel edge, metres.
  double resolution() const noexcept;
  /// The configuration.
  const CollisionCheckerConfig& config() const noexcept;
  /// The robot.
  const RobotModel& model() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Name of a contact ("none", "workcell", "self", "map").
const char* toString(Contact contact) noexcept;

}  // namespace dangermap::planners
