#pragma once
// Shortcut smoothing with an edge-additive objective: a shortcut is taken only when the
// motion is free and the whole path's objective (the sum over its edges) drops.

#include <Eigen/Core>
#include <functional>
#include <random>
#include <vector>

#include "dangermap/planners/collision_checker.hpp"

namespace dangermap::planners::detail {

/// The objective of one straight joint motion q0 → q1 (e.g. Eq. 4 total or joint length),
/// evaluated at the states q0 + (k/n)(q1 − q0), k = 0..n, n = steps(q0, q1), so that its value
/// up to the k-th state is the value of the motion q0 → that state, and its value from there
/// on that of the motion from that state to q1.
struct EdgeObjective {
  /// n for the motion q0 → q1 (>= 1).
  std::function<int(const Eigen::VectorXd&, const Eigen::VectorXd&)> steps;
  /// The value of q0 → q1 when it is <= bound (else any value > bound, possibly stopping
  /// early); `cumulative` gets n + 1 entries, the value after each state (0 first).
  std::function<double(const Eigen::VectorXd&, const Eigen::VectorXd&, double,
                       std::vector<double>&)>
      within;
  /// A lower bound on the value of q0 → q1, cheaper than `within`.
  std::function<double(const Eigen::VectorXd&, const Eigen::VectorXd&)> lower_bound;
};

/// What the shortcut search did (for tuning and tests).
struct ShortcutStats {
  int attempts = 0;            ///< shortcuts tried (direct motions included)
  int bound_rejected = 0;      ///< rejected by the lower bound alone
  int collision_rejected = 0;  ///< rejected by the motion check
  int cost_rejected = 0;       ///< rejected by the objective
  int accepted = 0;            ///< taken
};

/// Shortcuts one path. Every edge is evaluated once, with its cumulative value at each of its
/// sample states (see EdgeObjective). Shortcut end points are sample states of their edges,
/// so these cached values give the value of the replaced part and of the kept partial edges;
/// only the new motion is evaluated: first its lower bound, then its middle state (one that
/// checker.motionFree checks), then its value within the replaced part's, then its collision
/// check (checker.motionFree, the planner's resolution).
/// A shortcut is taken only when its motion is free and the path's value (Σ over edges) drops
/// by more than 1e-9. The checker and the objective must outlive this object.
class PathShortcutter {
 public:
  PathShortcutter(std::vector<Eigen::VectorXd> path, const CollisionChecker& checker,
                  const EdgeObjective& objective);
  /// `attempts` shortcuts between two points drawn uniformly in joint-space arc length on
  /// different edges; with patience > 0 it stops after that many in a row were not taken.
  void shortcutRandomly(int attempts, std::mt19937& rng, int patience = 0);
  /// The direct start → goal motion.
  void shortcutDirectly();
  /// Σ over the path's edges of the objective.
  double value() const;
  /// The current path.
  const std::vector<Eigen::VectorXd>& path() const noexcept { return path_; }
  std::vector<Eigen::VectorXd>& path() noexcept { return path_; }
  /// Counts so far.
  const ShortcutStats& stats() const noexcept { return stats_; }

 private:
  struct Point {  // sample state k of edge e (k = 0: path[e])
    std::size_t edge = 0;
    int k = 0;
  };
  int steps(std::size_t e) const { return static_cast<int>(cumulative_[e].size()) - 1; }
  Point locate(const std::vector<double>& arc, double s) const;
  Eigen::VectorXd state(const Point& p) const;
  void tryShortcut(const Point& a, const Point& b);

  std::vector<Eigen::VectorXd> path_;
  const CollisionChecker* checker_;
  const EdgeObjective* objective_;
  std::vector<std::vector<double>> cumulative_;  // per edge, value after each sample state
  ShortcutStats stats_;
};

/// Removes waypoints while the path's value does not rise: first the direct start → goal
/// motion, when it is free and its value is not above the path's; then, as long as one goes,
/// the first inner waypoint whose neighbours connect by a free motion whose value is not above
/// that of the two motions through it. Unlike a shortcut (which must lower the value by more
/// than 1e-9, and which adds waypoints where it cuts edges partway) this takes ties: the arm
/// stops at every inner waypoint, so one that buys no lower value costs time.
/// `value(q0, q1)` is the objective of the motion q0 → q1 (the exact one: Eq. 4's total, or
/// joint length), `motion_free` the planner's motion check. Returns the waypoints removed.
int removeWaypointsNotRaisingValue(
    std::vector<Eigen::VectorXd>& path,
    const std::function<bool(const Eigen::VectorXd&, const Eigen::VectorXd&)>& motion_free,
    const std::function<double(const Eigen::VectorXd&, const Eigen::VectorXd&)>& value);

}  // namespace dangermap::planners::detail
