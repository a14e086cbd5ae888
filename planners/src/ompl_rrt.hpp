#pragma once
// RRT-Connect runs through OMPL for the planners (OMPL stays out of the public headers).

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "dangermap/planners/collision_checker.hpp"

namespace dangermap::planners::detail {

/// One RRT-Connect run from `start` to any of `goals` (all valid) with `checker` for states
/// and motions (its own motion resolution), joint bounds from the model's limits. Returns
/// the path (start … goal) or nothing when none was found within `time_s`.
std::optional<std::vector<Eigen::VectorXd>> solveRrtConnect(
    const CollisionChecker& checker, const Eigen::VectorXd& start,
    const std::vector<Eigen::VectorXd>& goals, double range_rad, double time_s);

}  // namespace dangermap::planners::detail
