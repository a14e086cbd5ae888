#pragma once
/// @file
/// The paper's Eq. 4 trajectory cost over the whole robot body:
/// C_traj = Σ_voxel (D_traj + D_traj·C_voxel), D_traj the distance travelled inside a voxel.

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <vector>

#include "dangermap/engine/snapshot.hpp"
#include "dangermap/planners/robot_model.hpp"

namespace dangermap::planners {

/// How the body is sampled and the motion discretised.
struct TrajectoryCostConfig {
  /// Axial stations of a capsule lie at most this fraction of the voxel edge apart.
  double axial_spacing_fraction = 0.5;
  int ring_points = 4;     ///< points on the surface circle at each station (0: axis only)
  bool end_caps = true;    ///< the two pole points of every capsule
  double padding_m = 0.0;  ///< added to the capsule radii
  /// Between two sampled states no body point moves more than this fraction of the voxel edge.
  double step_fraction = 0.5;
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// The two parts of Eq. 4 (averaged over the body points, see TrajectoryCost).
struct CostSplit {
  double length_m = 0.0;  ///< Σ D_traj: mean distance travelled by a body point, metres
  double danger = 0.0;    ///< Σ D_traj·C_voxel: mean danger-weighted distance, metres
  /// C_traj = length + danger.
  double total() const noexcept { return length_m + danger; }
  CostSplit& operator+=(const CostSplit& o) noexcept {
    length_m += o.length_m;
    danger += o.danger;
    return *this;
  }
};

/// Eq. 4 for joint-space motions against one map state (costs copied at construction).
///
/// Body sampling. Every collision capsule (segment a–b, radius r = radius + padding) is
/// covered by n = max(2, ⌈|b − a| / s⌉ + 1) axial stations c_i = a + (i/(n−1))(b − a),
/// s = axial_spacing_fraction × resolution; at each station the centre c_i and `ring_points`
/// points c_i + r(cos θ_m·v + sin θ_m·w), θ_m = 2πm/ring_points, with u = (b − a)/|b − a|,
/// v = normalize(u × e) for the base axis e least aligned with u, w = u × v; plus, with
/// `end_caps`, the poles a − r·u and b + r·u. A zero-length capsule uses u = z. N body points
/// in all (`bodyPointCount`), in capsule order.
///
/// Motion. A straight joint motion q0 → q1 is sampled at n_s + 1 states q0 + (k/n_s)(q1 − q0),
/// n_s from the SweepBound so that no point moves more than step_fraction × resolution per
/// step; each body point's trajectory is the polyline through its positions at those states.
///
/// Cost. For every polyline segment, the exact voxel spans (`kernels::segmentVoxelSpans`)
/// give D (length inside each voxel) and Eq. 4 adds D + D·C_voxel; C_traj is the sum over all
/// segments of all points divided by N, i.e. Eq. 4 of a point averaged over the body, in
/// metres. A path's cost is the sum of its motions'. Const functions are thread-safe.
class TrajectoryCost {
 public:
  /// Throws dangermap::Error for a bad config. `model` must outlive this object.
  TrajectoryCost(const RobotModel& model, const engine::MapReader& map,
                 const TrajectoryCostConfig& config = {});
  ~TrajectoryCost();
  TrajectoryCost(TrajectoryCost&&) noexcept;
  TrajectoryCost& operator=(TrajectoryCost&&) noexcept;

  /// N, the number of body points.
  std::size_t bodyPointCount() const noexcept;
  /// The body points at q (base frame), in the order described above.
  void bodyPoints(const Eigen::VectorXd& q, std::vector<Eigen::Vector3d>& out) const;
  /// n_s, the number of steps a motion q0 → q1 is sampled with.
  int motionSteps(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1) const noexcept;
  /// Eq. 4 of the straight joint motion q0 → q1.
  CostSplit motionCost(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1) const;
  /// Eq. 4 total of the motion q0 → q1 step by step, for searches that only need to know
  /// whether it stays within `bound`. When the running total exceeds `bound` it stops there and
  /// returns that partial total (> bound); otherwise it returns motionCost(q0, q1).total(),
  /// bit for bit. With `cumulative`, it is resized to motionSteps + 1 and entry k is the total
  /// after the first k steps (0 first, the return value last; partial when stopped early).
  double motionCostWithin(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1, double bound,
                          std::vector<double>* cumulative = nullptr) const;
  /// A lower bound on motionCost(q0, q1).total() from the two end states alone: the body
  /// points' mean straight-line displacement (each point's polyline is at least its chord, and
  /// the danger term is >= 0).
  double motionCostLowerBound(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1) const;
  /// Eq. 4 of a joint path (sum over its motions; 0 for fewer than two waypoints).
  CostSplit pathCost(const std::vector<Eigen::VectorXd>& path) const;
  /// Eq. 4 of a joint path when its total is <= `bound`: then pathCost(path), bit for bit.
  /// Otherwise nothing, and `*at_least` (if given) a lower bound on the path's total that
  /// exceeds `bound`. For choosing the least-cost path among several: it stops as soon as the
  /// motions evaluated so far plus the lower bounds (motionCostLowerBound) of the rest exceed
  /// `bound`, often before evaluating any motion.
  std::optional<CostSplit> pathCostWithin(const std::vector<Eigen::VectorXd>& path, double bound,
                                          double* at_least = nullptr) const;
  /// Mean C_voxel over the voxels holding the body points at q (a state cost for BiTRRT).
  double stateDanger(const Eigen::VectorXd& q) const;
  /// Number of costed voxels within the robot's reach.
  std::size_t costedVoxelCount() const noexcept;
  /// The configuration.
  const TrajectoryCostConfig& config() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dangermap::planners
