#pragma once
// Shortcut smoothing with an edge-additive objective: a shortcut is taken only when the
// motion is free and the whole path's objective (the sum over its edges) does not rise.

#include <Eigen/Core>
#include <functional>
#include <random>
#include <vector>

#include "dangermap/planners/collision_checker.hpp"

namespace dangermap::planners::detail {

/// Objective of one straight joint motion (e.g. Eq. 4 total or joint length).
using EdgeObjective = std::function<double(const Eigen::VectorXd&, const Eigen::VectorXd&)>;

/// Shortens `path` in place: `attempts` random shortcuts between two points on different
/// edges, then the direct start → goal motion. Each accepted change strictly lowers
/// Σ_edges objective; returns that sum for the final path.
double shortcutPath(std::vector<Eigen::VectorXd>& path, const CollisionChecker& checker,
                    const EdgeObjective& objective, int attempts, std::mt19937& rng);

}  // namespace dangermap::planners::detail
