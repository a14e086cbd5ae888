#pragma once
// RRT-Connect runs through OMPL for the planners (OMPL stays out of the public headers).

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "dangermap/planners/collision_checker.hpp"

namespace dangermap::planners::detail {

/// Limits and randomness of one run.
struct RrtRunSettings {
  double range_rad = 1.0;  ///< longest tree edge
  double time_s = 1.0;     ///< wall-clock limit
  /// Limit on the CPU time of the calling thread (infinite: none). Unlike the wall clock it
  /// gives a run the same amount of search on a loaded machine.
  double cpu_time_s = std::numeric_limits<double>::infinity();
  /// Seed of the run's state sampler, the only random source of RRT-Connect, so a run does
  /// not depend on what used OMPL's process-wide seed sequence before it.
  std::uint32_t seed = 1;
};

/// One RRT-Connect run from `start` to any of `goals` (all valid) with `checker` for states
/// and motions (its own motion resolution), joint bounds from the model's limits. Returns
/// the path (start … goal) or nothing when none was found within the limits.
std::optional<std::vector<Eigen::VectorXd>> solveRrtConnect(
    const CollisionChecker& checker, const Eigen::VectorXd& start,
    const std::vector<Eigen::VectorXd>& goals, const RrtRunSettings& settings);

}  // namespace dangermap::planners::detail
