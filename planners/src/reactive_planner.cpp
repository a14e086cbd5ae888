#include "dangermap/planners/reactive_planner.hpp"

namespace dangermap::planners {

PlannerConfig reactivePlannerConfig() {
  PlannerConfig c;
  c.max_solutions = 1;
  c.avoid_cost_levels.clear();
  c.danger_objective = false;
  return c;
}

namespace {
PlannerConfig reactive(PlannerConfig c) {
  c.danger_objective = false;
  c.avoid_cost_levels.clear();
  return c;
}
}  // namespace

ReactivePlanner::ReactivePlanner(const RobotModel& model, const engine::MapReader& map,
                                 PlannerConfig config)
    : planner_(model, map, reactive(std::move(config))) {}

std::optional<BlockedMotion> ReactivePlanner::remainingPathBlocked(
    const JointPath& path, const Eigen::VectorXd& q_now, std::size_t next_waypoint) const {
  return firstBlockedMotion(planner_.checker(), path, q_now, next_waypoint);
}

std::optional<BlockedMotion> firstBlockedMotion(const CollisionChecker& checker,
                                                const JointPath& path, const Eigen::VectorXd& q_now,
                                                std::size_t next_waypoint) {
  if (!checker.isFree(q_now)) return BlockedMotion{next_waypoint, 0.0};
  Eigen::VectorXd from = q_now;
  for (std::size_t i = next_waypoint; i < path.size(); ++i) {
    double f = 1.0;
    if (!checker.motionFree(from, path[i], f)) return BlockedMotion{i, f};
    from = path[i];
  }
  return std::nullopt;
}

}  // namespace dangermap::planners
