#pragma once
/// @file
/// The paper's reactive baseline: voxels occupied now are hard obstacles, danger is ignored,
/// the same RRT-Connect settings; while a path executes, a blocked remainder means stop and
/// replan.

#include <optional>

#include "dangermap/planners/predictive_planner.hpp"

namespace dangermap::planners {

/// The reactive planner's settings: a PlannerConfig with one solution, no danger-avoiding
/// runs and joint path length as the smoothing objective.
PlannerConfig reactivePlannerConfig();

/// Where the remainder of an executing path first becomes blocked.
struct BlockedMotion {
  std::size_t waypoint = 0;  ///< the motion into path[waypoint] (from q_now or path[waypoint−1])
  double free_fraction = 0.0;  ///< fraction of that motion still free
};

/// Plans like PredictivePlanner with `reactivePlannerConfig()` semantics (danger ignored).
/// Build one per snapshot. Not thread-safe.
class ReactivePlanner {
 public:
  /// `config.danger_objective` is forced off and `avoid_cost_levels` cleared.
  ReactivePlanner(const RobotModel& model, const engine::MapReader& map,
                  PlannerConfig config = reactivePlannerConfig());

  /// Plans from start to goal (failures are statuses).
  PlanResult plan(const Eigen::VectorXd& start, const PlanningGoal& goal) {
    return planner_.plan(start, goal);
  }
  /// The first blocked motion of the path's remainder q_now → path[next_waypoint] → … →
  /// path.back() against this planner's (newer) map, or empty when it is all free. The
  /// executor stops and calls `plan(q_now, goal)` when it is not empty.
  std::optional<BlockedMotion> remainingPathBlocked(const JointPath& path,
                                                    const Eigen::VectorXd& q_now,
                                                    std::size_t next_waypoint) const;
  /// The hard-obstacle checker.
  const CollisionChecker& checker() const noexcept { return planner_.checker(); }

 private:
  PredictivePlanner planner_;
};

/// `ReactivePlanner::remainingPathBlocked` with any checker.
std::optional<BlockedMotion> firstBlockedMotion(const CollisionChecker& checker,
                                                const JointPath& path, const Eigen::VectorXd& q_now,
                                                std::size_t next_waypoint);

}  // namespace dangermap::planners
